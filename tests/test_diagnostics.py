"""/diagnostics on real DDS: what a node reports, its levels, and that the recorder records it by default."""
from __future__ import annotations

from typing import Any

import pytest
from ros_fixtures import Harness

from hsv_ros import signals
from hsv_ros.configuration import Config

pytestmark = pytest.mark.ros  # needs rclpy and DDS

pytest_plugins = ['ros_fixtures']  # the harness fixture

PERIOD = Config().control_period_ns
STATE = [4590.3, 33528.0, 0.0, 0.02, 0.0, 0.02, 0.001, 0.2, 0.0]


def report(node: Any) -> tuple[str, str, dict[str, str]]:
    """``(level, message, values)`` of the node's report of now."""
    from hsv_ros.ros.diagnostics import level_name

    (status,) = node._diagnostics.array().status
    assert status.name == node.get_name() and status.hardware_id == 'hsv_ros'
    return level_name(status), status.message, {kv.key: kv.value for kv in status.values}


def test_levels_follow_peers_refusals_foreign_publishers_and_faults(harness: Harness) -> None:
    from hsv_controller_node.node import ControllerNode

    controller = harness.add(ControllerNode(context=harness.context))
    harness.publisher(signals.TOPIC_STATE)
    assert harness.spin_until(harness.matched)
    level, message, values = report(controller)
    assert level == 'WARN'  # no plant, no reference; the probe publishing the state is foreign
    assert values['peer hsv_plant_node'] == values['peer hsv_reference_node'] == 'missing'
    assert 'test_probe' in values['foreign publishers'] and 'foreign publisher' in message
    assert values['rate_of'] == 'steps' and values['refused malformed'] == '0'

    harness.send(signals.TOPIC_STATE, 0, signals.STATE[:-1], STATE[:-1])  # a signal missing
    assert harness.spin_until(lambda: controller.rejected == 1)
    level, message, values = report(controller)
    assert level == 'WARN' and values['refused malformed'] == '1' and 'refused 1 malformed' in message
    assert 'refused' not in report(controller)[1]  # counted once, in the period it happened

    harness.send(signals.TOPIC_STATE, 0, signals.STATE, STATE)
    harness.send(signals.TOPIC_STATE, 0, signals.STATE, [v + 1.0 for v in STATE])  # a conflict: the node stops
    assert harness.spin_until(lambda: controller.finished.done())
    level, message, values = report(controller)
    assert level == 'ERROR' and message.startswith('stopped: conflict on /hsv/state')
    assert values['refused conflict'] == '1'


def test_the_report_is_published_once_a_second(harness: Harness) -> None:
    from diagnostic_msgs.msg import DiagnosticArray

    from hsv_reference_node.node import ReferenceNode
    from hsv_ros.ros.topics import DIAGNOSTICS

    harness.add(ReferenceNode(context=harness.context))
    got: list[Any] = []
    harness.probe.create_subscription(DiagnosticArray, DIAGNOSTICS.name, got.append, DIAGNOSTICS.qos)
    assert harness.spin_until(lambda: len(got) >= 2, 5.0)
    assert [s.name for s in got[0].status] == ['hsv_reference_node']


def test_a_free_running_plant_reports_latency_and_the_recorder_records_diagnostics(harness: Harness,
                                                                                   tmp_path: Any) -> None:
    from rclpy.parameter import Parameter

    from hsv_plant_node.node import PlantNode
    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.ros.topics import DIAGNOSTICS

    plant = harness.add(PlantNode(context=harness.context, parameter_overrides=[Parameter('lockstep', value=False)]))
    level, _message, values = report(plant)
    assert level == 'WARN' and values['mode'] == 'free-run' and 'hsv_controller_node' in values['waiting for']
    assert {'latency_median_s', 'latency_p99_s', 'latency_max_s', 'missed', 'late'} <= set(values)
    recorder = harness.add(RecorderNode(context=harness.context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'r.mcap')), Parameter('parameter_wait', value=0.0)]))
    assert recorder.records(DIAGNOSTICS.name)
