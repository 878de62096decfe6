"""The fault matrix: a real rclpy intruder against the real nodes, and what must come of it.

Each test is one row of the table of docs/faults.md ("Faults the suite survives"). A fault either leaves
the run bit-for-bit equal to the direct engine or stops it with a reason (never a
wrong result with exit 0). Runs are short (0.5 s simulated, in process).
"""
from __future__ import annotations

from typing import Any, cast

import pytest
from intruder import NAME, Intruder, factory
from test_sil_runs import assert_bitwise_equal

from hsv_ros import configuration, signals
from hsv_ros.simulation import simulate

pytestmark = pytest.mark.ros  # every fault drives real nodes (or rclpy to read a file)

pytest_plugins = ['ros_fixtures']  # the harness fixture

PERIOD = 10_000_000
K = 20  #: the intruder strikes at t = 0.2 s
AT = K * PERIOD
VALUES = {'duration': 0.5, 'uncertainty_case': 'minus40', 'command_timeout': 2.0}
DIRECT = simulate(VALUES)
STATE_K = list(DIRECT[signals.TOPIC_STATE].values[K])
REFERENCE_K = list(DIRECT[signals.TOPIC_REFERENCE].values[K])
SPOOF = {
    signals.TOPIC_COMMAND: (signals.COMMAND, [0.349, 1.5]),
    signals.TOPIC_REFERENCE: (signals.REFERENCE, [*REFERENCE_K[:2], REFERENCE_K[2] + 500.0, *REFERENCE_K[3:]]),
    signals.TOPIC_STATE: (signals.STATE, [STATE_K[0] + 50.0, *STATE_K[1:]]),
}


def run_with(ros_domain_id: int, params: dict | None = None, authenticate: bool = False, **intruder):
    from hsv_sil.inproc import run_inproc

    made: list[Intruder] = []
    record = run_inproc({**VALUES, **(params or {})}, domain_id=ros_domain_id,
                        extra_nodes=[factory(made, **intruder)], authenticate=authenticate)
    assert made[0].sent == 1, 'the intruder never struck'
    return record


def dropped(record, reason: str = 'unauthenticated') -> int:
    """Samples the run's nodes dropped for ``reason`` (:attr:`hsv_ros.ros.inputs.InputChecks.refused`)."""
    return sum(counts.get(reason, 0) for counts in record.meta['refused'].values())


def spoof(topic: str, stamp_ns: int = AT) -> dict:
    names, values = SPOOF[topic]
    return {'topic': topic, 'names': names, 'values': values, 'stamp_ns': stamp_ns}


# -- 1. foreign publishers -----------------------------------------------------------


@pytest.mark.parametrize(('topic', 'trigger'), [
    (signals.TOPIC_COMMAND, signals.TOPIC_STATE),  # race: the forged command is in before the controller's
    (signals.TOPIC_COMMAND, signals.TOPIC_COMMAND),  # late: after the controller's
    (signals.TOPIC_REFERENCE, signals.TOPIC_STATE),  # race: before the reference node's
    (signals.TOPIC_REFERENCE, signals.TOPIC_REFERENCE),  # late
    (signals.TOPIC_STATE, signals.TOPIC_STATE),  # late (the plant's state comes first by construction)
], ids=['command-race', 'command-late', 'reference-race', 'reference-late', 'state-late'])
def test_a_forged_sample_for_a_taken_stamp_stops_the_run_naming_the_publishers(
        ros_domain_id: int, topic: str, trigger: str) -> None:
    record = run_with(ros_domain_id, trigger=trigger, at_ns=AT, **spoof(topic))
    reason = record.meta['aborted']
    assert reason is not None, 'a forged sample went unnoticed'
    assert f'conflict on {topic} at stamp {AT} ns' in reason
    assert f'/{NAME} ' in reason and '[foreign]' in reason and graph_name(topic) in reason


def graph_name(topic: str) -> str:
    from hsv_ros.ros.graph import EXPECTED_PUBLISHER

    return f'/{EXPECTED_PUBLISHER[topic]} '


# -- 2. stamps that could wedge a node ------------------------------------------------


@pytest.mark.parametrize('ahead_ns', [10**9, 1000 * 10**9], ids=['+1s', '+1000s'])
@pytest.mark.parametrize('topic', [signals.TOPIC_STATE, signals.TOPIC_REFERENCE])
def test_a_future_stamp_is_refused_and_the_run_stays_exact(ros_domain_id: int, topic: str, ahead_ns: int) -> None:
    record = run_with(ros_domain_id, trigger=signals.TOPIC_STATE, at_ns=AT, **spoof(topic, AT + ahead_ns))
    assert record.meta['aborted'] is None
    assert_bitwise_equal(record, DIRECT)


@pytest.mark.parametrize(('topic', 'trigger'), [
    (signals.TOPIC_STATE, signals.TOPIC_STATE),  # race: sent as state(t_k) goes out, before the plant's next
    (signals.TOPIC_REFERENCE, signals.TOPIC_STATE),
    (signals.TOPIC_STATE, signals.TOPIC_COMMAND),  # late: sent as command(t_k) goes out, t_k answered by all
    (signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND),
], ids=['state-race', 'reference-race', 'state-late', 'reference-late'])
def test_the_next_stamp_forged_is_refused_or_stops_the_run(ros_domain_id: int, topic: str, trigger: str) -> None:
    """+1 period is the stamp the plant publishes next, and nothing tells the forged sample from the
    plant's (no publisher GID, :func:`test_rclpy_says_not_who_sent_a_message`): refused while it is two
    periods ahead of a node (not the run's next stamp yet there), else taken, and the real one is a
    conflict that stops the run. Once every node answered t_k (late), always the conflict."""
    record = run_with(ros_domain_id, trigger=trigger, at_ns=AT, **spoof(topic, AT + PERIOD))
    reason = record.meta['aborted']
    if reason is None and trigger == signals.TOPIC_STATE:
        assert_bitwise_equal(record, DIRECT)
    else:
        assert reason is not None and f'conflict on {topic} at stamp {AT + PERIOD} ns' in reason, reason
        assert f'/{NAME} ' in reason and '[foreign]' in reason and graph_name(topic) in reason


def test_rclpy_says_not_who_sent_a_message(ros_context) -> None:
    """Why a forged sample of a plausible stamp cannot be ignored: rclpy 7.1 (Jazzy) hands a callback no
    publisher GID (``MessageInfo.publisher_gid`` came with rclpy 9.1, Kilted). Fails once it does: then
    each node can take an input from its expected publisher's endpoint only (``graph.publishers``)."""
    from rclpy.executors import SingleThreadedExecutor  # the EventsExecutor cannot call (msg, info) at all
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from hsv_ros.ros import topics
    from hsv_ros.ros.messages import joint_state

    node = Node(NAME, context=ros_context)
    infos: list[dict] = []
    def with_info(_msg: JointState, info: dict) -> None:
        infos.append(info)

    # rclpy's type hints know one-argument callbacks only
    node.create_subscription(JointState, signals.TOPIC_STATE, cast(Any, with_info), topics.RELIABLE)
    pub = node.create_publisher(JointState, signals.TOPIC_STATE, topics.RELIABLE)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        for _ in range(200):
            if not infos:
                pub.publish(joint_state(0, signals.STATE, STATE_K))
                executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
    assert infos and set(infos[0]) == {'source_timestamp', 'received_timestamp', 'publication_sequence_number',
                                       'reception_sequence_number'}


def test_a_past_stamp_zero_from_a_foreign_node_is_not_a_new_run(ros_domain_id: int) -> None:
    record = run_with(ros_domain_id, trigger=signals.TOPIC_STATE, at_ns=AT, **spoof(signals.TOPIC_STATE, 0))
    assert record.meta['aborted'] is None
    assert_bitwise_equal(record, DIRECT)


# -- 3. size ------------------------------------------------------------------------------


def test_a_20_mb_state_and_a_million_names_are_refused_unread(ros_domain_id: int) -> None:
    """On time, too: a stall of command_timeout (2 s) would abort the run."""
    from hsv_ros.ros.messages import joint_state

    huge = joint_state(AT, ['V'], [0.0] * 2_500_000)  # 20 MB of positions
    record = run_with(ros_domain_id, trigger=signals.TOPIC_STATE, at_ns=AT, topic=signals.TOPIC_STATE, msg=huge)
    assert record.meta['aborted'] is None
    assert_bitwise_equal(record, DIRECT)
    many = joint_state(AT, [f'n{i}' for i in range(1_000_000)], [])
    record = run_with(ros_domain_id, trigger=signals.TOPIC_STATE, at_ns=AT, topic=signals.TOPIC_REFERENCE, msg=many)
    assert record.meta['aborted'] is None
    assert_bitwise_equal(record, DIRECT)


# -- 4. authenticated runs: a forged sample never counts -------------------------------------


@pytest.mark.parametrize(('topic', 'stamp', 'trigger'), [
    (signals.TOPIC_STATE, AT + PERIOD, signals.TOPIC_STATE),  # the next stamp, race
    (signals.TOPIC_REFERENCE, AT + PERIOD, signals.TOPIC_STATE),
    (signals.TOPIC_STATE, AT + PERIOD, signals.TOPIC_COMMAND),  # the next stamp, late
    (signals.TOPIC_REFERENCE, AT + PERIOD, signals.TOPIC_COMMAND),
    (signals.TOPIC_COMMAND, AT, signals.TOPIC_STATE),  # a taken stamp, race
], ids=['state-next-race', 'reference-next-race', 'state-next-late', 'reference-next-late', 'command-race'])
def test_in_an_authenticated_run_a_forged_sample_is_dropped_and_the_run_stays_exact(
        ros_domain_id: int, topic: str, stamp: int, trigger: str) -> None:
    """Without the run's key the intruder cannot make the code: its sample is dropped before the stamp
    rules (never taken, never a conflict), counted, and the run equals the direct engine, exit 0."""
    record = run_with(ros_domain_id, authenticate=True, trigger=trigger, at_ns=AT, **spoof(topic, stamp))
    assert record.meta['aborted'] is None, record.meta['aborted']
    assert_bitwise_equal(record, DIRECT)
    assert dropped(record) >= 1, record.meta['refused']


#: With the navigation node (plant -> navigation -> reference and controller): its estimate is a suite topic too.
NAVIGATED = {'sensor_profile': 'ins_grade', 'navigation': 'ekf'}
NAVIGATED_DIRECT = simulate({**VALUES, **NAVIGATED})
ESTIMATE_K = list(NAVIGATED_DIRECT[signals.TOPIC_NAVIGATION].values[K])
FORGED_ESTIMATE: dict[str, Any] = {'topic': signals.TOPIC_NAVIGATION, 'names': signals.NAVIGATION,
                                   'values': [ESTIMATE_K[0] + 50.0, *ESTIMATE_K[1:]]}


@pytest.mark.parametrize(('stamp', 'trigger'), [
    (AT + PERIOD, signals.TOPIC_STATE),  # the next stamp, race
    (AT + PERIOD, signals.TOPIC_COMMAND),  # the next stamp, late
    (AT, signals.TOPIC_STATE),  # a taken stamp, race: before the navigation node's
], ids=['next-race', 'next-late', 'taken-race'])
def test_in_an_authenticated_run_a_forged_estimate_is_dropped_and_the_run_stays_exact(
        ros_domain_id: int, stamp: int, trigger: str) -> None:
    """A foreign ``/hsv/navigation`` sample is refused by reference and controller as any other suite topic's."""
    record = run_with(ros_domain_id, NAVIGATED, authenticate=True, trigger=trigger, at_ns=AT,
                      stamp_ns=stamp, **FORGED_ESTIMATE)
    assert record.meta['aborted'] is None, record.meta['aborted']
    assert_bitwise_equal(record, NAVIGATED_DIRECT)
    assert dropped(record) >= 1, record.meta['refused']


def test_without_authentication_a_forged_estimate_for_a_taken_stamp_stops_the_run(ros_domain_id: int) -> None:
    record = run_with(ros_domain_id, NAVIGATED, trigger=signals.TOPIC_COMMAND, at_ns=AT, stamp_ns=AT,
                      **FORGED_ESTIMATE)
    reason = record.meta['aborted']
    assert reason is not None and f'conflict on {signals.TOPIC_NAVIGATION} at stamp {AT} ns' in reason, reason
    assert f'/{NAME} ' in reason and '[foreign]' in reason and graph_name(signals.TOPIC_NAVIGATION) in reason


def test_in_an_authenticated_run_a_spoofed_plant_is_dropped(ros_domain_id: int, capfd) -> None:
    """A process naming itself ``hsv_plant_node`` (taken for the suite's own by name) sends the next state:
    dropped by reference and controller, each warning once with the publishers (node, GID) it may come from."""
    from hsv_ros.parameters import CONTROLLER, PLANT, REFERENCE

    record = run_with(ros_domain_id, authenticate=True, trigger=signals.TOPIC_STATE, at_ns=AT, name=PLANT,
                      **spoof(signals.TOPIC_STATE, AT + PERIOD))
    assert record.meta['aborted'] is None, record.meta['aborted']
    assert_bitwise_equal(record, DIRECT)
    assert {n: record.meta['refused'][n].get('unauthenticated') for n in (REFERENCE, CONTROLLER)} == \
        {REFERENCE: 1, CONTROLLER: 1}, record.meta['refused']
    warned = [line for line in capfd.readouterr().err.splitlines() if 'dropped a state on /hsv/state' in line]
    assert len(warned) == 2 and all(line.count(f'/{PLANT} (gid ') == 2 for line in warned), warned


def test_a_replayed_sample_of_the_run_is_refused_by_the_stamp_rule(ros_domain_id: int) -> None:
    """Stamp and code copied from the plant's state of t_k, sent again at t_k+5: authentic, and refused
    as a stamp going back (its code is right: no authentication drop)."""
    record = run_with(ros_domain_id, authenticate=True, topic=signals.TOPIC_STATE, trigger=signals.TOPIC_STATE,
                      at_ns=AT + 5 * PERIOD, copy_ns=AT)
    assert record.meta['aborted'] is None, record.meta['aborted']
    assert_bitwise_equal(record, DIRECT)
    assert dropped(record, 'stamp back') >= 1 and dropped(record) == dropped(record, 'bad code') == 0, \
        record.meta['refused']


def test_a_replayed_first_state_under_the_plants_name_is_not_a_new_run(ros_domain_id: int) -> None:
    """The run's own state of t = 0 (stamp and code copied), sent mid-run by a process named ``hsv_plant_node``:
    a new plant GID and a stamp 0, but the plant that began the run is still there: refused (stamp back)."""
    from hsv_ros.parameters import PLANT

    record = run_with(ros_domain_id, authenticate=True, topic=signals.TOPIC_STATE, trigger=signals.TOPIC_STATE,
                      at_ns=AT, copy_ns=0, name=PLANT)
    assert record.meta['aborted'] is None, record.meta['aborted']
    assert_bitwise_equal(record, DIRECT)
    assert dropped(record, 'stamp back') >= 1, record.meta['refused']


def test_in_an_authenticated_run_a_forged_ready_word_is_dropped(ros_domain_id: int, tmp_path) -> None:
    """A word on /hsv/recorder/ready naming the plant's GIDs, sent as soon as the plant appears (before
    the recorder can have matched it): dropped, and the recording holds every stamp from t = 0."""
    from intruder import forged_ready
    from rclpy.parameter import Parameter

    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.parameters import PLANT
    from hsv_ros.ros.bag import BagReader
    from hsv_sil.inproc import run_inproc

    path = tmp_path / 'run.mcap'

    def recorder(context, keyed):
        return RecorderNode(context=context, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('parameter_wait', value=0.0), *keyed])

    made: list[int] = []
    record = run_inproc(VALUES, domain_id=ros_domain_id, recorder=recorder, extra_nodes=[forged_ready(made)],
                        authenticate=True)
    assert made, 'the intruder never spoke'
    assert record.meta['aborted'] is None, record.meta['aborted']
    assert_bitwise_equal(record, DIRECT)
    refused = record.meta['refused'][PLANT]
    assert refused.get('unauthenticated', 0) + refused.get('bad code', 0) >= 1, record.meta['refused']
    with BagReader(path) as bag:
        stats = bag.metadata['hsv_recording']
    assert all(stats[t].endswith(' 50 stamps, 0 missing') for t in (signals.TOPIC_STATE, signals.TOPIC_COMMAND)), stats


def test_in_an_authenticated_run_a_forged_truth_is_dropped_by_the_recorder(ros_domain_id: int, tmp_path) -> None:
    """With a sensor model the plant also publishes the truth (/hsv/state_true), on which the run is judged; a
    forged truth of the next stamp is dropped by the recorder, whose samples the run takes: no conflict, the
    truth and every other signal equal the direct engine's, and the recording holds every stamp of it."""
    from rclpy.parameter import Parameter

    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.ros.bag import BagReader
    from hsv_sil.inproc import run_inproc

    values = {**VALUES, 'sensor_profile': 'ins_grade'}
    direct = simulate(values)
    path = tmp_path / 'run.mcap'

    def recorder(context, keyed):
        return RecorderNode(context=context, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('parameter_wait', value=0.0), *keyed])

    made: list[Intruder] = []
    truth = list(direct[signals.TOPIC_STATE_TRUE].values[K + 1])
    record = run_inproc(values, domain_id=ros_domain_id, recorder=recorder, authenticate=True, extra_nodes=[
        factory(made, topic=signals.TOPIC_STATE_TRUE, names=signals.STATE, values=[truth[0] + 50.0, *truth[1:]],
                stamp_ns=AT + PERIOD, trigger=signals.TOPIC_STATE, at_ns=AT)])
    assert made[0].sent == 1, 'the intruder never struck'
    assert record.meta['aborted'] is None, record.meta['aborted']
    assert_bitwise_equal(record, direct)
    assert record[signals.TOPIC_STATE_TRUE].values.tobytes() == direct[signals.TOPIC_STATE_TRUE].values.tobytes()
    assert record.meta['refused']['hsv_recorder_node'] == {f'{signals.TOPIC_STATE_TRUE} unauthenticated': 1}, \
        record.meta['refused']
    with BagReader(path) as bag:
        stats = bag.metadata['hsv_recording']
    assert stats[signals.TOPIC_STATE_TRUE].startswith('50 messages, 50 stamps, 0 missing, 1 unauthenticated (not '
                                                      f'recorded; from /{NAME} (gid ')  # the one that sent it


# -- 5. start-up ----------------------------------------------------------------------------


def test_the_plant_waits_for_the_recorder_by_name_whatever_else_subscribes(harness, tmp_path) -> None:
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from hsv_controller_node.node import ControllerNode
    from hsv_plant_node.node import PEERS, PlantNode
    from hsv_recorder_node.node import NODE_NAME, RecorderNode
    from hsv_reference_node.node import ReferenceNode
    from hsv_ros.ros import topics
    from hsv_ros.ros.bag import BagReader
    from hsv_ros.ros.messages import JointStateCodec

    context = harness.context
    harness.listen(signals.TOPIC_STATE)
    harness.add(ReferenceNode(context=context))
    harness.add(ControllerNode(context=context))
    extra = harness.add(Intruder(context, topic=signals.TOPIC_COMMAND, at_ns=-1).node)
    extra.create_subscription(Clock, signals.TOPIC_CLOCK, lambda _m: None, topics.RELIABLE)
    plant = harness.add(PlantNode(context=context, parameter_overrides=[Parameter('duration', value=0.1)],
                                  state_subscribers=3, peers=(*PEERS, NODE_NAME)))
    harness.settle(1.0)  # reference, controller and two other subscribers are there: not enough
    assert harness.received[signals.TOPIC_STATE] == [] and plant.k == 0
    path = tmp_path / 'late.mcap'
    rec = harness.add(RecorderNode(context=context, parameter_overrides=[Parameter('output', value=str(path))]))
    assert harness.spin_until(plant.finished.done, 10.0)
    assert harness.spin_until(lambda: rec.counts[signals.TOPIC_COMMAND] == 10)
    rec.close()
    codec = JointStateCodec()
    with BagReader(path) as bag:
        assert bag.metadata['hsv_recording'][signals.TOPIC_STATE].endswith(' messages, 10 stamps, 0 missing')
        stamps = [codec.decode(m.data)[0] for m in bag.messages([signals.TOPIC_STATE])]
    assert stamps == [k * PERIOD for k in range(10)]


def test_a_recorder_that_cannot_match_the_controller_yet_holds_the_run(ros_context, ros_domain_id: int,
                                                                       tmp_path) -> None:
    """As processes: reference, controller and the plant (waiting for the recorder) are up and matched;
    the controller is frozen (SIGSTOP) and the recorder starts, so it cannot discover the controller's
    publishers while the plant sees everything else matched, its own endpoints included. The plant must
    not step (before: it did, and the file lacked the first commands); once the controller resumes and
    the recorder says it matched, the run goes, and the file, read back by an independent reader, holds
    t = 0 of every topic and says 0 missing (counted from t = 0)."""
    import signal

    import yaml
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from ros_fixtures import START_DEADLINE, start_node, stop, wait_for
    from sensor_msgs.msg import JointState
    from test_recording_complete import recorded_stamps

    from hsv_recorder_node.node import NODE_NAME
    from hsv_ros import configuration
    from hsv_ros.ros import topics
    from hsv_ros.ros.bag import BagReader
    from hsv_ros.ros.run_bag import run_metadata
    from hsv_ros.ros.spin import spin_until

    steps = 30
    values = {'duration': steps / 100.0, 'peer_wait_timeout': 60.0}
    params, meta = tmp_path / 'params.yaml', tmp_path / 'metadata.yaml'
    params.write_text(yaml.safe_dump(configuration.ros_parameter_file(configuration.Config.of(values))))
    meta.write_text(yaml.safe_dump(run_metadata(values, 'nodes', 'test')))  # so that it records at once
    args = ('--ros-args', '--params-file', str(params))
    log = {name: tmp_path / f'{name}.log' for name in ('ref', 'ctrl', 'plant', 'rec')}
    procs = [start_node('hsv_reference_node.node', ros_domain_id, *args, log=log['ref']),
             start_node('hsv_controller_node.node', ros_domain_id, *args, log=log['ctrl']),
             start_node('hsv_plant_node.node', ros_domain_id, '--wait-for', NODE_NAME, *args, log=log['plant'])]
    probe = Node('test_probe', context=ros_context)
    states: list[JointState] = []
    probe.create_subscription(JointState, signals.TOPIC_STATE, states.append, topics.RELIABLE)
    executor = EventsExecutor(context=ros_context)
    executor.add_node(probe)
    output = tmp_path / 'late.mcap'
    try:
        assert wait_for(lambda: 'flying' in log['plant'].read_text(), START_DEADLINE), log['plant'].read_text()
        assert spin_until(executor, lambda: probe.count_subscribers(signals.TOPIC_STATE) >= 3
                          and probe.count_publishers(signals.TOPIC_COMMAND) == 1, START_DEADLINE)
        spin_until(executor, lambda: False, 1.0)  # the plant's graph is as full as the probe's
        procs[1].send_signal(signal.SIGSTOP)
        procs.append(start_node('hsv_recorder_node.node', ros_domain_id, '--ros-args', '-p', f'output:={output}',
                                '-p', f'metadata:={meta}', '-p', 'use_sim_time:=true', log=log['rec']))
        assert spin_until(executor, lambda: NODE_NAME in probe.get_node_names(), START_DEADLINE)
        spin_until(executor, lambda: False, 3.0)
        assert not states, 'the plant stepped before the recorder matched the controller'
        procs[1].send_signal(signal.SIGCONT)
        assert stop(procs[2], 90.0) == 0, log['plant'].read_text()
        procs[3].send_signal(signal.SIGINT)
        assert stop(procs[3]) == 0, log['rec'].read_text()
    finally:
        executor.shutdown()
        probe.destroy_node()
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.kill()
                proc.wait()
    every = {k * PERIOD for k in range(steps)}
    stamps = recorded_stamps(output)
    topics_ = (signals.TOPIC_CLOCK, signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND,
               signals.TOPIC_INTERNALS)
    assert {t: stamps.get(t) == every for t in topics_} == dict.fromkeys(topics_, True), stamps
    with BagReader(output) as bag:
        stats = bag.metadata['hsv_recording']
    assert all(stats[t].endswith(f' {steps} stamps, 0 missing') for t in topics_), stats
    assert stats['complete'] == 'true', stats


def _plant_with_a_fake_recorder(harness, overrides: list) -> tuple:
    """Reference, controller, a node named like the recorder (subscribed to the state, a publisher of words on
    READY) and a plant that waits for it; ``overrides`` go to every suite node (the plant's parameters too).

    :return: ``(fake, words, plant)``.
    """
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from hsv_controller_node.node import ControllerNode
    from hsv_plant_node.node import PEERS, PlantNode
    from hsv_recorder_node.node import NODE_NAME
    from hsv_reference_node.node import ReferenceNode
    from hsv_ros.ros import auth, topics

    context = harness.context
    shared = [o for o in overrides if o.name == auth.PARAMETER]  # the run's key
    harness.add(ReferenceNode(context=context, parameter_overrides=shared))
    harness.add(ControllerNode(context=context, parameter_overrides=shared))
    fake = harness.add(Node(NODE_NAME, context=context))
    fake.create_subscription(JointState, signals.TOPIC_STATE, lambda _m: None, topics.RELIABLE)
    words = fake.create_publisher(String, topics.READY.name, topics.READY.qos)
    plant = harness.add(PlantNode(context=context, peers=(*PEERS, NODE_NAME), state_subscribers=3,
                                  parameter_overrides=overrides))
    return fake, words, plant


def test_a_plant_whose_recorder_never_says_ready_stops_before_its_first_step(harness) -> None:
    """A node named like the recorder subscribes to the state and publishes on READY, but never says it
    matched (only garbage): after peer_wait_timeout the plant ends the run unstepped, exit 1, with the
    reason in one line."""
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from hsv_recorder_node.node import NODE_NAME
    from hsv_ros.ros import topics

    _silent, garbage, plant = _plant_with_a_fake_recorder(harness, [Parameter('peer_wait_timeout', value=1.0)])
    for text in ('ready', f'{signals.TOPIC_STATE}', f'/hsv/elsewhere {"ab" * 16}', f'{signals.TOPIC_STATE} zz'):
        garbage.publish(String(data=text))  # not a word of the recorder's: each refused (warning), none taken
    assert harness.spin_until(plant.finished.done, 10.0)
    assert plant.k == 0 and plant.exit_code() == 1
    reason = plant.abort_reason
    assert reason.startswith(f'{NODE_NAME} not ready after ') and 'would lack the first samples' in reason, reason
    assert f'{NODE_NAME} saying on {topics.READY.name}' in reason and '\n' not in reason


def test_an_authenticated_plant_takes_no_word_without_the_recorders_code(harness, tmp_path) -> None:
    """Well-formed words naming the plant's GIDs, one without a code and one with a made-up code, from a
    node named like the recorder: an authenticated plant takes neither (counted) and never steps."""
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from hsv_recorder_node.node import NODE_NAME
    from hsv_ros.ros import auth, graph

    key = [Parameter(auth.PARAMETER, value=str(auth.write_key(tmp_path / 'key')))]
    fake, words, plant = _plant_with_a_fake_recorder(harness, [Parameter('peer_wait_timeout', value=1.5), *key])
    assert harness.spin_until(lambda: graph.publishers(fake, signals.TOPIC_STATE))
    word = graph.announcement({t: {p.gid for p in graph.publishers(fake, t)}
                               for t in (signals.TOPIC_CLOCK, signals.TOPIC_STATE)})
    words.publish(String(data=word))
    assert harness.spin_until(lambda: plant.refused['unauthenticated'] == 1)
    words.publish(String(data=word + '\nhmac:' + '0' * 32))
    assert harness.spin_until(plant.finished.done, 10.0)
    assert plant.k == 0 and plant.exit_code() == 1 and plant.refused['bad code'] == 1, plant.refused
    assert plant.abort_reason.startswith(f'{NODE_NAME} not ready after '), plant.abort_reason


def test_the_recorders_word_says_its_matches_and_the_steps_it_holds() -> None:
    from hsv_ros.ros import graph

    gid = 'ab' * 16
    word = graph.announcement({signals.TOPIC_STATE: {gid}}, held=20000)
    assert word == f'{signals.TOPIC_STATE} {gid}\nheld 20000'
    assert graph.announced(word) == ({signals.TOPIC_STATE: {gid}}, 20000)
    assert graph.announced(graph.announcement({signals.TOPIC_STATE: {gid}})) == ({signals.TOPIC_STATE: {gid}}, None)
    for bad in ('held', 'held 0', 'held -3', 'held 2 3', 'held x', 'held \u0661\u0662', f'held {1 << 63}'):
        with pytest.raises(ValueError, match='is not "held <steps>"'):
            graph.announced(f'{signals.TOPIC_STATE} {gid}\n{bad}')


@pytest.mark.parametrize('says_held', [True, False], ids=['held', 'never-held'])
def test_at_the_end_of_a_lockstep_run_the_plant_waits_for_the_recorders_held_word(harness, monkeypatch,
                                                                                   says_held: bool) -> None:
    """The plant ends its process only once the recorder said it holds every stamp (``held <steps>``), or
    HELD_WAIT s after the run's end without that word; either way the run itself is over at its last step."""
    import time

    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    import hsv_plant_node.node as plant_node
    from hsv_ros.ros import graph

    monkeypatch.setattr(plant_node, 'HELD_WAIT', 2.0)
    fake, words, plant = _plant_with_a_fake_recorder(harness, [Parameter('duration', value=0.2)])
    assert harness.spin_until(lambda: graph.publishers(fake, signals.TOPIC_STATE))
    matches = {t: {p.gid for p in graph.publishers(fake, t)} for t in (signals.TOPIC_CLOCK, signals.TOPIC_STATE)}
    words.publish(String(data=graph.announcement(matches)))
    assert harness.spin_until(lambda: plant.over, 20.0)
    over_at = time.monotonic()
    assert plant.k == plant.steps == 20 and plant.abort_reason is None
    if says_held:
        assert not plant.finished.done()
        words.publish(String(data=graph.announcement(matches, held=plant.steps - 1)))  # not the whole run
        harness.spin_until(lambda: False, 0.2)
        assert not plant.finished.done()
        words.publish(String(data=graph.announcement(matches, held=plant.steps)))
    assert harness.spin_until(plant.finished.done, 10.0)
    waited = time.monotonic() - over_at
    assert plant.exit_code() == 0
    if says_held:
        assert plant._recorder_held == plant.steps and waited < 2.0, waited
    else:
        assert plant._recorder_held is None and waited >= 2.0, waited


# -- 7. dead and restarted peers ----------------------------------------------------------------


def test_held_commands_are_bounded(harness) -> None:
    from rclpy.parameter import Parameter

    from hsv_plant_node.node import PlantNode

    harness.listen(signals.TOPIC_STATE)
    harness.publisher(signals.TOPIC_COMMAND)
    params = {'duration': 100.0, 'timeout_policy': 'hold', 'command_timeout': 0.02, 'max_held_commands': 3}
    plant = harness.add(PlantNode(context=harness.context, peers=(), state_subscribers=1,
                                  parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
    assert harness.spin_until(plant.finished.done, 5.0), 'the plant flew on held commands'
    assert plant.exit_code() == 1 and 'max_held_commands=3' in plant.abort_reason
    assert plant.k == 3


@pytest.mark.parametrize('authenticated', [False, True], ids=['plain', 'authenticated'])
def test_a_new_plant_run_is_a_new_run(harness, tmp_path, authenticated: bool) -> None:
    """Reference and controller stay; a second plant flies again: a fresh direct run, bit for bit (authenticated:
    under the same key, once the first plant is gone)."""
    import numpy as np
    from rclpy.parameter import Parameter

    from hsv_controller_node.node import ControllerNode
    from hsv_plant_node.node import PlantNode
    from hsv_reference_node.node import ReferenceNode
    from hsv_ros.ros import auth

    context = harness.context
    key = [Parameter(auth.PARAMETER, value=str(auth.write_key(tmp_path / 'key')))] if authenticated else []
    values = {'duration': 0.2, 'uncertainty_case': 'minus40'}
    topics = (signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND, signals.TOPIC_INTERNALS)
    harness.listen(*topics)
    ref = harness.add(ReferenceNode(context=context, parameter_overrides=key))
    ctrl = harness.add(ControllerNode(context=context, parameter_overrides=key))
    for run in range(2):
        for topic in topics:
            harness.received[topic].clear()
        plant = harness.add(PlantNode(context=context, state_subscribers=3, parameter_overrides=[
            *(Parameter(k, value=v) for k, v in values.items()), *key]))
        assert harness.spin_until(plant.finished.done, 10.0) and plant.exit_code() == 0, (run, plant.abort_reason)
        # 20 stamps, not 20 messages: on a busy machine the plant asks again and a stamp comes twice
        assert harness.spin_until(lambda: len({ns for ns, _ in harness.received[signals.TOPIC_INTERNALS]}) >= 20)
        harness.executor.remove_node(plant)
        harness.nodes.remove(plant)
        plant.destroy_node()
    assert ref.new_runs == 1 and ctrl.new_runs == 1
    direct = simulate(values)
    for topic in topics:
        first: dict[int, dict[str, float]] = {}
        for ns, sample in harness.received[topic]:
            first.setdefault(ns, sample)
        names = direct[topic].names
        got = np.array([[first[ns][n] for n in names] for ns in sorted(first)])
        assert got.tobytes() == direct[topic].values.tobytes(), topic


def test_a_killed_and_restarted_controller_ends_the_run(ros_context, ros_domain_id: int, tmp_path) -> None:
    """SIGKILL the controller process mid-run and start another: the plant says so and stops (exit 1)."""
    import yaml
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.task import Future
    from ros_fixtures import start_node, stop
    from sensor_msgs.msg import JointState

    from hsv_ros.ros import topics
    from hsv_ros.ros.messages import stamp_ns

    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump(configuration.ros_parameter_file(configuration.Config.of(
        {'duration': 60.0, 'timeout_policy': 'hold', 'command_timeout': 0.2, 'max_held_commands': 1000}))))
    args = ('--ros-args', '--params-file', str(params))
    log = {name: tmp_path / f'{name}.log' for name in ('ref', 'ctrl', 'ctrl2', 'plant')}
    procs = [start_node(f'{pkg}.node', ros_domain_id, *args, log=log[name])
             for name, pkg in (('ref', 'hsv_reference_node'), ('ctrl', 'hsv_controller_node'),
                               ('plant', 'hsv_plant_node'))]
    plant = procs[2]
    probe = Node('test_probe', context=ros_context)
    flying = Future()

    def on_state(m: JointState) -> None:
        if stamp_ns(m.header.stamp) >= 2 * 10**8 and not flying.done():
            flying.set_result(True)
    probe.create_subscription(JointState, signals.TOPIC_STATE, on_state, topics.RELIABLE)
    executor = EventsExecutor(context=ros_context)
    executor.add_node(probe)
    try:
        executor.spin_until_future_complete(flying, timeout_sec=30.0)
        assert flying.done() and plant.poll() is None, log['plant'].read_text()
        procs[1].kill()
        procs.append(start_node('hsv_controller_node.node', ros_domain_id, *args, log=log['ctrl2']))
        assert stop(plant, 20.0) == 1
        out = log['plant'].read_text()
        assert 'hsv_controller_node restarted' in out or 'hsv_controller_node gone' in out, out
        assert 'Traceback' not in out
    finally:
        executor.shutdown()
        probe.destroy_node()
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


# -- 8. the recorder ---------------------------------------------------------------------------


def test_the_recorder_keeps_the_suite_type_and_qos_and_drops_only_the_huge(harness, ros_domain_id, tmp_path) -> None:
    """A String publisher on /hsv/reference, a 20 MB state amid 50 good ones: the channel is JointState's
    with the suite publisher's QoS, every good sample of every topic is in, the foreigner is listed."""
    import rclpy
    import yaml
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.ros import topics
    from hsv_ros.ros.bag import BagReader, type_hash
    from hsv_ros.ros.messages import joint_state

    context = harness.context
    path = tmp_path / 'faithful.mcap'
    rec = harness.add(RecorderNode(context=context, parameter_overrides=[
        Parameter('output', value=str(path)), Parameter('parameter_wait', value=0.0)]))  # no suite nodes to ask
    elsewhere = Context()  # another participant: one participant cannot have two types on a topic
    rclpy.init(context=elsewhere, domain_id=ros_domain_id)
    intruder = Node(NAME, context=elsewhere)
    foreign = intruder.create_publisher(String, signals.TOPIC_REFERENCE, qos_profile_sensor_data)  # best effort
    suite = harness.add(Node('hsv_reference_node', context=context))
    ref_pub = suite.create_publisher(JointState, signals.TOPIC_REFERENCE, topics.RELIABLE)
    state_pub = harness.add(Node('hsv_plant_node', context=context)).create_publisher(
        JointState, signals.TOPIC_STATE, topics.RELIABLE)
    assert harness.spin_until(lambda: ref_pub.get_subscription_count() and state_pub.get_subscription_count()
                              and foreign.get_subscription_count() == 0 and rec.graph.foreign[signals.TOPIC_REFERENCE])
    for k in range(50):
        state_pub.publish(joint_state(k * PERIOD, signals.STATE, STATE_K))
        ref_pub.publish(joint_state(k * PERIOD, signals.REFERENCE, REFERENCE_K))
        foreign.publish(String(data='x' * 1000))
        if k == 10:
            state_pub.publish(joint_state(k * PERIOD, ['V'], [0.0] * 2_500_000))
    assert harness.spin_until(lambda: rec.counts[signals.TOPIC_REFERENCE] == 50 == rec.counts[signals.TOPIC_STATE])
    rec.close()
    with BagReader(path) as bag:
        channel = bag.topics[signals.TOPIC_REFERENCE]
        assert channel.type_name == 'sensor_msgs/msg/JointState'
        assert channel.type_hash == type_hash('sensor_msgs/msg/JointState')
        offered = yaml.safe_load(channel.offered_qos_profiles)
        assert len(offered) == 1 and offered[0]['reliability'] == 'reliable'  # the suite's, not the String's
        stats = bag.metadata['hsv_recording']
        assert stats[signals.TOPIC_STATE].startswith('50 messages, 50 stamps, 0 missing, 1 too big (not recorded; '
                                                     'from /hsv_plant_node (gid ')
        assert stats[signals.TOPIC_REFERENCE] == '50 messages, 50 stamps, 0 missing'
        listed = bag.metadata['hsv_publishers'][signals.TOPIC_REFERENCE]
    intruder.destroy_node()
    rclpy.try_shutdown(context=elsewhere)
    assert f'/{NAME} (gid ' in listed and 'std_msgs/msg/String) [foreign]' in listed
    assert '/hsv_reference_node (gid ' in listed


# -- 6. corrupt and odd files ---------------------------------------------------------------------


def _flip_inside_first_chunk(path) -> None:
    from mcap.reader import make_reader

    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunk = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize('command', [['info'], ['replay', '--quiet'], ['replay', '--verify-controller'],
                                     ['plot', '--out', 'PLOTS']], ids=['info', 'replay', 'verify', 'plot'])
def test_a_flipped_byte_in_a_chunk_is_refused_in_one_line(tmp_path, capfd, command: list[str]) -> None:
    from hsv_ros.ros.run_bag import run_metadata, write_run
    from hsv_sil.cli import main

    path = tmp_path / 'run.mcap'
    write_run(DIRECT, path, run_metadata(VALUES, 'direct', 'test'))
    _flip_inside_first_chunk(path)
    args = [a.replace('PLOTS', str(tmp_path / 'plots')) for a in command]
    assert main([args[0], str(path), *args[1:]]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and 'corrupt chunk at byte' in err[0], err


def test_a_message_lacking_a_signal_or_not_decodable_is_refused_in_one_line(tmp_path, capfd) -> None:
    from hsv_ros.ros.bag import BagWriter
    from hsv_ros.ros.cdr import serialize
    from hsv_ros.ros.messages import joint_state
    from hsv_sil.cli import main

    for name, second in (('no_V.mcap', serialize(joint_state(PERIOD, signals.STATE[1:], STATE_K[1:]))),
                         ('garbage.mcap', b'\x00\x01\x00\x00' + b'\xff' * 40)):
        path = tmp_path / name
        with BagWriter(path) as bag:
            bag.add_topic(signals.TOPIC_STATE, 'sensor_msgs/msg/JointState')
            bag.write(signals.TOPIC_STATE, serialize(joint_state(0, signals.STATE, STATE_K)), 0)
            bag.write(signals.TOPIC_STATE, second, PERIOD)
        assert main(['plot', str(path), '--out', str(tmp_path / 'plots')]) == 2
        err = capfd.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(path) in err[0] and '/hsv/state message at log time 10000000 ns' in err[0], err
