"""A node of another make in the suite's place: a plain rclpy controller flies and records with the suite's nodes.

The controller is ``tests/foreign_controller.py`` (rclpy and sensor_msgs only, no internals, no
parameters of the suite), started in the controller's role the ROS way
(``--ros-args -r __node:=hsv_controller_node``) beside the suite's plant, reference and recorder,
each its own process, as the issue that found the recorder's segmentation fault ran them
(docs/interface.md).
"""
from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader
from ros_fixtures import REPO, node_env

FOREIGN = Path(__file__).with_name('foreign_controller.py')
ROLE = ['--ros-args', '-r', '__node:=hsv_controller_node']


def _node(module: str, *args: str) -> list[str]:
    return [sys.executable, '-m', module, *args]


def _fly(domain: int, tmp_path: Path, controller: list[str], *plant_args: str) -> tuple[int, str, dict[str, int]]:
    """Foreign controller, reference and recorder, then the plant waiting for the recorder; the plant's exit
    code and log, and the others' exit codes after SIGINT."""
    env = {**node_env(domain), 'PYTHONFAULTHANDLER': '1'}
    logs = {name: (tmp_path / f'{name}.log').open('wb')  # closed below
            for name in ('controller', 'reference', 'recorder', 'plant')}
    procs = {
        'controller': subprocess.Popen(controller, env=env, stdout=logs['controller'], stderr=subprocess.STDOUT),
        'reference': subprocess.Popen(_node('hsv_reference_node.node', '--ros-args', '-p', 'duration:=2.0'),
                                      env=env, stdout=logs['reference'], stderr=subprocess.STDOUT),
        'recorder': subprocess.Popen(_node('hsv_recorder_node.node', '--ros-args', '-p',
                                           f'output:={tmp_path / "run.mcap"}', '-p', 'use_sim_time:=true'),
                                     env=env, stdout=logs['recorder'], stderr=subprocess.STDOUT)}
    try:
        plant = subprocess.run(_node('hsv_plant_node.node', '--state-subscribers', '3', '--wait-for',
                                     'hsv_recorder_node', '--ros-args', '-p', 'duration:=2.0',
                                     '-p', 'peer_wait_timeout:=60.0', *plant_args),
                               env=env, stdout=logs['plant'], stderr=subprocess.STDOUT, timeout=120)
        for proc in procs.values():
            proc.send_signal(signal.SIGINT)
        codes = {name: proc.wait(timeout=30) for name, proc in procs.items()}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        for log in logs.values():
            log.close()
    return plant.returncode, (tmp_path / 'plant.log').read_text(), codes


def _hsv(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'hsv_sil.cli', *args], capture_output=True, text=True, timeout=120,
                          cwd=REPO)


def test_a_foreign_controller_flies_lock_step_and_is_recorded_complete(ros_domain_id: int, tmp_path: Path) -> None:
    code, plant_log, codes = _fly(ros_domain_id, tmp_path, [sys.executable, str(FOREIGN), *ROLE])
    recorder_log = (tmp_path / 'recorder.log').read_text()
    assert 'Segmentation fault' not in recorder_log and codes == {'controller': 0, 'reference': 0, 'recorder': 0}, \
        (codes, recorder_log[-2000:])
    assert code == 0 and 'run over: 200 of 200 steps' in plant_log, plant_log
    assert 'peers not matched' not in plant_log  # it waited for nothing the controller does not publish
    with open(tmp_path / 'run.mcap', 'rb') as f:  # an independent reader
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert counts['/hsv/state'] == counts['/hsv/reference'] == counts['/hsv/actuator_cmd'] == 200
    assert '/hsv/controller/internals' not in counts
    assert metadata['hsv_recording']['complete'] == 'true', metadata['hsv_recording']
    foreign = metadata['hsv_run']['foreign.hsv_controller_node']
    assert foreign.startswith('told no parameters; publishes /hsv/actuator_cmd gid '), foreign
    assert not any(key.startswith('hsv_controller_node.') for key in metadata['hsv_parameters'])
    assert metadata['hsv_parameters']['hsv_plant_node.duration'] == '2.0'

    info = _hsv('info', str(tmp_path / 'run.mcap'))
    assert info.returncode == 0, info.stderr
    line = next(ln for ln in info.stdout.splitlines() if ln.startswith('Controller:'))
    assert 'not the suite\'s: a node of another make as hsv_controller_node, told no parameters' in line
    assert foreign.rsplit('gid ', 1)[1] in line  # its GID

    verify = _hsv('replay', '--verify-controller', str(tmp_path / 'run.mcap'))
    assert verify.returncode == 2 and verify.stdout == '', (verify.returncode, verify.stdout)
    assert verify.stderr.count('\n') == 1 and 'is not one of the suite\'s' in verify.stderr
    assert 'cannot be re-flown' in verify.stderr
