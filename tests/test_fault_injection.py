"""A fault injected while a lock-step run flies (``ros2 param set`` on the plant): applied from the next
period, logged and recorded on /hsv/faults with its stamp; the direct engine re-flies the recording bit for bit."""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hsv_ros import signals
from hsv_ros.simulation import simulate

pytestmark = pytest.mark.ros  # needs rclpy and DDS


def injector(at_ns: int, parameters: list[tuple[str, Any]], sent: list[int]):
    """Factory of a node that, at the first state stamped ``at_ns`` or later, asks the plant to set ``parameters``
    (the service ``ros2 param set`` calls)."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from hsv_ros.ros import topics

    def make(context) -> Node:
        node = Node('test_injector', context=context)
        client = node.create_client(SetParameters, '/hsv_plant_node/set_parameters')

        def on_state(msg: JointState) -> None:
            ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if not sent and ns >= at_ns and client.service_is_ready():
                sent.append(ns)
                client.call_async(SetParameters.Request(
                    parameters=[Parameter(name, value=value).to_parameter_msg() for name, value in parameters]))
        node.create_subscription(JointState, signals.TOPIC_STATE, on_state, topics.RELIABLE)
        return node
    return make


def test_a_fault_set_at_run_time_is_recorded_and_reflown_bit_for_bit(ros_domain_id: int, tmp_path) -> None:
    from rclpy.parameter import Parameter

    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.ros.run_bag import read_run, refly_values
    from hsv_sil.inproc import run_inproc

    path = tmp_path / 'fault.mcap'

    def recorder(context, keyed) -> RecorderNode:
        return RecorderNode(context=context, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('use_sim_time', value=True), *keyed])

    values = {'duration': 5.0, 'sensor_profile': 'ins_grade', 'sensor_noise_scale': 0.1, 'sensor_seed': 5}
    sent: list[int] = []
    record = run_inproc(values, domain_id=ros_domain_id, recorder=recorder, extra_nodes=[
        injector(500_000_000, [('fault_elevator_effectiveness', 0.5), ('fault_thrust_effectiveness', 0.6)], sent)])
    assert sent, 'the injector never asked'
    recorded = read_run(path)
    events = recorded.meta['fault_events']
    assert len(events) == 2 and events[0].startswith('fault_elevator_effectiveness:=0.5 ')
    onset = float(events[0].split(':=')[-1])
    assert sent[0] * 1e-9 <= onset < 5.0  # not before the state the injector saw
    again = simulate(refly_values(recorded))
    for topic in (signals.TOPIC_STATE, signals.TOPIC_STATE_TRUE, signals.TOPIC_COMMAND, signals.TOPIC_INTERNALS):
        assert record[topic].values.tobytes() == again[topic].values.tobytes(), topic
    healthy = simulate(values)
    k = round(onset * 100)
    truth = record[signals.TOPIC_STATE_TRUE].values
    assert np.array_equal(truth[:k + 1], healthy[signals.TOPIC_STATE_TRUE].values[:k + 1])  # acts from period k
    assert not np.array_equal(truth[k + 1], healthy[signals.TOPIC_STATE_TRUE].values[k + 1])


def test_in_an_authenticated_run_a_forged_fault_word_is_not_recorded(ros_domain_id: int, tmp_path) -> None:
    """A word on /hsv/faults in the plant's format from a process without the run's key: re-flown, it would
    put a fault into the run that never acted. The recorder drops it (counted); the recording holds none."""
    from intruder import Intruder, factory
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.ros.run_bag import read_run
    from hsv_sil.inproc import run_inproc

    path = tmp_path / 'run.mcap'

    def recorder(context, keyed) -> RecorderNode:
        return RecorderNode(context=context, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('parameter_wait', value=0.0), *keyed])

    values = {'duration': 0.5}
    made: list[Intruder] = []
    forged = String(data='fault_elevator_effectiveness:=0.1 from t=0.300 s (stamp 300000000 ns)\nhmac:' + '0' * 32)
    record = run_inproc(values, domain_id=ros_domain_id, recorder=recorder, authenticate=True,
                        extra_nodes=[factory(made, topic='/hsv/faults', msg=forged, at_ns=200_000_000)])
    assert made[0].sent == 1, 'the intruder never struck'
    assert record.meta['aborted'] is None, record.meta['aborted']
    assert record.meta['refused']['hsv_recorder_node'] == {'/hsv/faults bad code': 1}, record.meta['refused']
    assert read_run(path).meta['fault_events'] == []
    assert record[signals.TOPIC_STATE].values.tobytes() == simulate(values)[signals.TOPIC_STATE].values.tobytes()
