"""A flood of malformed messages on every topic, from real rclpy publishers, a process a topic (tests/flooder.py).

An authenticated run (in process, and as processes) under the flood (1000 messages a second on each of 11
topics, as the flooders count them; faster floods: bench/flood.py) ends as
without it: bit for bit equal to the direct engine, its recording complete, every message in it read by
rosbags and by the MCAP ROS 2 decoder Foxglove's tools use (mcap-ros2-support); what it refused is counted
by topic, reason and publisher. An unauthenticated recording holds only the suite's samples (docs/faults.md).
"""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from flooder import FLOODED, RUN, not_recorded, sent_rates
from ros_fixtures import START_DEADLINE, node_env, wait_for
from test_sil_runs import assert_bitwise_equal

from hsv_ros import signals
from hsv_ros.simulation import simulate

pytestmark = pytest.mark.ros

FLOODER = Path(__file__).with_name('flooder.py')
#: Messages a second on each of the 11 topics (x 11 in all), by engine. The run stays exact and its recording
#: complete up to 3000 asked as processes and 10 000 in process (bench/flood.py, docs/benchmarks.md "Under a
#: flood"). As processes that needs the plant's wait for the recorder's word that it holds every stamp
#: (``held``): without it the recording lost its last stamps in 1 of 9 flights at 1000 (the flood makes the
#: recorder's middleware drop some of the suite's samples, and the writers exited before DDS sent them again).
RATE = {'inproc': 1000, 'processes': 1000}
#: The least share of its :data:`RATE` each flooder must have kept up over the test (it catches up after a stall): the
#: run was flown under a flood, not under a trickle. Not the whole rate: beside a second test worker the 11 flooder
#: processes share two cores with the run's own, and one of them fell just short of 0.8 twice on 2026-12-25 (13:51,
#: 14:12 UTC) in runs that were exact and complete; bench/flood.py measures the rates each flight reached.
SENT_SHARE = 0.5


class Flood:
    """The flooder on a domain (``tests/flooder.py``, a process a topic in a process group of its own)."""

    def __init__(self, domain_id: int, log: Path, rate: int) -> None:
        self.log, self.rate = log, rate
        with open(log, 'wb') as out:
            self.proc = subprocess.Popen([sys.executable, str(FLOODER), '--rate', str(rate), '--seconds', '900'],
                                         env={**node_env(domain_id), 'PYTHONFAULTHANDLER': '1'}, stdout=out,
                                         stderr=subprocess.STDOUT, start_new_session=True)
        self.rates: dict[str, float] | None = None

    def stop(self) -> dict[str, float]:
        """Stop every flooder and give what each sent a second over its life (its own count)."""
        if self.rates is not None:
            return self.rates
        os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGABRT)  # every flooder's fault handler writes its stacks to the log
            time.sleep(3)
            self.proc.kill()
            self.proc.wait()
        # a topic's process stuck in a publish outlives SIGTERM (one flooded /hsv/setpoint for 36 min after its
        # test, 2026-12-25): none survives the test
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        text = self.log.read_text()
        print(text)  # how many each sent, for the docs
        self.rates = sent_rates(text)
        return self.rates


@pytest.fixture
def flood(ros_domain_id: int, tmp_path: Path, engine: str) -> Any:
    """The flooder at the engine's :data:`RATE` on the test's domain, publishing from before the run starts until the
    test stops it (or its end)."""
    running = Flood(ros_domain_id, tmp_path / 'flooder.log', RATE[engine])
    try:
        assert wait_for(lambda: 'flooding' in running.log.read_text(), START_DEADLINE), running.log.read_text()
        yield running
    finally:
        running.stop()


def read_back(path: Path) -> dict[str, int]:
    """Messages per topic of the recording, each decoded by rosbags and by mcap-ros2-support's decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    counts: dict[str, int] = {}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema is not None
            store.deserialize_cdr(message.data, schema.name)
            assert decoded is not None
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def recording(path: Path) -> dict[str, str]:
    from hsv_ros.ros.bag import BagReader

    with BagReader(path) as bag:
        return dict(bag.metadata['hsv_recording'])


@pytest.mark.parametrize('engine', ['inproc', 'processes'])
def test_an_authenticated_run_under_a_flood_on_every_topic_is_exact_and_its_recording_complete(
        engine: str, ros_domain_id: int, tmp_path: Path, flood: Flood) -> None:
    from hsv_recorder_node.node import WALL_KEY
    from hsv_sil.suite import run

    direct = simulate(RUN)
    path = tmp_path / 'run.mcap'
    start = time.monotonic()
    record = run(engine, RUN, record_path=path, domain_id=ros_domain_id, authenticate=True,
                 allow_runtime_changes=False)  # as hsv sil flies it: a stranger's setpoint without the code is refused
    wall = time.monotonic() - start
    assert record.meta['aborted'] is None, record.meta['aborted']
    assert_bitwise_equal(record, direct)
    stats = recording(path)
    assert stats['complete'] == 'true', {topic: line for topic, line in stats.items()
                                         if ' missing' in line and ' 0 missing' not in line} or stats
    counts = read_back(path)
    steps = direct.meta['steps']
    looped = (signals.TOPIC_CLOCK, signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND,
              signals.TOPIC_INTERNALS)
    for topic in looped:
        assert counts[topic] >= steps, (topic, counts, stats)  # the suite's, and its re-sent states
    recorded_s = float(stats[WALL_KEY])  # the recorder's time under the flood (started before, stopped after)
    taken = {topic: not_recorded(line) / recorded_s for topic, line in stats.items() if topic in FLOODED}
    sent = flood.stop()
    print(f'{engine}: {wall:.1f} s, recorded {recorded_s:.1f} s; a second, sent by the flooder / refused at the '
          'recorder: ' + ', '.join(f'{t} {sent.get(t, 0):.0f} / {taken.get(t, 0):.0f}' for t in FLOODED))
    # the flood as asked, on every topic, from before the run to after it (what reached the recorder is what DDS
    # let through, after discovery matched each flooder: printed; a run can end before that, 0 a second on
    # /hsv/state once in a fresh clone's make test, 2026-12-25 05:43 UTC)
    assert set(sent) == set(FLOODED), sent
    assert all(r >= SENT_SHARE * flood.rate for r in sent.values()), sent
    assert signals.TOPIC_SETPOINT not in counts, stats  # every setpoint of the flood was not one
    if engine == 'inproc':  # the nodes' own counts (a process's are in its /diagnostics)
        for node in ('hsv_reference_node', 'hsv_controller_node', 'hsv_plant_node'):
            assert sum(record.meta['refused'][node].values()) > 0, record.meta['refused']


@pytest.mark.parametrize(('name', 'why'), [
    ('intruder', 'not from a suite publisher (not recorded; from /intruder (gid '),  # by its GID
    ('hsv_plant_node', 'stamp not of the run (not recorded; from /hsv_plant_node (gid '),  # the plant's name: by stamp
])
def test_an_unauthenticated_recording_keeps_no_foreign_stamp(ros_domain_id: int, tmp_path: Path, name: str,
                                                             why: str) -> None:
    """A well-formed state stamped +1000 s from a foreign node: refused by the nodes (a stamp ahead) and by
    the recorder (from a publisher that is not the suite's; under the plant's node name, past the run's end):
    the recording is complete, its stamp range the run's."""
    from intruder import Intruder, factory
    from rclpy.parameter import Parameter

    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.ros.run_bag import run_metadata
    from hsv_sil.inproc import run_inproc

    values = {'duration': 0.5, 'uncertainty_case': 'minus40', 'command_timeout': 2.0}
    direct = simulate(values)
    path = tmp_path / 'run.mcap'
    meta = tmp_path / 'meta.yaml'
    import yaml

    meta.write_text(yaml.safe_dump(run_metadata(values, 'inproc', '')))

    def recorder(context: Any, keyed: list[Any]) -> RecorderNode:
        return RecorderNode(context=context, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('metadata', value=str(meta)), *keyed])

    made: list[Intruder] = []
    state = list(direct[signals.TOPIC_STATE].values[20])
    record = run_inproc(values, domain_id=ros_domain_id, recorder=recorder, extra_nodes=[factory(
        made, topic=signals.TOPIC_STATE, names=signals.STATE, values=state, stamp_ns=1000 * 10**9 + 200_000_000,
        trigger=signals.TOPIC_STATE, at_ns=200_000_000, name=name)])
    assert made[0].sent == 1, 'the intruder never struck'
    assert record.meta['aborted'] is None, record.meta['aborted']
    assert_bitwise_equal(record, direct)
    stats = recording(path)
    assert stats['complete'] == 'true', stats
    assert stats[signals.TOPIC_STATE].startswith(f'50 messages, 50 stamps, 0 missing, 1 {why}'), stats


def test_hsv_sil_says_what_it_refused(ros_domain_id: int, tmp_path: Path) -> None:
    """The console and metrics.json say what the nodes refused (an attack's finding: the counts were only in
    the recording's metadata, and the summary said nothing of 26 000 refused messages). The stranger: a
    publisher of this process sending malformed states all the run long."""
    import json
    import random
    import threading

    import rclpy
    from flooder import _accepted, garbage
    from rclpy.context import Context
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from hsv_ros.ros import topics

    context = Context()  # not leased (ros_context is): the run started below leases the domain
    rclpy.init(args=[], context=context, domain_id=ros_domain_id)
    node = Node('stranger', context=context)
    publisher = node.create_publisher(JointState, signals.TOPIC_STATE, topics.STATE.qos)
    rng = random.Random(7)
    pool = [data for data in (garbage(rng, signals.TOPIC_STATE) for _ in range(50)) if _accepted(publisher, data)]
    done_flying = threading.Event()

    def send() -> None:
        k = 0
        while not done_flying.wait(0.002):
            publisher.publish(pool[k % len(pool)])
            k += 1

    sender = threading.Thread(target=send)
    sender.start()
    try:
        hsv = Path(sys.executable).parent / 'hsv'
        done = subprocess.run([str(hsv), 'sil', '--engine', 'inproc', '--case', 'nominal', '--duration', '2',
                               '--no-plot', '--out', str(tmp_path / 'run'), '--domain-id', str(ros_domain_id),
                               '--quiet'], env=node_env(ros_domain_id), capture_output=True, text=True, timeout=300)
    finally:
        done_flying.set()
        sender.join()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert done.returncode == 0, done.stdout + done.stderr
    line = next((x for x in done.stdout.splitlines() if 'refused samples not of the run' in x), None)
    assert line is not None and line.startswith('nominal: '), done.stdout
    refused = json.loads((tmp_path / 'run' / 'metrics.json').read_text())['nominal']['refused']
    at_recorder = sum(refused['hsv_recorder_node'].values())
    assert at_recorder > 0 and f'hsv_recorder_node {at_recorder} (' in line, (refused, line)
