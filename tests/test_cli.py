"""The `hsv` tool end to end: the demo pipeline on a short scenario, and bad input."""
from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path
from typing import cast

import numpy as np
import pytest

from hsv_sil.cli import main

pytestmark = pytest.mark.ros  # needs rclpy and DDS


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n', f'{path} is not a PNG'
    return struct.unpack('>II', data[16:24])


def test_demo_pipeline_on_a_short_scenario(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """What `make demo` does, shortened: node suite in process, recorder on, metrics, Figs. 1-3 from MCAP."""
    out = tmp_path / 'run'
    code = main(['sil', '--scenario', 'short', '--duration', '3', '--case', 'nominal', '--case', 'minus40',
                 '--out', str(out), '--quiet'])
    assert code == 0
    printed = capfd.readouterr().out  # capfd: the EventsExecutor needs a real stderr fileno
    assert '| nominal ' in printed and '| minus40 ' in printed and 'fig1.png' in printed
    metrics = json.loads((out / 'metrics.json').read_text())
    assert set(metrics) == {'nominal', 'minus40'}
    assert metrics['nominal']['samples'] == 300 and metrics['nominal']['completed']
    run = json.loads((out / 'run.json').read_text())
    assert run['engine'] == 'inproc' and run['recordings'] == {'nominal': 'nominal.mcap', 'minus40': 'minus40.mcap'}
    for case in ('nominal', 'minus40'):
        assert (out / f'{case}.mcap').stat().st_size > 10_000
    _check_recording(out / 'nominal.mcap', {'duration': 3.0, 'uncertainty_case': 'nominal'}, steps=300)
    assert png_size(out / 'fig1.png') == (1200, 900)
    assert png_size(out / 'fig2.png') == (1200, 900)
    assert png_size(out / 'fig3.png') == (1200, 900)
    for name in ('fig1.png', 'fig2.png', 'fig3.png'):
        assert (out / name).stat().st_size > 20_000  # drawn, not blank


def _check_recording(path: Path, values: dict, steps: int) -> None:
    """A lock-step ROS recording: every step once on every topic (a state the plant sent again, twice and
    the same), nothing missing, and the values an independent reader (rosbags, its own CDR decoder) finds
    equal the direct engine's."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__JointState

    from hsv_ros import signals
    from hsv_ros.ros.bag import BagReader
    from hsv_ros.simulation import simulate

    with BagReader(path) as bag:
        sampled = bag.topics.keys() - {'/diagnostics'}  # /diagnostics: once a wall second, if the run lasts one
        assert sampled == {signals.TOPIC_CLOCK, signals.TOPIC_STATE, signals.TOPIC_REFERENCE,
                           signals.TOPIC_COMMAND, signals.TOPIC_INTERNALS}
        recording = bag.metadata['hsv_recording']
        assert all(recording[t].endswith(f' {steps} stamps, 0 missing') for t in sampled), recording
        assert recording['complete'] == 'true', recording['completeness']
        assert bag.metadata['hsv_run']['engine'] == 'inproc'
    direct = simulate(values)
    store = get_typestore(Stores.ROS2_JAZZY)
    by_stamp: dict[str, dict[int, list[float]]] = {t: {} for t in (signals.TOPIC_STATE, signals.TOPIC_COMMAND)}
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic in by_stamp]
        for conn, _, raw in reader.messages(connections=conns):
            msg = cast(sensor_msgs__msg__JointState, store.deserialize_cdr(raw, conn.msgtype))
            ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            assert by_stamp[conn.topic].setdefault(ns, list(msg.position)) == list(msg.position), (conn.topic, ns)
    for topic, samples in by_stamp.items():
        rows = [samples[ns] for ns in sorted(samples)]
        assert rows == direct[topic].values.tolist(), topic


def test_plot_from_recordings(tmp_path: Path) -> None:
    out = tmp_path / 'run'
    assert main(['sil', '--engine', 'direct', '--case', 'plus40', '--duration', '2', '--out', str(out),
                 '--quiet', '--no-plot']) == 0
    assert not (out / 'fig1.png').exists()
    assert main(['plot', str(out / 'plus40.mcap'), '--out', str(tmp_path / 'figs')]) == 0
    assert png_size(tmp_path / 'figs' / 'fig3.png') == (1200, 900)


def test_the_realistic_scenario_prints_its_table_beside_the_ideal_one(tmp_path: Path,
                                                                     capfd: pytest.CaptureFixture[str]) -> None:
    """``hsv sil --scenario realistic`` on the default engine (the node suite): the paper set under ins_grade with a
    gust and an elevator loss, each cell ``this run / the same without them``; the ideal side (the parameter file's
    sensors, air and actuators) is written to metrics-ideal.json and is the paper scenario's flight."""
    from hsv_ros import metrics as run_metrics
    from hsv_ros.scenarios import REALISTIC
    from hsv_ros.simulation import simulate
    out = tmp_path / 'run'
    assert main(['sil', '--scenario', 'realistic', '--case', 'nominal', '--duration', '2', '--out', str(out),
                 '--quiet', '--no-plot']) == 0
    printed = capfd.readouterr().out
    assert ('each cell: this run / the same with sensor_profile ideal, gust_amplitude 0.0, gust_onset 0.0, '
            'fault_elevator_effectiveness 1.0, fault_elevator_effectiveness_onset 0.0') in printed
    row = next(line for line in printed.splitlines() if line.startswith('| nominal '))
    assert row.count(' / ') == 14, row  # every column but the case's
    run = json.loads((out / 'run.json').read_text())
    assert run['engine'] == 'inproc' and all(run['parameters'][k] == v for k, v in REALISTIC.items())
    assert run['ideal']['engine'] == 'direct' and run['ideal']['parameters']['sensor_profile'] == 'ideal'
    flown = json.loads((out / 'metrics.json').read_text())['nominal']
    ideal = json.loads((out / 'metrics-ideal.json').read_text())['nominal']
    assert flown.pop('recording_complete') is True and 'recording_complete' not in ideal  # (not recorded)
    values = {'uncertainty_case': 'nominal', 'duration': 2.0}
    assert ideal == json.loads(json.dumps(run_metrics.compute(simulate(values), values)))
    assert flown == json.loads(json.dumps(run_metrics.compute(simulate({**values, **REALISTIC}), values)))
    assert flown['rms_V_error'] != ideal['rms_V_error']  # the sensors act from the first sample


def test_the_realistic_scenario_flies_its_events_inside_the_bounds(tmp_path: Path) -> None:
    """The whole 200 s (direct engine, equal to the node suite bit for bit): the gust at 50 s and the elevator loss
    at 100 s move the vehicle (the errors differ from the noise alone after each onset), and the shipped controller
    stays inside issue 10's 10 deg and 10 deg/s and converges to the noise-sized bounds of docs/realism.md."""
    from hsv_ros import signals
    from hsv_ros.scenarios import REALISTIC
    from hsv_ros.simulation import simulate
    out = tmp_path / 'run'
    assert main(['sil', '--engine', 'direct', '--scenario', 'realistic', '--case', 'minus40', '--out', str(out),
                 '--quiet', '--no-record']) == 0
    m = json.loads((out / 'metrics.json').read_text())['minus40']
    assert m['completed'] and m['max_abs_alpha_deg'] < 10.0 and m['max_abs_Q_deg_s'] < 10.0
    assert m['final_abs_V_error'] < 0.3 and m['final_abs_h_error'] < 3.0
    values = {'uncertainty_case': 'minus40', 'duration': 200.0}
    events = simulate({**values, **REALISTIC})[signals.TOPIC_STATE_TRUE]
    quiet = simulate({**values, **REALISTIC, 'gust_amplitude': 0.0, 'fault_elevator_effectiveness': 1.0})
    gust = simulate({**values, **REALISTIC, 'fault_elevator_effectiveness': 1.0})
    k_gust, k_fault = np.searchsorted(events.t, [50.0, 100.0])
    for without, onset in ((quiet[signals.TOPIC_STATE_TRUE].values, k_gust),
                           (gust[signals.TOPIC_STATE_TRUE].values, k_fault)):
        assert np.array_equal(events.values[:onset], without[:onset])  # the same noise draws until the event
        assert not np.array_equal(events.values[onset:], without[onset:])


def _hsv(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'hsv_sil.cli', *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize(('args', 'message'), [
    (['sil', '--case', 'plus50', '--engine', 'direct'], 'unknown uncertainty case'),
    (['sil', '-p', 'k_V:=-1', '--engine', 'direct'], 'k_V must be > 0'),
    (['sil', '-p', 'nonsense', '--engine', 'direct'], 'expected NAME:=VALUE'),
    (['sil', '--params', '/nonexistent.yaml', '--engine', 'direct'], 'cannot read'),
    (['info', '/nonexistent.mcap'], 'no such file'),
    (['replay', '/nonexistent.mcap'], 'no such file'),
    (['plot', '/nonexistent.mcap', '--out', '/tmp/x'], 'no such file'),
    # issue 32, item 8, on the default engine (the node suite), the realistic scenario's sensors included
    (['sil', '-p', 'navigation:=kalman'], "navigation must be one of"),
    (['sil', '--scenario', 'realistic', '-p', 'sensor_noise_V:=-0.1'], 'sensor_noise_V must be >= 0.0, got -0.1'),
    (['sil', '-p', 'navigation:=ekf'], 'navigation ekf needs a sensor model'),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, args: list[str], message: str) -> None:
    result = _hsv(*args, *(['--out', str(tmp_path)] if args[0] == 'sil' else []))
    assert result.returncode == 2, result.stderr
    assert 'Traceback' not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr


@pytest.mark.parametrize('content', [b'', b'hello, not a bag\n', b'\x89MCAP0\r\n\x01\x02\x03'])
def test_bad_files_for_info_and_replay(tmp_path: Path, content: bytes) -> None:
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(content)
    for command in (['info', str(bad)], ['replay', str(bad)], ['replay', str(bad), '--verify-controller']):
        result = _hsv(*command)
        assert result.returncode == 2 and 'Traceback' not in result.stderr, result.stderr
        line = result.stderr.strip()
        assert '\n' not in line and str(bad) in line


def test_a_reader_that_closes_the_pipe_ends_hsv_quietly(tmp_path: Path) -> None:
    """``hsv ... | head``: the reader gone before hsv writes is exit 141 (as SIGPIPE), no traceback."""
    import os

    read, write = os.pipe()
    os.close(read)  # the reader is gone before hsv writes anything
    try:
        done = subprocess.run([sys.executable, '-c', 'import sys; from hsv_sil.entry import hsv; sys.exit(hsv())',
                               'sil', '--engine', 'direct', '--duration', '0.5', '--no-record', '--quiet',
                               '--out', str(tmp_path)], stdout=write, stderr=subprocess.PIPE, text=True, timeout=60)
    finally:
        os.close(write)
    assert done.returncode == 141 and done.stderr == '', done.stderr


def test_hsv_parameters_are_not_taken_for_ros_remap_rules() -> None:
    """rclpy reads sys.argv unless told otherwise: `-p sensor_profile:=ins_grade` looked like a remap rule to rcl,
    which warned that the syntax is deprecated, once per such argument, on every hsv sil run."""
    done = _hsv('sil', '--engine', 'inproc', '--case', 'nominal', '--duration', '0.2', '--no-record', '--quiet',
                '-p', 'sensor_profile:=ins_grade', '-p', 'rate_aware_adaptation:=true')
    assert done.returncode == 0, done.stderr
    assert 'remap' not in done.stderr and 'deprecated' not in done.stderr, done.stderr


@pytest.mark.parametrize(('args', 'said'), [
    (['sil', '--engine', 'direct', '--no-record', '--case', 'nominal', '-p', 'duration:=1e12'],
     'duration must be <= 86400.0'),  # before: a MemoryError, exit 1
    (['sil', '--engine', 'direct', '--no-record', '--case', 'nominal', '--duration', '0.001'],
     'duration (0.001 s) must be at least one control period (0.01 s'),  # before: sensor_delay_periods blamed
    (['sil', '--engine', 'direct', '--no-record', '--case', 'nominal', '--duration', '1', '--out', '{file}'],
     'cannot make the folder (File exists)'),  # before: FileExistsError, exit 1
    (['plot', '{mcap}', '--out', '{file}'], 'cannot make the folder (File exists)'),  # before: a traceback
    (['sil', '--case', 'nominal', '--duration', '1', '--no-record', '--out', '{tmp}/run', '--external',
      'controller=/nonexistent/controller'], "cannot start '/nonexistent/controller'"),  # before: exit 1
])
def test_bad_input_an_attack_found_is_one_line_and_exit_2(tmp_path: Path, args: list[str], said: str,
                                                         capfd: pytest.CaptureFixture[str]) -> None:
    from hsv_ros.ros.run_bag import write_run
    from hsv_ros.simulation import simulate

    (tmp_path / 'a_file').write_text('')
    write_run(simulate({'duration': 0.5}), tmp_path / 'run.mcap')
    fill = {'file': str(tmp_path / 'a_file'), 'mcap': str(tmp_path / 'run.mcap'), 'tmp': str(tmp_path)}
    assert main([a.format(**fill) for a in args]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert said in err[-1] and 'Traceback' not in '\n'.join(err), err


def test_a_scenarios_value_over_the_parameter_files_is_noted(tmp_path: Path,
                                                            capfd: pytest.CaptureFixture[str]) -> None:
    """`--scenario short` flies 20 s whatever the file says; a file that says 5 s is told so (before: silently)."""
    params = tmp_path / 'p.yaml'
    params.write_text('hsv_plant_node:\n  ros__parameters:\n    duration: 5.0\n')
    base = ['sil', '--engine', 'direct', '--no-record', '--case', 'nominal', '--quiet', '--params', str(params),
            '--scenario', 'short', '--out', str(tmp_path / 'run')]
    assert main(base) == 0
    captured = capfd.readouterr()
    assert f"--scenario short flies duration 20.0, not the 5.0 of {params}" in captured.err
    assert '20 s each' in captured.out
    assert main([*base, '-p', 'duration:=5.0']) == 0  # said on the command line: flown, nothing to note
    captured = capfd.readouterr()
    assert 'note' not in captured.err and '5 s each' in captured.out


def test_hsv_plot_says_a_recording_is_incomplete(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """A recording cut by a stop draws, and `hsv plot` says it lacks stamps (an attack's finding: silently)."""
    from hsv_ros.ros.run_bag import write_run
    from hsv_ros.simulation import simulate

    path = tmp_path / 'cut.mcap'
    write_run(simulate({'duration': 0.5}), path,
              {'hsv_recording': {'complete': 'false', 'completeness': '/clock: stamps 0 to 0.49 s, expected 0 to 2 s'}})
    assert main(['plot', str(path), '--out', str(tmp_path / 'figs')]) == 0
    assert f'hsv plot: warning: {path}: recording incomplete: /clock: stamps 0 to 0.49 s' in capfd.readouterr().err
