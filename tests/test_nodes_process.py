"""The node executables as processes: bad start-up parameters, SIGINT and SIGTERM."""
from __future__ import annotations

import signal
import subprocess
from pathlib import Path

import pytest
from ros_fixtures import PYTHON, node_env, start_node, stop, wait_for

MODULES = {'plant': 'hsv_plant_node.node', 'reference': 'hsv_reference_node.node',
           'controller': 'hsv_controller_node.node'}


@pytest.mark.parametrize(('node', 'args', 'named'), [
    ('controller', ['-p', 'lam:=-1.0'], 'lam'),
    ('plant', ['-p', 'gamma0:=1.0'], 'gamma0'),
    ('reference', ['-p', 'k_h:=0.0'], 'k_h'),
])
def test_bad_start_up_parameter_exits_with_one_line_naming_it(ros_domain_id: int, node: str, args: list[str],
                                                              named: str) -> None:
    result = subprocess.run([PYTHON, '-m', MODULES[node], '--ros-args', *args], env=node_env(ros_domain_id),
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], result.stderr
    assert 'Traceback' not in result.stderr


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_stops_a_free_running_plant_cleanly(ros_domain_id: int, tmp_path: Path, sig: int) -> None:
    log = tmp_path / 'plant.log'
    proc = start_node(MODULES['plant'], ros_domain_id, '--ros-args', '-p', 'lockstep:=false', '-p',
                      'peer_wait_timeout:=0.1', '-p', 'duration:=100.0', log=log)
    try:
        assert wait_for(lambda: 'starting anyway' in log.read_text(), 20.0), log.read_text()
        proc.send_signal(sig)
        assert stop(proc) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    output = log.read_text()
    assert 'Traceback' not in output and 'FATAL' not in output and 'Exception' not in output, output


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_stops_a_waiting_controller_cleanly(ros_context, ros_domain_id: int, tmp_path: Path,
                                                   sig: int) -> None:
    from rclpy.node import Node

    log = tmp_path / 'controller.log'
    proc = start_node(MODULES['controller'], ros_domain_id, log=log)
    watcher = Node('test_watcher', context=ros_context)
    try:
        assert wait_for(lambda: 'hsv_controller_node' in watcher.get_node_names(), 20.0), 'controller not up'
        proc.send_signal(sig)
        assert stop(proc) == 0
    finally:
        watcher.destroy_node()
        if proc.poll() is None:
            proc.kill()
    assert 'Traceback' not in log.read_text(), log.read_text()


@pytest.mark.parametrize(('program', 'args', 'code'), [
    ('hsv_plant_node', ['--ros-args', '-p', 'duration:=0.5'], 0),
    ('hsv_reference_node', [], 0),
    ('hsv_controller_node', [], 0),
    ('hsv_recorder_node', ['--ros-args', '-p', 'output:={tmp}/r.mcap'], 0),
    ('hsv', ['info', '{tmp}/missing.mcap'], 130),
])
@pytest.mark.parametrize('delay', [0.1, 0.3])
def test_ctrl_c_while_starting_exits_quietly(ros_domain_id: int, tmp_path: Path, program: str, args: list[str],
                                             code: int, delay: float) -> None:
    """SIGINT while the executable still imports (about 0.5 s here) or initialises rclpy: no traceback,
    and the exit code of a SIGINT once running (before the fix: a KeyboardInterrupt traceback)."""
    import time

    exe = Path(PYTHON).parent / program
    if not exe.exists():
        pytest.skip(f'{exe} not installed')
    proc = subprocess.Popen([str(exe), *(a.format(tmp=tmp_path) for a in args)], env=node_env(ros_domain_id),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert 'Traceback' not in out, out
    assert proc.returncode in (code, 2 if program == 'hsv' else code), out  # hsv may be done: no such file
