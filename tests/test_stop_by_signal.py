"""`hsv sil` stopped by SIGINT or SIGTERM mid-run: one line, exit 128 + signal, a finished recording whose every
periodic topic holds the same stamps from 0, and nothing left behind (hsv_ros.ros.interrupt).

Before: SIGTERM ended `hsv` at once (no `finally`: the node processes flew on, orphaned, with the run's key
file and an unfinished MCAP); as processes, a run that ended abnormally killed its recorder (an unreadable
file); in process, the KeyboardInterrupt of a Ctrl-C landed in the recorder's callback (a FATAL traceback
and the last stamps, taken but not written, lost).
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from ros_fixtures import PYTHON, node_env, wait_for

from hsv_ros import signals
from hsv_ros.ros.domain import lock_dir
from hsv_ros.ros.interrupt import Interrupted, signals_noted

PERIODIC = (signals.TOPIC_CLOCK, signals.TOPIC_STATE, signals.TOPIC_REFERENCE)


def _stamps(path: Path) -> dict[str, list[int]]:
    """Per topic, the stamps of its messages, read with the ``mcap`` package (not the suite's reader)."""
    from mcap.reader import make_reader

    out: dict[str, list[int]] = {}
    with open(path, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None, f'{path}: no summary (an unfinished file)'
        for _, channel, message in reader.iter_messages(topics=list(PERIODIC)):
            out.setdefault(channel.topic, []).append(int.from_bytes(message.data[4:8], 'little') * 10**9
                                                     + int.from_bytes(message.data[8:12], 'little'))
    return out


def _node_processes(domain_id: int) -> list[int]:
    """Processes of this user running a node of the suite on ``domain_id``."""
    pids = []
    for proc in Path('/proc').iterdir():
        try:
            cmdline = (proc / 'cmdline').read_bytes()
            environ = (proc / 'environ').read_bytes().split(b'\0')
        except (OSError, ValueError):
            continue
        if b'_node.node' in cmdline and f'ROS_DOMAIN_ID={domain_id}'.encode() in environ:
            pids.append(int(proc.name))
    return pids


@pytest.mark.parametrize(('engine', 'sig', 'cases'), [('inproc', signal.SIGINT, ('nominal', 'plus40')),
                                                      ('processes', signal.SIGTERM, ('nominal',))])
def test_a_signal_mid_run_stops_hsv_sil_with_its_recording_finished(ros_domain_id: int, tmp_path: Path,
                                                                    engine: str, sig: int,
                                                                    cases: tuple[str, ...]) -> None:
    """In process two cases, the signal in the second: the first's metrics are kept (metrics.json, said)."""
    out = tmp_path / 'run'
    hsv = Path(PYTHON).parent / 'hsv'
    proc = subprocess.Popen([str(hsv), 'sil', '--engine', engine, *(a for c in cases for a in ('--case', c)),
                             '--duration', '120' if len(cases) > 1 else '3000', '--no-plot', '--out', str(out),
                             '--domain-id', str(ros_domain_id)],
                            env=node_env(ros_domain_id), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        mcap = out / f'{cases[-1]}.mcap'
        assert wait_for(lambda: proc.poll() is not None or (mcap.exists() and mcap.stat().st_size > 200_000), 120), \
            'the recording did not grow'
        assert proc.poll() is None, proc.communicate()[0]
        proc.send_signal(sig)
        text = proc.communicate(timeout=60)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + sig, text
    word = 'terminated' if sig == signal.SIGTERM else 'interrupted'
    assert f'hsv sil: {word}' in text.splitlines()[-1], text
    assert 'Traceback' not in text and 'FATAL' not in text, text
    stamps = _stamps(mcap)
    assert set(stamps) == set(PERIODIC), stamps.keys()
    clock = sorted(set(stamps[signals.TOPIC_CLOCK]))
    assert clock[0] == 0 and len(clock) > 100, clock[:3]
    assert clock == [k * 10_000_000 for k in range(len(clock))], 'the clock has gaps'
    assert sorted(set(stamps[signals.TOPIC_STATE])) == clock  # published together
    # The plant stopped after a state, which the reference may not have answered before its own stop.
    reference = sorted(set(stamps[signals.TOPIC_REFERENCE]))
    assert reference == clock[:len(reference)] and len(reference) >= len(clock) - 1, (reference[-3:], clock[-3:])
    if len(cases) > 1:
        import json

        assert set(json.loads((out / 'metrics.json').read_text())) == set(cases[:-1])
        assert f'{len(cases) - 1} of {len(cases)} case(s) flown before the stop' in text, text
        assert _stamps(out / f'{cases[0]}.mcap')[signals.TOPIC_CLOCK][-1] == 119_990_000_000  # its whole run
    assert wait_for(lambda: not _node_processes(ros_domain_id), 10), _node_processes(ros_domain_id)
    assert not (lock_dir() / f'domain-{ros_domain_id}.key').exists(), 'the run key was left behind'


def test_signals_noted_notes_two_signals_raises_at_the_third_and_at_its_end(capfd: pytest.CaptureFixture[str]) -> None:
    """A double Ctrl-C lets the run finish its file (said on stderr); a third abandons it; a signal the run's loop
    never looked at (it came as the run ended: an attack's finding, exit 0 before) still stops it at the block's
    end; every stop has the first signal's code."""
    before = signal.getsignal(signal.SIGTERM)
    woken = []
    with pytest.raises(Interrupted) as at_the_end, signals_noted() as noted:
        noted.wake = lambda: woken.append(True)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)  # the handler runs between two bytecodes of this thread
        assert noted == [signal.SIGTERM] and woken == [True]
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)
        assert noted == [signal.SIGTERM, signal.SIGINT] and 'a third signal abandons' in capfd.readouterr().err
        with pytest.raises(Interrupted) as third:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)
        assert third.value.signum == signal.SIGTERM
    assert at_the_end.value.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before
    with signals_noted() as noted:  # no signal: a quiet end
        pass
    assert noted == []


def test_a_killed_hsv_sil_leaves_no_node_flying(ros_domain_id: int, tmp_path: Path) -> None:
    """SIGKILL of `hsv sil --engine processes` (no handler runs): its nodes see their supervisor gone and stop as on
    SIGTERM, the recorder finishing its file (an attack's finding: they flew on, orphaned, the MCAP growing)."""
    import shutil

    out = tmp_path / 'run'
    hsv = Path(PYTHON).parent / 'hsv'
    proc = subprocess.Popen([str(hsv), 'sil', '--engine', 'processes', '--case', 'nominal', '--duration', '3000',
                             '--no-plot', '--out', str(out), '--domain-id', str(ros_domain_id)],
                            env=node_env(ros_domain_id), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    mcap = out / 'nominal.mcap'
    try:
        assert wait_for(lambda: proc.poll() is not None or (mcap.exists() and mcap.stat().st_size > 200_000), 120)
        folders = {Path(a).parent for pid in _node_processes(ros_domain_id)
                   for a in (Path(f'/proc/{pid}/cmdline').read_bytes().decode(errors='replace').split('\0'))
                   if a.endswith('params.yaml')}
        proc.kill()
        proc.wait()
        assert wait_for(lambda: not _node_processes(ros_domain_id), 30), _node_processes(ros_domain_id)
    finally:
        for pid in _node_processes(ros_domain_id):
            os.kill(pid, signal.SIGKILL)
        (lock_dir() / f'domain-{ros_domain_id}.key').unlink(missing_ok=True)  # what the killed hsv could not do
    for folder in folders:
        shutil.rmtree(folder, ignore_errors=True)
    stamps = _stamps(mcap)  # finished: its summary is there
    clock = sorted(set(stamps[signals.TOPIC_CLOCK]))
    assert len(clock) > 100 and clock == [k * 10_000_000 for k in range(len(clock))]
