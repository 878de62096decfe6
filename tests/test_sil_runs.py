"""SIL runs on real DDS against the direct engine: lock-step is exact, free-run is measured."""
from __future__ import annotations

from typing import TypedDict

import numpy as np
import pytest
from ros_fixtures import START_DEADLINE

from hsv_ros import signals
from hsv_ros.simulation import simulate
from hsv_sil.testing import assert_records_equal

pytestmark = pytest.mark.ros  # needs rclpy and DDS

RECORDED = (signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND, signals.TOPIC_INTERNALS)


def assert_bitwise_equal(sil, direct) -> None:
    """Same number of samples and the same bits in every signal of every topic (the testing API's check)."""
    assert sil.meta['steps'] == direct.meta['steps'], str(sil.meta.get('aborted'))
    assert_records_equal(sil, direct, 'the direct engine')


@pytest.mark.parametrize(('case', 'start'), [
    ('minus40', {}),
    ('plus40', {'gamma0': 0.01, 'theta0': 0.04, 'Q0': 0.005}),  # off trim: the reference node's bumpless start
    ('minus40', {'controller': 'ce'}),
    ('random3', {'controller': 'oracle'}),  # the node is handed the plant's case (oracle_case)
    ('moment_low_lift_high', {'gamma0': -0.01, 'theta0': -0.01, 'bumpless_order': 3, 'bumpless_wn': 0.08}),
    # the navigation node between the measurement and reference and controller (plant -> navigation -> ...)
    ('minus40', {'sensor_profile': 'ins_grade', 'navigation': 'ekf'}),
    ('plus40', {'sensor_profile': 'air_data_poor', 'sensor_dropout': 0.05, 'sensor_seed': 5, 'navigation': 'ekf',
                'gamma0': 0.01, 'theta0': 0.04}),  # drifts, a delay of 2 periods, dropouts, a bumpless start
], ids=['ii', 'ii-off-trim', 'ce', 'oracle', 'ii-engagement-3', 'ii-ekf-ins-grade', 'ii-ekf-air-data-poor'])
def test_inproc_lockstep_equals_the_direct_engine(ros_domain_id: int, case: str, start: dict) -> None:
    from hsv_sil.inproc import run_inproc

    values = {'duration': 3.0, 'uncertainty_case': case, **start}
    seen: list[float] = []
    record = run_inproc(values, domain_id=ros_domain_id, progress=seen.append)
    assert_bitwise_equal(record, simulate(values))
    assert record.meta['engine'] == 'inproc' and record.meta['aborted'] is None
    assert record.meta['complete'] and not record.meta['diverged']
    assert record.meta['parameters']['uncertainty_case'] == case
    assert seen and seen == sorted(seen) and seen[-1] <= 3.0
    assert (signals.TOPIC_NAVIGATION in record.topics) == ('navigation' in start)


def test_inproc_lockstep_with_sensors_faults_and_turbulence_equals_the_direct_engine(ros_domain_id: int) -> None:
    """INS-grade noise with a delay and dropouts, a thrust loss and an elevator bias from 1 s, a gust and
    turbulence, the robust controller of issue 22: the same bits in every engine, the truth on /hsv/state_true."""
    from hsv_sil.inproc import run_inproc

    values = {'duration': 2.0, 'sensor_profile': 'ins_grade', 'sensor_delay_periods': 2, 'sensor_dropout': 0.05,
              'sensor_seed': 3, 'fault_thrust_effectiveness': 0.7, 'fault_thrust_onset': 1.0,
              'fault_elevator_bias_deg': 0.2, 'fault_elevator_bias_onset': 1.0, 'gust_amplitude': 5.0,
              'gust_onset': 0.5, 'turbulence_sigma_w': 1.0, 'turbulence_seed': 4,
              # the robust setting of issue 22 item 6, its rate-aware adaptation on another elevator than the
              # default: the controller node must know the plant's (common parameters)
              'gamma_observer_wn': 0.4, 'gamma_observer_innovation_wn': 3.0, 'rate_aware_adaptation': True,
              'elevator_rate_limit_deg_s': 5.0, 'elevator_time_constant': 0.08}
    record = run_inproc(values, domain_id=ros_domain_id)
    direct = simulate(values)
    assert_bitwise_equal(record, direct)
    truth, direct_truth = record[signals.TOPIC_STATE_TRUE], direct[signals.TOPIC_STATE_TRUE]
    assert truth.values.tobytes() == direct_truth.values.tobytes()
    assert not np.array_equal(truth.values, record[signals.TOPIC_STATE].values)


@pytest.mark.parametrize(('controller', 'extra'), [
    ('ii', {}),
    ('oracle', {}),  # oracle: the case reaches it through the params file
    # the navigation node, its parameters the plant's; the first command crosses four processes' discovery, which a
    # loaded machine took over 5 s to finish (1 run in 3 with two of these in parallel at load 20-30): a deadline
    ('ii', {'sensor_profile': 'ins_grade', 'navigation': 'ekf', 'command_timeout': START_DEADLINE}),
    ('ii', {'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'command_timeout': START_DEADLINE}),
], ids=['ii', 'oracle', 'ii-ekf-ins-grade', 'ii-ekf-air-data-poor'])
def test_processes_lockstep_equals_the_direct_engine(ros_domain_id: int, controller: str, extra: dict) -> None:
    from hsv_sil.processes import run_processes

    values = {'duration': 1.0, 'uncertainty_case': 'minus40', 'gamma0': -0.01, 'theta0': -0.01,  # bumpless start
              'controller': controller, 'peer_wait_timeout': START_DEADLINE, **extra}
    record = run_processes(values, domain_id=ros_domain_id)
    assert_bitwise_equal(record, simulate(values))
    assert record.meta['engine'] == 'processes'
    navigated = {'hsv_navigation_node': 0} if extra else {}
    assert record.meta['exit_codes'] == {'hsv_plant_node': 0, **navigated, 'hsv_reference_node': 0,
                                         'hsv_controller_node': 0}
    assert 0 < record.meta['stepping_time'] < record.meta['wall_time']


def test_a_diverging_filter_ends_the_run_in_process_as_in_the_direct_engine(ros_domain_id: int) -> None:
    """A filter told its sensors are a thousand times better than they are: the navigation node stops the run at
    the state whose NIS stayed beyond the gate, which is no sample, as in the direct engine: the same reason and
    the same bits (no alignment, so that it diverges in flight)."""
    from hsv_ros import navigation
    from hsv_sil.inproc import run_inproc

    values = {'sensor_profile': 'ins_grade', 'navigation': 'ekf', 'navigation_measurement_scale': 1e-3,
              'navigation_alignment_time': 0.0, 'duration': 3.0}
    record, direct = run_inproc(values, domain_id=ros_domain_id, authenticate=True), simulate(values)
    assert navigation.is_divergence(direct.meta['reason']) and direct.meta['steps'] < 300
    assert record.meta['reason'] == direct.meta['reason'] and record.meta['diverged']
    assert record.meta['aborted'] is None and record.meta['complete']
    assert_bitwise_equal(record, direct)
    assert len(record[signals.TOPIC_STATE_TRUE]) == len(direct[signals.TOPIC_STATE_TRUE])


def test_a_diverging_filter_ends_a_run_of_processes_saying_why(ros_domain_id: int) -> None:
    """As processes the navigation node exits 1 at the divergence, and the run fails with its reason (the plant
    does not wait out command_timeout)."""
    from hsv_sil.collector import SilError
    from hsv_sil.processes import run_processes

    values = {'sensor_profile': 'ins_grade', 'navigation': 'ekf', 'navigation_measurement_scale': 1e-3,
              'duration': 3.0, 'command_timeout': 60.0, 'peer_wait_timeout': START_DEADLINE}
    with pytest.raises(SilError, match=r'hsv_navigation_node exited with code 1: .*navigation filter diverged: NIS'):
        run_processes(values, domain_id=ros_domain_id)


def test_free_run_measures_command_latency(ros_domain_id: int) -> None:
    from hsv_sil.inproc import run_inproc

    record = run_inproc({'duration': 1.0, 'lockstep': False, 'real_time_factor': 5.0}, domain_id=ros_domain_id)
    stats = record.meta['free_run_stats']
    assert stats['steps'] == 100 == len(record[signals.TOPIC_STATE])
    assert 0 < stats['commands'] <= 100 and 0 <= stats['missed'] <= 100
    assert 0 < stats['latency_median'] <= stats['latency_p99'] <= stats['latency_max'] < 1.0
    assert record.meta['wall_time'] >= 1.0 / 5.0


def test_extra_nodes_spin_with_the_run_and_are_destroyed(ros_domain_id: int) -> None:
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from hsv_ros.ros import topics
    from hsv_ros.ros.messages import JointStateCodec
    from hsv_sil.inproc import run_inproc

    counted: dict[int, bytes] = {}  # stamp: the state (a state re-sent when its command was slow is the same)
    made: list[Node] = []

    def count(data: bytes) -> None:
        ns = JointStateCodec().decode(data)[0]
        assert counted.setdefault(ns, data) == data, f'two different states at {ns} ns'

    def counter(context) -> Node:
        node = Node('test_counter', context=context)
        node.create_subscription(JointState, signals.TOPIC_STATE, count, topics.RELIABLE, raw=True)
        made.append(node)
        return node

    record = run_inproc({'duration': 0.2}, domain_id=ros_domain_id, extra_nodes=[counter])
    assert sorted(counted) == [k * 10_000_000 for k in range(20)] and len(record[signals.TOPIC_STATE]) == 20
    assert len(made) == 1 and not made[0].context.ok()  # the run's context is gone with it


def test_processes_recording_is_complete_and_says_how_it_was_made(ros_domain_id: int, tmp_path) -> None:
    """The recorder as its own process: one message per step on every topic, and the run's metadata."""
    from test_recording_complete import assert_recording_equals, recorded_stamps

    from hsv_ros.ros.bag import BagReader
    from hsv_ros.ros.run_bag import parameters_from_metadata
    from hsv_sil.suite import run

    path = tmp_path / 'processes.mcap'
    values = {'duration': 0.5, 'uncertainty_case': 'plus40', 'peer_wait_timeout': START_DEADLINE}
    record = run('processes', values, record_path=path, domain_id=ros_domain_id, scenario='test')
    assert len(record[signals.TOPIC_STATE]) == 50
    assert_recording_equals(path, simulate(values))  # every sample from t = 0, each stamp once (a re-send twice)
    assert recorded_stamps(path)[signals.TOPIC_CLOCK] == {k * 10_000_000 for k in range(50)}
    with BagReader(path) as bag:
        sampled = bag.topics.keys() - {'/diagnostics'}  # /diagnostics: once a wall second, if the run lasts one
        assert sampled == {signals.TOPIC_CLOCK, *RECORDED}
        recording = bag.metadata['hsv_recording']
        assert all(recording[t].endswith(' 50 stamps, 0 missing') for t in sampled), recording
        assert bag.metadata['hsv_run']['engine'] == 'processes'
        assert bag.metadata['hsv_run']['scenario'] == 'test'
        assert parameters_from_metadata(bag.metadata)['uncertainty_case'] == 'plus40'


def test_a_recorded_run_with_the_navigation_node_is_complete_and_verifies(ros_domain_id: int, tmp_path) -> None:
    """Processes, recorded: /hsv/navigation is in the file at every stamp, bit for bit the direct engine's; the
    recording is complete, reads back with the estimate (what ``hsv plot`` draws), and the controller re-flown
    on the recorded estimates answers every command bit for bit."""
    from test_recording_complete import assert_recording_equals, recorded_samples

    from hsv_ros.ros.bag import BagReader
    from hsv_ros.ros.run_bag import read_run
    from hsv_sil.suite import run
    from hsv_sil.verify import verify_controller

    path = tmp_path / 'navigated.mcap'
    values = {'duration': 0.5, 'uncertainty_case': 'plus40', 'sensor_profile': 'air_data_poor', 'navigation': 'ekf',
              'peer_wait_timeout': START_DEADLINE, 'command_timeout': START_DEADLINE}
    run('processes', values, record_path=path, domain_id=ros_domain_id)
    direct = simulate(values)
    assert_recording_equals(path, direct)
    estimates = recorded_samples(path)[signals.TOPIC_NAVIGATION]
    trace = direct[signals.TOPIC_NAVIGATION]
    assert np.array([estimates[ns][1] for ns in sorted(estimates)]).tobytes() == trace.values.tobytes()
    with BagReader(path) as bag:
        recording = bag.metadata['hsv_recording']
    assert recording['complete'] == 'true' and recording[signals.TOPIC_NAVIGATION].endswith(' 50 stamps, 0 missing')
    assert read_run(path)[signals.TOPIC_NAVIGATION].names == signals.NAVIGATION
    result = verify_controller(path, domain_id=ros_domain_id)
    assert result.ok and result.steps == 50, result
    assert not verify_controller(path, {'k_V': 0.1}, domain_id=ros_domain_id).ok  # the check can fail


class Graph(TypedDict, total=False):
    """What the probe notes at the first state."""
    nodes: list[str]
    clock_subscribers: int


def graph_probe(graph: Graph):
    """Factory of a node that notes, at the first state, the graph's node names and /clock subscribers."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from hsv_ros.ros import topics

    def probe(context) -> Node:
        node = Node('test_probe', context=context)

        def first_state(_msg: JointState) -> None:
            if not graph:
                graph['nodes'] = node.get_node_names()
                graph['clock_subscribers'] = node.count_subscribers(signals.TOPIC_CLOCK)
        node.create_subscription(JointState, signals.TOPIC_STATE, first_state, topics.RELIABLE)
        return node
    return probe


def test_inproc_recording_feeds_the_run_and_equals_the_direct_engine(ros_domain_id: int, tmp_path) -> None:
    """With a recorder in process the run takes its samples from it: no collector node, one delivery
    per sample; one subscription of /clock in all (the recorder's); the file is logged on sim time.
    Authenticated: every recorded sample keeps its code, and the file says the run was authenticated."""
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from test_recording_complete import assert_recording_equals, recorded_stamps

    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.ros.bag import BagReader
    from hsv_ros.ros.messages import JointStateCodec
    from hsv_sil.collector import COLLECTOR, RECORDED
    from hsv_sil.inproc import run_inproc

    path = tmp_path / 'inproc.mcap'
    graph: Graph = {}

    def recorder(context, keyed) -> RecorderNode:
        # It reads the suite's parameters first; the plant waits for its word that it matched.
        return RecorderNode(context=context, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('use_sim_time', value=True), *keyed])

    values = {'duration': 1.0, 'uncertainty_case': 'minus40'}
    record = run_inproc(values, domain_id=ros_domain_id, recorder=recorder, extra_nodes=[graph_probe(graph)],
                        authenticate=True)
    assert_bitwise_equal(record, simulate(values))
    assert record.meta['authenticated'] and not any(record.meta['refused'].values()), record.meta['refused']
    assert 'hsv_recorder_node' in graph['nodes'] and COLLECTOR not in graph['nodes']
    assert graph['clock_subscribers'] == 1  # the recorder's; its sim-time clock follows what it records
    assert 0 < record.meta['stepping_time'] < record.meta['wall_time']
    assert_recording_equals(path, simulate(values))  # each stamp once (a state re-sent: twice, the same)
    with BagReader(path) as bag:
        states = list(bag.messages([signals.TOPIC_STATE]))
        assert bag.metadata['hsv_recording']['complete'] == 'true', bag.metadata['hsv_recording']
        assert bag.metadata['hsv_recording']['authenticated'] == 'true'
        frames = {deserialize_message(m.data, JointState).header.frame_id[:5] for m in bag.messages(RECORDED)}
        assert recorded_stamps(path)[signals.TOPIC_CLOCK] == {k * 10_000_000 for k in range(100)}
    assert frames == {'hmac:'}, frames
    # log time is the sim time of the last /clock: a state's own stamp (a re-sent state's too)
    assert all(m.log_time_ns == JointStateCodec().decode(m.data)[0] for m in states)
    assert sorted({m.log_time_ns for m in states}) == [k * 10_000_000 for k in range(100)]


def test_without_a_recorder_the_run_subscribes_itself(ros_domain_id: int) -> None:
    from hsv_sil.collector import COLLECTOR
    from hsv_sil.inproc import run_inproc

    graph: Graph = {}
    record = run_inproc({'duration': 0.3}, domain_id=ros_domain_id, extra_nodes=[graph_probe(graph)])
    assert len(record[signals.TOPIC_STATE]) == 30
    assert COLLECTOR in graph['nodes'] and graph['clock_subscribers'] == 0
