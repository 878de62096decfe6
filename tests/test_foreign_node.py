"""A node of another make in the suite's place: plain rclpy controllers fly and record with the suite's nodes.

- ``tests/foreign_controller.py`` (rclpy and sensor_msgs only, no internals, no parameters of the
  suite, signs nothing), started in the controller's role the ROS way
  (``--ros-args -r __node:=hsv_controller_node``) beside the suite's plant, reference and recorder,
  each its own process, as the issue that found the recorder's segmentation fault ran them; and
  made to break the contract (docs/interface.md): one line naming node, topic and stamp;
- ``examples/foreign_controller/pd_controller_node.py``, the example PD law as a plain node that
  signs, through ``hsv sil --external`` and the pytest plugin, against the plugin form of the law.
"""
from __future__ import annotations

import importlib.util
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import ModuleType

import pytest
from mcap.reader import make_reader
from ros_fixtures import REPO, node_env

FOREIGN = Path(__file__).with_name('foreign_controller.py')
EXAMPLE = REPO / 'examples' / 'foreign_controller' / 'pd_controller_node.py'
ROLE = ['--ros-args', '-r', '__node:=hsv_controller_node']
#: The gains of example_pd's plugin form that the example node has as its defaults (pd.yaml).
PD = {'pd_k_V': 0.1, 'pd_k_gamma': 8.0, 'pd_k_theta': 8.0, 'pd_k_Q': 4.0}


def _node(module: str, *args: str) -> list[str]:
    return [sys.executable, '-m', module, *args]


def _fly(domain: int, tmp_path: Path, controller: list[str]) -> tuple[int, str, dict[str, int]]:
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
                                           f'output:={tmp_path / "run.mcap"}', '-p', 'use_sim_time:=true',
                                           '-p', 'parameter_wait:=3.0'),
                                     env=env, stdout=logs['recorder'], stderr=subprocess.STDOUT)}
    try:
        plant = subprocess.run(_node('hsv_plant_node.node', '--state-subscribers', '3', '--wait-for',
                                     'hsv_recorder_node', '--ros-args', '-p', 'duration:=2.0',
                                     '-p', 'peer_wait_timeout:=60.0'),
                               env=env, stdout=logs['plant'], stderr=subprocess.STDOUT, timeout=120)
        # The last samples may still be on their way to the recorder process when the plant exits, and a
        # recorder stopped by a signal keeps what DDS delivered (1 run in about 8 here lost 2): let them land.
        time.sleep(1.0)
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


@pytest.mark.parametrize('services', ['', 'no-parameter-service'])
def test_a_foreign_controller_flies_lock_step_and_is_recorded_complete(ros_domain_id: int, tmp_path: Path,
                                                                       services: str) -> None:
    code, plant_log, codes = _fly(ros_domain_id, tmp_path, [sys.executable, str(FOREIGN), services, *ROLE])
    recorder_log = (tmp_path / 'recorder.log').read_text()
    assert 'Segmentation fault' not in recorder_log and codes == {'controller': 0, 'reference': 0, 'recorder': 0}, \
        (codes, recorder_log[-2000:])
    assert code == 0 and 'run over: 200 of 200 steps' in plant_log, plant_log
    assert 'peers not matched' not in plant_log  # it waited for nothing the controller does not publish
    with open(tmp_path / 'run.mcap', 'rb') as f:  # an independent reader
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert counts['/hsv/state'] == counts['/hsv/reference'] == counts['/hsv/actuator_cmd'] == 200
    assert '/hsv/controller/internals' not in counts
    assert metadata['hsv_recording']['complete'] == 'true', metadata['hsv_recording']
    foreign = metadata['hsv_run']['foreign.hsv_controller_node']
    told = 'told no parameters' + (' (no parameter service)' if services else '')
    assert foreign.startswith(f'{told}; publishes /hsv/actuator_cmd gid '), foreign
    assert not any(key.startswith('hsv_controller_node.') for key in metadata['hsv_parameters'])
    assert metadata['hsv_parameters']['hsv_plant_node.duration'] == '2.0'

    info = _hsv('info', str(tmp_path / 'run.mcap'))
    assert info.returncode == 0, info.stderr
    line = next(ln for ln in info.stdout.splitlines() if ln.startswith('Controller:'))
    assert f'not the suite\'s: a node of another make as hsv_controller_node, {told}' in line
    assert foreign.rsplit('gid ', 1)[1] in line  # its GID

    verify = _hsv('replay', '--verify-controller', str(tmp_path / 'run.mcap'))
    assert verify.returncode == 2 and verify.stdout == '', (verify.returncode, verify.stdout)
    assert verify.stderr.count('\n') == 1 and 'is not one of the suite\'s' in verify.stderr
    assert 'cannot be re-flown' in verify.stderr


def _example() -> ModuleType:
    spec = importlib.util.spec_from_file_location('pd_controller_node', EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_example_node_imports_only_rclpy_and_message_packages() -> None:
    imported = set(re.findall(r'^(?:from|import) (\w+)', EXAMPLE.read_text(), re.M))
    assert imported == {'__future__', 'hashlib', 'hmac', 'os', 'sys', 'typing', 'rclpy', 'sensor_msgs'}, imported


def test_the_example_nodes_trim_is_the_suites() -> None:
    """The trim the example node has as constants is the one example_pd computes at the default initial state."""
    from hsv_ros.configuration import Config
    from hsv_ros.trim import trim
    from hsv_ros.vehicle import Vehicle

    config = Config()
    point = trim(Vehicle(), config.V0, config.h0)
    text = EXAMPLE.read_text()
    for name, value in (('alpha_trim', point.alpha), ('delta_e_trim', point.delta_e), ('beta_trim', point.beta)):
        assert f"('{name}', {value!r})" in text, name
    assert f"('period', {config.control_period!r})" in text


@pytest.fixture
def plugin_pd(monkeypatch: pytest.MonkeyPatch) -> type:
    """example_pd, the plugin form of the example node's law (examples/hsv_example_controllers)."""
    from hsv_ros.control import registry

    monkeypatch.syspath_prepend(str(REPO / 'examples' / 'hsv_example_controllers'))
    monkeypatch.setattr(registry, '_CONTROLLERS', dict(registry._CONTROLLERS))
    from hsv_example_controllers.pd import PDController  # type: ignore[import-not-found]
    return PDController


@pytest.mark.ros
def test_hsv_sil_external_flies_the_example_node_as_the_plugin_flies_bit_for_bit(tmp_path: Path,
                                                                                 plugin_pd: type) -> None:
    from hsv_ros.ros.run_bag import read_run
    from hsv_sil.testing import assert_records_equal, fly_direct

    command = shlex.join([sys.executable, str(EXAMPLE), *ROLE])
    done = _hsv('sil', '--case', 'nominal', '--duration', '3', '--out', str(tmp_path), '--quiet',
                '--external', f'controller={command}')
    assert done.returncode == 0, done.stderr
    assert 'figures (from the recordings)' in done.stdout and (tmp_path / 'internals.png').exists()
    run = json.loads((tmp_path / 'run.json').read_text())
    assert run['authenticated'] is True and run['external'] == {'hsv_controller_node': command}
    log = (tmp_path / 'nominal-hsv_controller_node.log').read_text()
    assert 'without the run\'s code' not in log  # it took every suite sample: the codes check out both ways
    record = read_run(tmp_path / 'nominal.mcap')
    assert record.meta['hsv_recording']['complete'] == 'true'
    assert record.meta['hsv_recording']['authenticated'] == 'true'
    assert_records_equal(record, fly_direct({**PD, 'duration': 3.0}, controller=plugin_pd).record, 'example_pd')
    info = _hsv('info', str(tmp_path / 'nominal.mcap')).stdout
    assert re.search(r'^Controller: +not the suite\'s: a node of another make as hsv_controller_node, started by '
                     r'hsv sil --external: .*; publishes /hsv/actuator_cmd gid [0-9a-f]+, '
                     r'/hsv/controller/internals gid [0-9a-f]+$', info, re.M), info


@pytest.mark.ros
def test_the_plugin_flies_the_example_node_in_process_as_the_plugin_flies_bit_for_bit(hsv_sil, plugin_pd: type
                                                                                       ) -> None:
    from hsv_sil.testing import assert_records_equal, fly_direct

    node = _example().PDControllerNode
    result = hsv_sil({'duration': 3.0}, nodes=[lambda **kw: node(cli_args=ROLE, **kw)], replace=['controller'])
    mine, = result.nodes
    assert result.verdict['completed'] and mine.answered == (2, 990_000_000)  # it answered the last state
    assert_records_equal(result.record, fly_direct({**PD, 'duration': 3.0}, controller=plugin_pd).record,
                         'example_pd')


@pytest.mark.ros
def test_with_the_navigation_filter_the_example_node_reads_the_estimate_bit_for_bit(hsv_sil, plugin_pd: type
                                                                                    ) -> None:
    """docs/interface.md: with navigation on a controller of another make reads /hsv/navigation; the example
    node told so flies as the plugin does on the direct engine, with the filter between."""
    from hsv_ros import signals
    from hsv_sil.testing import assert_records_equal, fly_direct

    node = _example().PDControllerNode
    navigated = {'duration': 2.0, 'sensor_profile': 'ins_grade', 'navigation': 'ekf'}
    reads = [*ROLE, '-p', f'state_topic:={signals.TOPIC_NAVIGATION}']
    result = hsv_sil(navigated, nodes=[lambda **kw: node(cli_args=reads, **kw)], replace=['controller'])
    assert result.verdict['completed'] and result.nodes[0].answered == (1, 990_000_000)
    assert len(result.record[signals.TOPIC_NAVIGATION]) == 200
    assert_records_equal(result.record, fly_direct({**PD, **navigated}, controller=plugin_pd).record, 'example_pd')


@pytest.mark.ros
def test_hsv_sil_waits_for_a_node_the_user_starts_and_says_what_to_give_it(tmp_path: Path) -> None:
    hsv = subprocess.Popen([sys.executable, '-m', 'hsv_sil.cli', 'sil', '--case', 'nominal', '--duration', '1',
                            '--no-record', '--quiet', '--external', 'controller', '-p', 'peer_wait_timeout:=60.0'],
                           cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    node = None
    try:
        assert hsv.stderr is not None
        line = hsv.stderr.readline()
        said = re.fullmatch(r'hsv sil: waiting for your hsv_controller_node \(start it with ROS_DOMAIN_ID=(\d+) '
                            r'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST HSV_AUTH_KEY_FILE=(\S+) and '
                            r'--ros-args -r __node:=hsv_controller_node\)\n', line)
        assert said, line
        env = {**os.environ, 'ROS_DOMAIN_ID': said[1], 'HSV_AUTH_KEY_FILE': said[2]}
        node = subprocess.Popen([sys.executable, str(EXAMPLE), *ROLE], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        out, err = hsv.communicate(timeout=120)
        assert hsv.returncode == 0, err
        assert '| nominal |' in out
    finally:
        for proc in (hsv, node):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()


@pytest.mark.ros
@pytest.mark.parametrize(('misbehaviour', 'said'), [
    ('names', r'no command for t=0\.500 s within command_timeout=1 s; refused: bad command on /hsv/actuator_cmd: '
              r'missing signal\(s\) delta_e_cmd, beta_cmd; /hsv/actuator_cmd publishers: '
              r'/hsv_controller_node \(gid [0-9a-f]+'),
    ('nan', r'no command for t=0\.500 s .*refused: bad command on /hsv/actuator_cmd: non-finite value of delta_e_cmd; '
            r'/hsv/actuator_cmd publishers: /hsv_controller_node \(gid '),
    ('stamp', r'no command for t=0\.500 s .*refused: command stamp 500000001 ns is off the 10000000 ns grid of '
              r'the run; /hsv/actuator_cmd publishers: /hsv_controller_node \(gid '),
    ('late', r'no command for t=0\.500 s within command_timeout=1 s; /hsv/actuator_cmd publishers: '
             r'/hsv_controller_node \(gid '),
    ('twice', r'conflict on /hsv/actuator_cmd at stamp 500000000 ns: a second, different message for a stamp '
              r'already taken; publishers: /hsv_controller_node \(gid '),
    ('unsigned', r'no command for t=0\.000 s .*refused: a command unauthenticated \(without the run\'s code: does '
                 r'the controller sign\? docs/interface.md\); /hsv/actuator_cmd publishers: /hsv_controller_node'),
    # the node missing only (the suite's reference was there: an attack's finding, the line named both)
    ('absent', r'the run\'s collector did not match your hsv_controller_node within peer_wait_timeout \(2 s\)'),
])
def test_bad_behaviour_of_a_foreign_controller_is_one_line_naming_node_topic_and_stamp(
        tmp_path: Path, misbehaviour: str, said: str) -> None:
    command = shlex.join([sys.executable, str(FOREIGN), misbehaviour, *ROLE])
    external = {'absent': 'controller', 'unsigned': f'controller={shlex.join([sys.executable, str(FOREIGN), *ROLE])}'
                }.get(misbehaviour, f'controller={command}')
    done = _hsv('sil', '--case', 'nominal', '--duration', '1', '--no-record', '--quiet', '--out', str(tmp_path),
                '-p', 'command_timeout:=1.0', '-p', 'peer_wait_timeout:=2.0', '--external', external,
                *([] if misbehaviour == 'unsigned' else ['--unauthenticated']))
    assert done.returncode == 1, (done.returncode, done.stderr)
    assert 'Traceback' not in done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert re.search(said, last), last


@pytest.mark.ros
def test_hsv_sil_external_flies_a_foreign_reference_with_the_suites_controller(tmp_path: Path) -> None:
    from hsv_ros.ros.run_bag import read_run

    command = shlex.join([sys.executable, str(Path(__file__).with_name('foreign_reference.py')),
                          '--ros-args', '-r', '__node:=hsv_reference_node'])
    done = _hsv('sil', '--case', 'nominal', '--duration', '2', '--out', str(tmp_path), '--quiet', '--no-plot',
                '--unauthenticated', '--external', f'reference={command}')
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / 'run.json').read_text())['authenticated'] is False
    record = read_run(tmp_path / 'nominal.mcap')
    h_c = record['/hsv/reference']['h_c']
    assert len(h_c) == 200 and h_c[-1] == 33528.0 + 10.0 * 1.99  # the foreign reference's, every stamp
    assert record.meta['hsv_recording']['complete'] == 'true'
    assert record.meta['hsv_run']['foreign.hsv_reference_node'].startswith('started by hsv sil --external: ')
    assert not any(k.startswith('hsv_reference_node.') for k in record.meta['hsv_parameters'])
    assert record.meta['parameters']['controller'] == 'ii'  # the suite's controller flew it
    info = _hsv('info', str(tmp_path / 'nominal.mcap')).stdout
    assert re.search(r'^Authenticated: +no$', info, re.M) and re.search(r"^Controller: +the suite's 'ii'", info, re.M)


@pytest.mark.parametrize(('args', 'said'), [
    (['--external', 'plant=my_plant'], "hsv sil: --external 'plant=my_plant': no such role (roles: controller, "
                                       "reference; the plant is the suite's)"),
    (['--external', 'controller', '--external', 'controller=x'], 'hsv sil: --external controller: given twice'),
    (['--external', 'controller=python "my node.py'], "hsv sil: --external 'controller=python \"my node.py': "
                                                      'No closing quotation'),
    (['--engine', 'direct', '--external', 'controller'],
     'hsv sil: --external needs the node suite (--engine inproc or processes)'),
    (['--engine', 'direct', '--unauthenticated'],
     'hsv sil: --unauthenticated applies to the node suite (--engine inproc or processes)'),
])
def test_a_bad_external_is_one_line_exit_2(tmp_path: Path, args: list[str], said: str) -> None:
    done = _hsv('sil', '--case', 'nominal', '--duration', '1', '--no-record', '--out', str(tmp_path), *args)
    assert (done.returncode, done.stderr) == (2, said + '\n')


RAISING_TASK = '''
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.task import Future
rclpy.init()
node = Node('one')
executor = EventsExecutor()
executor.add_node(node)
future = Future(executor=executor)
future.add_done_callback(lambda f: {}['control_rate_hz'])
future.set_result(None)
executor.spin_until_future_complete(Future(), timeout_sec=1.0)
print('survived')
'''


def test_rclpy_events_executor_dies_when_a_done_callback_raises(ros_domain_id: int) -> None:
    """Why the suite's nodes take their futures' results in timers: with one node on rclpy 7.1's EventsExecutor a
    done callback that raises kills the process (ros2/rclpy#1641, fixed upstream by ros2/rclpy#1718), as the
    recorder's KeyError on a foreign controller's answer did. Should this fail, rclpy has the fix."""
    done = subprocess.run([sys.executable, '-c', RAISING_TASK], env=node_env(ros_domain_id), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == -signal.SIGSEGV and 'survived' not in done.stdout, (done.returncode, done.stderr[-500:])


@pytest.mark.ros
def test_hsv_sil_external_flies_as_processes_too(tmp_path: Path, plugin_pd: type) -> None:
    from hsv_ros.ros.run_bag import read_run
    from hsv_sil.testing import assert_records_equal, fly_direct

    done = _hsv('sil', '--engine', 'processes', '--case', 'nominal', '--duration', '1', '--out', str(tmp_path),
                '--quiet', '--no-plot', '--external', f'controller={shlex.join([sys.executable, str(EXAMPLE), *ROLE])}')
    assert done.returncode == 0, done.stderr
    record = read_run(tmp_path / 'nominal.mcap')
    assert record.meta['hsv_recording']['complete'] == 'true'
    assert 'foreign.hsv_controller_node' in record.meta['hsv_run']
    assert_records_equal(record, fly_direct({**PD, 'duration': 1.0}, controller=plugin_pd).record, 'example_pd')
