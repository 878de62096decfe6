"""The node executables as processes: bad start-up parameters, SIGINT and SIGTERM."""
from __future__ import annotations

import re
import signal
import subprocess
from pathlib import Path

import pytest
from ros_fixtures import EXIT_DEADLINE, PYTHON, START_DEADLINE, node_env, start_node, stop, wait_for

from hsv_ros.outcome import Outcome

pytestmark = pytest.mark.ros  # needs rclpy and DDS

MODULES = {'plant': 'hsv_plant_node.node', 'reference': 'hsv_reference_node.node',
           'controller': 'hsv_controller_node.node', 'navigation': 'hsv_navigation_node.node'}
#: What the navigation node flies (it refuses to start without a filter and a sensor model to filter).
NAVIGATED = ['-p', 'navigation:=ekf', '-p', 'sensor_profile:=ins_grade']


@pytest.mark.parametrize(('node', 'args', 'named'), [
    ('controller', ['-p', 'lam:=-1.0'], 'lam'),
    ('plant', ['-p', 'gamma0:=1.0'], 'gamma0'),
    ('reference', ['-p', 'k_h:=0.0'], 'k_h'),
    ('plant', ['-p', 'navigation:=kalman'], "navigation must be one of none, ekf, auto, got 'kalman'"),
    ('plant', ['-p', 'navigation:=ekf'], 'navigation ekf needs a sensor model'),
    ('navigation', [], 'navigation is none here (navigation auto, sensor_profile ideal): there is no filter to fly'),
    ('navigation', ['-p', 'navigation:=ekf'], 'navigation ekf needs a sensor model'),
    ('navigation', [*NAVIGATED, '-p', 'navigation_nis_gate:=0.0'], 'navigation_nis_gate'),
    ('navigation', [*NAVIGATED, '-p', 'hsv_navigation_node:duration:=5.0'], "unknown parameter 'duration'"),
])
def test_bad_start_up_parameter_exits_with_one_line_naming_it(ros_domain_id: int, node: str, args: list[str],
                                                              named: str) -> None:
    result = subprocess.run([PYTHON, '-m', MODULES[node], '--ros-args', *args], env=node_env(ros_domain_id),
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], result.stderr
    assert 'Traceback' not in result.stderr


@pytest.mark.parametrize(('module', 'how', 'mode', 'says'), [
    ('hsv_plant_node.node', 'parameter', None, 'cannot read it: No such file or directory'),
    ('hsv_controller_node.node', 'environment', 0o600, 'empty'),
    ('hsv_recorder_node.node', 'parameter', 0o644, 'mode 0644 lets others read or write it'),
], ids=['unreadable', 'empty', 'world-readable'])
def test_a_bad_auth_key_file_exits_2_with_one_line(ros_domain_id: int, tmp_path: Path, module: str, how: str,
                                                   mode: int | None, says: str) -> None:
    key = tmp_path / 'key'
    if mode is not None:
        key.write_text('' if mode == 0o600 else 'k' * 64)
        key.chmod(mode)
    env = node_env(ros_domain_id)
    args = ['--ros-args', *(['-p', f'output:={tmp_path / "x.mcap"}'] if 'recorder' in module else [])]
    if how == 'parameter':
        args += ['-p', f'auth_key_file:={key}']
    else:
        env = {**env, 'HSV_AUTH_KEY_FILE': str(key)}
    # a Python start with rclpy's imports: 1 s idle, more than 30 s at a load average of 27 (bench/stress.py)
    result = subprocess.run([PYTHON, '-m', module, *args], env=env, capture_output=True, text=True,
                            timeout=START_DEADLINE)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f'auth key file {key}: {says}' in lines[0], result.stderr


def test_an_aborted_plant_hands_its_outcome_over_as_data(ros_domain_id: int, tmp_path: Path) -> None:
    """No controller: the command times out, the plant aborts (exit 1) and writes why to --outcome."""
    outcome = tmp_path / 'outcome.json'
    result = subprocess.run([PYTHON, '-m', MODULES['plant'], '--outcome', str(outcome), '--ros-args', '-p',
                             'peer_wait_timeout:=0.1', '-p', 'command_timeout:=0.3'],
                            env=node_env(ros_domain_id), capture_output=True, text=True, timeout=30)
    assert result.returncode == 1, result.stderr
    assert Outcome.read(outcome) == Outcome(1, 'no command for t=0.000 s within command_timeout=0.3 s; '
                                               '/hsv/actuator_cmd publishers: none known', False, 0)


@pytest.mark.parametrize(('node', 'text', 'named'), [
    ('plant', 'hsv_plant_node:\n  ros__parameters: {duration: [1\n', 'not valid YAML: line 3'),
    ('controller', None, 'cannot read: No such file'),
    ('reference', 'hsv_plant_node:\n  ros__parameters: {durration: 3.0}\n', 'hsv_plant_node.durration: unknown'),
], ids=['broken', 'missing', 'unknown_key'])
def test_bad_params_file_exits_2_with_one_line_naming_it(ros_domain_id: int, tmp_path: Path, node: str,
                                                        text: str | None, named: str) -> None:
    f = tmp_path / 'params.yaml'
    if text is not None:
        f.write_text(text)
    result = subprocess.run([PYTHON, '-m', MODULES[node], '--ros-args', '--params-file', str(f)],
                            env=node_env(ros_domain_id), capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and str(f) in lines[0], result.stderr


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_stops_a_free_running_plant_with_128_plus_the_signal(ros_domain_id: int, tmp_path: Path,
                                                                   sig: int) -> None:
    log = tmp_path / 'plant.log'
    proc = start_node(MODULES['plant'], ros_domain_id, '--ros-args', '-p', 'lockstep:=false', '-p',
                      'peer_wait_timeout:=0.1', '-p', 'duration:=100.0', log=log)
    try:
        assert wait_for(lambda: 'flying nominal' in log.read_text(), START_DEADLINE), log.read_text()
        proc.send_signal(sig)
        assert stop(proc) == 128 + sig, log.read_text()  # the run had not ended: 130, 143
    finally:
        if proc.poll() is None:
            proc.kill()
    output = log.read_text()
    assert f'run interrupted by {signal.Signals(sig).name}, incomplete' in output, output
    assert 'Traceback' not in output and 'FATAL' not in output and 'Exception' not in output, output


@pytest.mark.parametrize('delay', [0.0, 0.002, 0.005, 0.01], ids=['0ms', '2ms', '5ms', '10ms'])
def test_a_sigterm_during_the_executors_first_update_exits_143_not_an_abort(ros_domain_id: int, tmp_path: Path,
                                                                             delay: float) -> None:
    """A SIGTERM right after the plant's start line lands in the EventsExecutor's first entity update, which
    can leave a callback registered; rclpy 7.1's destructor then aborted the process (exit -6, 9 of 160 such
    stops before ``hsv_ros.ros.node_params._never_destroyed``). The executor is never destroyed: 143, every
    time (``bench/stress.py`` runs this 50 times under load)."""
    import time

    log = tmp_path / 'plant.log'
    proc = start_node(MODULES['plant'], ros_domain_id, '--ros-args', '-p', 'peer_wait_timeout:=30.0', log=log)
    try:
        assert wait_for(lambda: 'flying nominal' in log.read_text(), START_DEADLINE, poll=0.001), log.read_text()
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        code = stop(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    output = log.read_text()
    assert code == 128 + signal.SIGTERM, (code, output)
    assert 'Destroying callback manager' not in output and 'Traceback' not in output, output


@pytest.mark.parametrize('node', ['controller', 'navigation'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_stops_a_waiting_node_cleanly(ros_context, ros_domain_id: int, tmp_path: Path, sig: int,
                                             node: str) -> None:
    from rclpy.node import Node

    log = tmp_path / f'{node}.log'
    proc = start_node(MODULES[node], ros_domain_id, *(['--ros-args', *NAVIGATED] if node == 'navigation' else []),
                      log=log)
    watcher = Node('test_watcher', context=ros_context)
    try:
        assert wait_for(lambda: f'hsv_{node}_node' in watcher.get_node_names(), START_DEADLINE), \
            f'{node} not up'
        proc.send_signal(sig)
        assert stop(proc) == 0
    finally:
        watcher.destroy_node()
        if proc.poll() is None:
            proc.kill()
    assert 'Traceback' not in log.read_text(), log.read_text()


#: Our code in a traceback: the console script's program, its packages, rclpy.
OURS = ('hsv_sil/entry.py', *(f'/{p}/' for p in ('hsv_ros', 'hsv_sil', 'hsv_plant_node', 'hsv_reference_node',
                                                 'hsv_controller_node', 'hsv_navigation_node', 'hsv_recorder_node',
                                                 'rclpy')))


def _reached_us(out: str) -> bool:
    """Whether a frame of ours is in ``out``: a line of the entry module's own imports at module level (``import
    signal``, its first line) is not one, since nothing of ours can act before them (Python's start-up, too)."""
    return any(o in line for line in out.splitlines() if not ENTRY_IMPORT.search(line) for o in OURS)


ENTRY_IMPORT = re.compile(r'hsv_sil/entry\.py", line \d+, in <module>')


@pytest.mark.parametrize(('program', 'args', 'code'), [
    ('hsv_plant_node', ['--ros-args', '-p', 'duration:=0.5'], 130),
    ('hsv_reference_node', [], 0),
    ('hsv_controller_node', [], 0),
    ('hsv_navigation_node', ['--ros-args', *NAVIGATED], 0),
    ('hsv_recorder_node', ['--ros-args', '-p', 'output:={tmp}/r.mcap'], 0),
    ('hsv', ['info', '{tmp}/missing.mcap'], 130),
])
@pytest.mark.parametrize('delay', [0.1, 0.2, 0.3])
def test_ctrl_c_while_starting_exits_quietly(ros_domain_id: int, tmp_path: Path, program: str, args: list[str],
                                             code: int, delay: float) -> None:
    """SIGINT while the executable still imports (about 0.5 s here), builds its parser or
    initialises rclpy: no traceback, and the exit code of a SIGINT once running (before the
    fix: a KeyboardInterrupt traceback).

    A signal that meets Python's own start-up (30 ms here, longer on a loaded machine),
    which no program controls, is tried again later: Python then prints a traceback
    without a frame of ours and exits, or even prints it and goes on (site's .pth lines,
    "Failed checking if argv[0] is an import path entry"), so the program never saw it.
    """
    import time

    exe = Path(PYTHON).parent / program
    if not exe.exists():
        pytest.skip(f'{exe} not installed')
    env = {**node_env(ros_domain_id), 'PYTHONFAULTHANDLER': '1'}
    for attempt in range(4):
        proc = subprocess.Popen([str(exe), *(a.format(tmp=tmp_path) for a in args)], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        # Python's own start-up (before the program's first line) takes 30 ms on an idle machine, more than
        # 0.3 s on a loaded one (load average 20: bench/stress.py): the delay counts from the program's
        # imports, once it has loaded a C extension of its own (numpy, rclpy, yaml), so that the signal lands
        # in the program and not before it.
        wait_for(lambda: proc.poll() is not None or _importing(proc.pid), START_DEADLINE, poll=0.005)
        time.sleep(delay - 0.1 + 0.15 * attempt)
        proc.send_signal(signal.SIGINT)
        out, exited = _communicate(proc, EXIT_DEADLINE)
        if not exited:
            proc.send_signal(signal.SIGINT)  # a signal Python's start-up swallowed: ask again
            out, exited = _communicate(proc, 10)  # (all the output: communicate loses none)
            if not exited or _reached_us(out) or 'Traceback' not in out:  # the program lost it
                proc.send_signal(signal.SIGABRT)  # faulthandler prints every thread's stack
                pytest.fail(f'{program} ignored SIGINT at {delay + 0.15 * attempt:.2f} s:\n'
                            f'{(out + _communicate(proc, 20)[0])[-6000:]}')
            continue
        if _reached_us(out) or not ('Traceback' in out or proc.returncode == -signal.SIGINT):
            break  # the signal reached the program
    else:
        pytest.skip("every signal met Python's own start-up")
    assert 'Traceback' not in out, out
    # hsv may have finished already (no such file: 2), or be exiting when the signal comes (-2).
    assert proc.returncode in ((code, 2, -signal.SIGINT) if program == 'hsv' else (code,)), out


def _importing(pid: int) -> bool:
    """Process ``pid`` has loaded a C extension from site-packages: its program's imports have begun."""
    try:
        return 'site-packages' in Path(f'/proc/{pid}/maps').read_text()
    except OSError:
        return False


def _communicate(proc: subprocess.Popen[str], timeout: float) -> tuple[str, bool]:
    """All output once ``proc`` exits, and ``True``; ``('', False)`` if it runs after ``timeout`` s."""
    try:
        return proc.communicate(timeout=timeout)[0], True
    except subprocess.TimeoutExpired:
        return '', False


def test_entry_point_takes_an_interrupted_import_for_a_ctrl_c(tmp_path: Path, monkeypatch) -> None:
    """rclpy's C-extension loader turns a KeyboardInterrupt into an ImportError; other import errors stay."""
    from hsv_sil.entry import _start

    (tmp_path / 'hsv_test_interrupted.py').write_text(
        'try:\n    raise KeyboardInterrupt\nexcept KeyboardInterrupt as exc:\n'
        '    raise ImportError("initialization failed") from exc\n')
    (tmp_path / 'hsv_test_broken.py').write_text('raise ImportError("really missing")\n')
    (tmp_path / 'hsv_test_fine.py').write_text('def main():\n    return 7\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    assert _start('hsv_test_interrupted', 130) == 130
    assert _start('hsv_test_fine', 130) == 7
    with pytest.raises(ImportError, match='really missing'):
        _start('hsv_test_broken', 0)


def test_a_node_that_will_not_stop_is_named_with_where_it_was(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`hsv sil --engine processes` stops its nodes with SIGINT; one that does not exit in time gets SIGABRT, its
    fault handler writes every thread's stack into its log, and the one-line error says where it was."""
    import os
    import time

    from hsv_sil import processes
    from hsv_sil.collector import SilError

    log = tmp_path / 'stuck.log'
    code = ('import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\nprint("ready", flush=True)\n'
            'def stuck():\n    time.sleep(60)\nstuck()\n')
    with open(log, 'wb') as out:
        proc = subprocess.Popen([PYTHON, '-c', code], env={**os.environ, **processes.FAULT_HANDLER}, stdout=out,
                                stderr=subprocess.STDOUT)
    deadline = time.monotonic() + START_DEADLINE
    while 'ready' not in log.read_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    monkeypatch.setattr(processes, 'STOP_TIMEOUT', 0.5)
    with pytest.raises(SilError, match=r'^stuck did not exit within 0.5 s of SIGINT; where it was: .*line 5 in stuck'):
        processes._stop({'stuck': proc}, {'stuck': log})
    assert proc.poll() is not None
