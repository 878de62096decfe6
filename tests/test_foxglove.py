"""The Foxglove bridge with a real WebSocket client (``websockets``), and the Foxglove layout.

The bridge runs as its own process (``python -m hsv_foxglove_bridge.node``), as ``hsv sil --live``
and ``ros2 run`` start it; the run is a real lock-step run of the node suite on the same domain.
"""
from __future__ import annotations

import asyncio
import json
import re
import socket
import struct
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from ros_fixtures import EXIT_DEADLINE, PYTHON, REPO, START_DEADLINE, node_env, start_node, wait_for

#: With a sensor model and the navigation node: the client sees truth, measurement and estimate.
SHORT: dict[str, Any] = {'duration': 0.5, 'command_timeout': 5.0, 'sensor_profile': 'ins_grade', 'navigation': 'ekf'}
SUBPROTOCOL: Any = 'foxglove.sdk.v1'  # websockets types it as its own Subprotocol (a NewType of str)
OLD_SUBPROTOCOL: Any = 'foxglove.websocket.v1'
LAYOUT = REPO / 'config' / 'foxglove' / 'hsv_sil.json'


def _port(log: Path) -> int | None:
    match = re.search(r'serving \d+ topics on ws://127\.0\.0\.1:(\d+)', log.read_text(errors='replace'))
    return int(match.group(1)) if match else None


@pytest.fixture
def bridge(ros_domain_id: int, tmp_path: Path) -> Iterator[tuple[subprocess.Popen[bytes], int]]:
    """A bridge process on the test's domain, on a free port; stopped (SIGINT, exit 0) afterwards."""
    log = tmp_path / 'bridge.log'
    proc = start_node('hsv_foxglove_bridge.node', ros_domain_id, '--ros-args', '-p', 'port:=0', log=log)
    try:
        assert wait_for(lambda: _port(log) is not None or proc.poll() is not None, START_DEADLINE), log.read_text()
        port = _port(log)
        assert port is not None, log.read_text()
        yield proc, port
    finally:
        proc.send_signal(2)
        code = proc.wait(timeout=EXIT_DEADLINE)
    assert code == 0, log.read_text()


async def _session(port: int, run: Any) -> dict[str, Any]:
    """Connect, take the advertisement, subscribe to every channel, call ``run()`` in a thread, read what came."""
    import websockets

    async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                                  max_size=None) as ws:
        info = json.loads(await ws.recv())
        advertise = json.loads(await ws.recv())
        channels = {c['id']: c for c in advertise['channels']}
        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': cid, 'channelId': cid} for cid in channels]}))
        await asyncio.sleep(0.2)  # the server takes the subscription before the run starts
        result = await asyncio.get_running_loop().run_in_executor(None, run)
        messages: dict[str, list[tuple[int, bytes]]] = {c['topic']: [] for c in channels.values()}
        times: list[int] = []
        loop = asyncio.get_running_loop()
        last = loop.time()  # of the last frame of the run: /diagnostics keeps coming once a second after it
        try:
            while loop.time() - last < 1.0:
                frame = await asyncio.wait_for(ws.recv(), 1.0)
                if isinstance(frame, bytes) and frame[0] == 1:
                    sub, log_time = struct.unpack_from('<IQ', frame, 1)
                    topic = channels[sub]['topic']
                    messages[topic].append((log_time, frame[13:]))
                    if topic != '/diagnostics':
                        last = loop.time()
                elif isinstance(frame, bytes) and frame[0] == 2:
                    times.append(struct.unpack_from('<Q', frame, 1)[0])
                    last = loop.time()
        except TimeoutError:
            pass
        return {'info': info, 'channels': list(channels.values()), 'messages': messages, 'times': times,
                'result': result}


def test_a_client_sees_every_topic_and_the_run_bit_for_bit(bridge: Any, ros_domain_id: int) -> None:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from hsv_ros.ros.bag import schema_text
    from hsv_ros.ros.messages import stamp_ns
    from hsv_ros.ros.topics import TOPICS
    from hsv_sil.collector import RECORDED
    from hsv_sil.inproc import run_inproc
    from hsv_sil.live import bridge_seen

    _proc, port = bridge
    # The run starts once its participant sees the bridge (as hsv sil --live does), so the view starts at t = 0.
    seen = asyncio.run(_session(port, lambda: run_inproc(SHORT, domain_id=ros_domain_id,
                                                         extra_nodes=[bridge_seen(START_DEADLINE, START_DEADLINE)])))
    record = seen['result']
    assert not record.meta['aborted']
    assert seen['info']['name'] == 'hsv_ros' and {'time', 'parameters'} <= set(seen['info']['capabilities'])
    advertised = {c['topic']: c for c in seen['channels']}
    assert set(advertised) == set(TOPICS)
    for topic, channel in advertised.items():
        assert (channel['encoding'], channel['schemaEncoding']) == ('cdr', 'ros2msg')
        assert (channel['schemaName'], channel['schema']) == (TOPICS[topic].type_name,
                                                              schema_text(TOPICS[topic].type_name))
    steps = round(SHORT['duration'] * 100)
    for topic in (t for t in RECORDED if t in record.topics):  # /hsv/state_true only with a sensor model
        trace = record.topics[topic]
        got = seen['messages'][topic]
        assert len(got) == steps == len(trace.t), topic
        for k, (log_time, payload) in enumerate(got):
            msg = deserialize_message(payload, JointState)
            assert log_time == stamp_ns(msg.header.stamp) == round(trace.t[k] * 1e9)
            assert tuple(msg.name) == trace.names and list(msg.position) == list(trace.values[k]), (topic, k)
    assert [t for t, _ in seen['messages']['/clock']] == [round(t * 1e9) for t in record.topics['/hsv/state'].t]
    assert seen['times'] == [t for t, _ in seen['messages']['/clock']]  # the server's time is sim time
    # The same run without a client and without the bridge: the same bits.
    _proc.send_signal(2)
    _proc.wait(timeout=EXIT_DEADLINE)
    alone = run_inproc(SHORT, domain_id=ros_domain_id)
    for topic in (t for t in RECORDED if t in record.topics):  # /hsv/state_true only with a sensor model
        trace = record.topics[topic]
        assert trace.t.tolist() == alone.topics[topic].t.tolist()
        assert trace.values.tobytes() == alone.topics[topic].values.tobytes(), topic


def test_the_nodes_parameters_are_served(bridge: Any, ros_context: Any) -> None:
    from ros_fixtures import Harness

    from hsv_controller_node.node import ControllerNode
    from hsv_reference_node.node import ReferenceNode

    _proc, port = bridge
    harness = Harness(ros_context)
    try:
        controller = harness.add(ControllerNode(context=ros_context))
        harness.add(ReferenceNode(context=ros_context))
        k_V = controller.get_parameter('k_V').value

        async def ask() -> dict[str, Any]:
            import websockets

            async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL]) as ws:
                await ws.recv()
                await ws.recv()
                for _ in range(100):
                    await ws.send(json.dumps({'op': 'getParameters', 'parameterNames': [], 'id': 'all'}))
                    answer = json.loads(await ws.recv())
                    values = {p['name']: p.get('value') for p in answer['parameters']}
                    if '/hsv_controller_node.k_V' in values and '/hsv_reference_node.V_step' in values:
                        return values
                    await asyncio.sleep(0.1)
                return values

        values: dict[str, Any] = {}

        def spin() -> None:
            harness.spin_until(lambda: bool(values), 20.0)

        import threading
        spinner = threading.Thread(target=spin)
        spinner.start()
        try:
            values.update(asyncio.run(ask()))
        finally:
            values.setdefault('done', True)
            spinner.join()
        assert values['/hsv_controller_node.k_V'] == k_V
        assert values['/hsv_reference_node.V_step'] == harness.nodes[-1].get_parameter('V_step').value
    finally:
        harness.close()


def test_an_old_client_is_refused(bridge: Any) -> None:
    import websockets

    _proc, port = bridge

    async def connect() -> None:
        async with websockets.connect(f'ws://127.0.0.1:{port}', subprotocols=[OLD_SUBPROTOCOL]):
            pass

    with pytest.raises(websockets.InvalidStatus, match='400'):
        asyncio.run(connect())


def test_a_port_in_use_is_one_line_and_exit_2(ros_domain_id: int) -> None:
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = subprocess.run([PYTHON, '-m', 'hsv_foxglove_bridge.node', '--ros-args', '-p', f'port:={port}'],
                              env=node_env(ros_domain_id), capture_output=True, text=True, timeout=START_DEADLINE)
    assert done.returncode == 2
    assert done.stderr.strip() == f'hsv_foxglove_bridge: cannot serve on 127.0.0.1:{port}: Address already in use'


def _generator() -> Any:
    import importlib.util

    spec = importlib.util.spec_from_file_location('make_layout', LAYOUT.parent / 'make_layout.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_layout_path_names_the_signal_of_its_label() -> None:
    """Plot paths address JointState entries by index: each index must be the signal its label names (its first
    word: topics.py's and the controller's orders); the script's names and limits are the suite's."""
    from hsv_ros import signals
    from hsv_ros.configuration import Config
    from hsv_ros.control.registry import controller_class
    from hsv_ros.ros.topics import TOPICS

    generator = _generator()
    assert LAYOUT.read_text() == generator.text(), 'run python config/foxglove/make_layout.py'
    layout = json.loads(LAYOUT.read_text())
    config = Config()
    names = {**{t.name: t.signals for t in TOPICS.values()},
             signals.TOPIC_INTERNALS: controller_class(config.controller).INTERNALS}
    script = layout['userNodes']['hsv_errors']['sourceCode']
    outputs = set(re.findall(r'^\s+(\w+): ', script, re.MULTILINE)) | set(re.findall(r'(\w+): -?[\d.]+', script))
    plotted = 0
    for panel, body in layout['configById'].items():
        for item in body.get('paths', []):
            plotted += 1
            value = item['value']
            if value.startswith(generator.SCRIPT_OUTPUT + '.'):
                assert value.split('.', 1)[1] in outputs, value
                continue
            match = re.fullmatch(r'(/[\w/]+)\.position\[(\d+)\](\.@degrees)?', value)
            assert match, value
            topic, k = match.group(1), int(match.group(2))
            assert topic in TOPICS and names[topic][k] == item['label'].split(' ')[0], (panel, item)
    assert plotted >= 30
    for who, name in re.findall(r'at\((s|m), "(\w+)"\)', script):
        assert name in (signals.STATE if who == 's' else signals.REFERENCE), name
    assert f'delta_e_max_deg: {config.elevator_limit_deg!r}' in script
    assert f'beta_min: {config.beta_min!r}, beta_max: {config.beta_max!r}' in script
    assert layout['configById']['DiagnosticSummary!diagnostics']['topicToRender'] == '/diagnostics'
    ids = set(re.findall(r'"(\w+![\w]+)"', json.dumps(layout['layout'])))
    assert ids == set(layout['configById'])


def test_hsv_sil_live_refuses_a_port_in_use(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        done = subprocess.run([PYTHON, '-m', 'hsv_sil.cli', 'sil', '--scenario', 'short', '--live', str(port),
                               '--out', str(tmp_path)], env=node_env(0), capture_output=True, text=True,
                              timeout=START_DEADLINE)
    assert done.returncode == 2
    assert done.stderr.strip() == f'hsv sil: port {port} on 127.0.0.1 is not free (Address already in use)'
