"""hsv_recorder_node on real DDS: in-process with a private context, and as a process stopped by a signal."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import cast

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from rclpy._rclpy_pybind11 import RCLError
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__JointState
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hsv_recorder_node import node as node_module
from hsv_recorder_node.node import RecorderNode
from hsv_ros.parameters import PLANT
from hsv_ros.ros import topics
from hsv_ros.ros.bag import BagReader, type_hash
from hsv_ros.ros.messages import joint_state
from hsv_ros.ros.spin import spin_until
from hsv_ros.signals import STATE, TOPIC_CLOCK, TOPIC_REFERENCE, TOPIC_STATE

pytestmark = pytest.mark.ros  # needs rclpy and DDS

STORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATE = 'sensor_msgs/msg/JointState'
#: The checkout: ``python -m hsv_recorder_node.node`` must find the package whatever pytest's working directory.
CHECKOUT = Path(__file__).resolve().parents[1]


def state_rows(count: int) -> list[list[float]]:
    return [[k + 0.125 * i for i in range(len(STATE))] for k in range(count)]


def recorded_states(path: Path) -> list[tuple[int, list[float]]]:
    """``(stamp ns, position)`` of every /hsv/state message, read with rosbags."""
    with Reader(path) as reader:
        connections = [c for c in reader.connections if c.topic == TOPIC_STATE]
        out = []
        for connection, _, raw in reader.messages(connections=connections):
            msg = cast(sensor_msgs__msg__JointState, STORE.deserialize_cdr(raw, connection.msgtype))
            assert list(msg.name) == list(STATE)
            out.append((msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, list(msg.position)))
    return out


def recorder(context: Context, path: Path, *more: Parameter) -> RecorderNode:
    return RecorderNode(context=context, parameter_overrides=[
        Parameter('output', value=str(path)), Parameter('topics', value=[TOPIC_STATE, TOPIC_CLOCK]),
        Parameter('parameter_wait', value=0.0), *more])  # no suite here: record at once


def test_recorder_keeps_every_message(ros_context: Context, tmp_path: Path) -> None:
    path, count, batch = tmp_path / 'recorded.mcap', 300, 50  # batches stay within the publisher's depth
    rec = recorder(ros_context, path)
    tapped: list[bytes] = []
    rec.tap(TOPIC_STATE, tapped.append)  # what a node in the same process gets instead of subscribing
    source = rclpy.create_node(PLANT, context=ros_context)  # the suite's publisher of states
    executor = EventsExecutor(context=ros_context)
    try:
        executor.add_node(rec)
        executor.add_node(source)
        publisher = source.create_publisher(JointState, TOPIC_STATE, topics.RELIABLE)
        assert spin_until(executor, lambda: publisher.get_subscription_count() > 0, 10.0), 'recorder never matched'
        rec.add_metadata('hsv_run', {'engine': 'test'})
        before = time.time_ns()
        for k, row in enumerate(state_rows(count)):
            publisher.publish(joint_state(k * 10_000_000, STATE, row))
            if (k + 1) % batch == 0:
                assert spin_until(executor, lambda: rec.counts[TOPIC_STATE] == k + 1, 10.0), rec.counts
        after = time.time_ns()
        rec.close()
    finally:
        executor.shutdown()
        rec.destroy_node()
        source.destroy_node()
    assert recorded_states(path) == [(k * 10_000_000, row) for k, row in enumerate(state_rows(count))]
    with BagReader(path) as bag:
        assert list(bag.topics) == [TOPIC_STATE]  # /clock had no publisher: no channel
        info = bag.topics[TOPIC_STATE]
        assert info.count == count and info.type_hash == type_hash(JOINT_STATE)
        assert 'reliability: reliable' in info.offered_qos_profiles  # as the publisher offered it
        assert bag.metadata['hsv_run'] == {'engine': 'test'}
        times = [(m.log_time_ns, m.publish_time_ns) for m in bag.messages()]
        assert [m.data for m in bag.messages()] == tapped
    assert all(before <= log == pub <= after for log, pub in times)  # receive time on the recorder's clock


def test_close_takes_what_dds_already_delivered(ros_context: Context, tmp_path: Path) -> None:
    """Messages acknowledged by the recorder's reader but not yet handled by a callback still get recorded."""
    path, count = tmp_path / 'drained.mcap', 40
    rec = recorder(ros_context, path)
    source = rclpy.create_node(PLANT, context=ros_context)  # the suite's publisher of states
    executor = EventsExecutor(context=ros_context)
    try:
        executor.add_node(source)  # the recorder is never spun
        publisher = source.create_publisher(JointState, TOPIC_STATE, topics.RELIABLE)
        assert spin_until(executor, lambda: publisher.get_subscription_count() > 0, 10.0), 'recorder never matched'
        for k, row in enumerate(state_rows(count)):
            publisher.publish(joint_state(k * 10_000_000, STATE, row))
        assert publisher.wait_for_all_acked(Duration(seconds=5))
        assert rec.counts[TOPIC_STATE] == 0
        rec.close()
    finally:
        executor.shutdown()
        rec.destroy_node()
        source.destroy_node()
    assert rec.counts[TOPIC_STATE] == count
    assert recorded_states(path) == [(k * 10_000_000, row) for k, row in enumerate(state_rows(count))]


def test_tapping_a_topic_that_is_not_recorded_is_refused(ros_context: Context, tmp_path: Path) -> None:
    rec = recorder(ros_context, tmp_path / 'tapped.mcap')
    try:
        with pytest.raises(ValueError, match=f'{TOPIC_REFERENCE}: not recorded'):
            rec.tap(TOPIC_REFERENCE, print)
    finally:
        rec.destroy_node()


def test_on_sim_time_messages_are_logged_at_the_last_recorded_clock(ros_context: Context, tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock

    from hsv_ros.ros.messages import clock

    path = tmp_path / 'sim.mcap'
    rec = recorder(ros_context, path, Parameter('use_sim_time', value=True))
    source = rclpy.create_node(PLANT, context=ros_context)  # the suite's publisher of /clock
    executor = EventsExecutor(context=ros_context)
    try:
        executor.add_node(rec)
        executor.add_node(source)
        clock_pub = source.create_publisher(Clock, TOPIC_CLOCK, topics.CLOCK_QOS)
        state_pub = source.create_publisher(JointState, TOPIC_STATE, topics.RELIABLE)
        assert spin_until(executor, lambda: state_pub.get_subscription_count() > 0
                          and clock_pub.get_subscription_count() > 0, 10.0), 'recorder never matched'
        rows = state_rows(5)
        for k, row in enumerate(rows):
            clock_pub.publish(clock(7_000_000_000 + k * 10_000_000))
            assert spin_until(executor, lambda: rec.counts[TOPIC_CLOCK] == k + 1, 10.0)
            # the stamp says nothing about the log time (on the period grid: a stamp off it is nobody's of a run)
            state_pub.publish(joint_state(k * 10_000_000, STATE, row))
            assert spin_until(executor, lambda: rec.counts[TOPIC_STATE] == k + 1, 10.0)
        # One /clock subscription, the recording one; the node's own clock follows it.
        assert source.count_subscribers(TOPIC_CLOCK) == 1
        assert rec.get_clock().now().nanoseconds == 7_040_000_000
    finally:
        executor.shutdown()
        rec.destroy_node()
        source.destroy_node()
    with BagReader(path) as bag:
        logged = [m.log_time_ns for m in bag.messages([TOPIC_STATE])]
    assert logged == [7_000_000_000 + k * 10_000_000 for k in range(5)]


def test_unknown_topic_is_refused(ros_context: Context, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match='/not/hsv'):
        RecorderNode(context=ros_context, parameter_overrides=[
            Parameter('output', value=str(tmp_path / 'x.mcap')), Parameter('topics', value=['/not/hsv'])])


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_recorder_process_finishes_the_file_on_a_signal(stop: signal.Signals, ros_context: Context,
                                                        ros_domain_id: int, tmp_path: Path) -> None:
    path, count = tmp_path / 'process.mcap', 90  # within the publisher's depth; the signal lands mid-stream
    process = subprocess.Popen(
        [sys.executable, '-m', 'hsv_recorder_node.node', '--ros-args', '-p', f'output:={path}',
         '-p', 'parameter_wait:=0.0'],
        env={**os.environ, 'ROS_DOMAIN_ID': str(ros_domain_id)}, cwd=CHECKOUT, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    source = rclpy.create_node(PLANT, context=ros_context)  # the suite's publisher of states
    executor = EventsExecutor(context=ros_context)
    try:
        executor.add_node(source)
        publisher = source.create_publisher(JointState, TOPIC_STATE, topics.RELIABLE)
        assert spin_until(executor, lambda: publisher.get_subscription_count() > 0 or process.poll() is not None,
                          timeout=20)
        assert process.poll() is None, process.communicate()[1]
        for k, row in enumerate(state_rows(count)):
            publisher.publish(joint_state(k * 10_000_000, STATE, row))
        assert publisher.wait_for_all_acked(Duration(seconds=5))
        process.send_signal(stop)
        _, stderr = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
        executor.shutdown()
        source.destroy_node()
    assert process.returncode == 0, stderr
    assert not [bad for bad in ('Traceback', '[FATAL]', '[ERROR]') if bad in stderr], stderr
    states = recorded_states(path)
    assert [s for s, _ in states] == [k * 10_000_000 for k in range(count)]
    assert np.array_equal([p for _, p in states], state_rows(count))
    with BagReader(path) as bag:
        meta = bag.bag_metadata
        assert meta is not None
        assert meta['topics_with_message_count'][0]['message_count'] == count


def test_a_stop_while_the_recorder_subscribes_still_finishes_the_file(ros_context: Context, ros_domain_id: int,
                                                                     tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """SIGINT/SIGTERM shut the context down at once, also while the recorder is still being built: the
    process then exits 0 as on any stop (hsv_ros.ros.node_params.run), so the file must be finished, with
    what its first subscriptions already hold (seen under load: a SIGTERM between the first
    subscription and the next left a file without its end magic). The shutdown is made to land there:
    the recorder's own context is shut down once its first subscription has the samples."""
    path, count = tmp_path / 'interrupted.mcap', 20
    source = rclpy.create_node(PLANT, context=ros_context)  # the suite's publisher of states
    executor = EventsExecutor(context=ros_context)
    executor.add_node(source)
    publisher = source.create_publisher(JointState, TOPIC_STATE, topics.RELIABLE)
    own = Context()
    rclpy.init(context=own, domain_id=ros_domain_id)

    class StoppedWhileSubscribing(node_module.GidSubscription):
        def __init__(self, node, msg_type, topic, qos) -> None:
            super().__init__(node, msg_type, topic, qos)
            if topic == TOPIC_STATE:
                assert spin_until(executor, lambda: publisher.get_subscription_count() > 0, timeout=20)
                for k, row in enumerate(state_rows(count)):
                    publisher.publish(joint_state(k * 10_000_000, STATE, row))
                assert publisher.wait_for_all_acked(Duration(seconds=5))
                own.shutdown()  # what rclpy's signal handler does

    monkeypatch.setattr(node_module, 'GidSubscription', StoppedWhileSubscribing)
    try:
        with pytest.raises(RCLError):  # as under run(), which takes it for the stop it is
            RecorderNode(context=own, parameter_overrides=[
                Parameter('output', value=str(path)), Parameter('topics', value=[TOPIC_STATE, TOPIC_REFERENCE]),
                Parameter('parameter_wait', value=0.0)])
    finally:
        rclpy.try_shutdown(context=own)
        executor.shutdown()
        source.destroy_node()
    states = recorded_states(path)
    assert [s for s, _ in states] == [k * 10_000_000 for k in range(count)]
    with BagReader(path) as bag:
        recording = bag.metadata['hsv_recording']
    assert recording['complete'] == 'false'  # and it says what it lacks: the topic it never subscribed to
    assert recording[TOPIC_REFERENCE] == f'0 messages, 0 stamps, {count} missing', recording


def test_recorder_reports_missing_stamps(ros_context: Context, tmp_path: Path) -> None:
    """A free run may drop samples: the recorder counts the holes and says so in the file."""
    from hsv_ros.ros.run_bag import run_metadata

    path = tmp_path / 'gappy.mcap'
    rec = recorder(ros_context, path)
    for name, data in run_metadata({'duration': 0.1}, 'inproc', '').items():  # a run of 10 steps
        rec.add_metadata(name, data)
    source = rclpy.create_node(PLANT, context=ros_context)  # the suite's publisher of states
    executor = EventsExecutor(context=ros_context)
    sent = [0, 1, 2, 5, 6, 9]  # steps 3, 4, 7 and 8 never published
    try:
        executor.add_node(rec)
        executor.add_node(source)
        publisher = source.create_publisher(JointState, TOPIC_STATE, topics.RELIABLE)
        assert spin_until(executor, lambda: publisher.get_subscription_count() > 0, 10.0), 'recorder never matched'
        for k in sent:
            publisher.publish(joint_state(k * 10_000_000, STATE, state_rows(1)[0]))
        assert spin_until(executor, lambda: rec.counts[TOPIC_STATE] == len(sent), 10.0)
        assert rec.gaps()[TOPIC_STATE] == 4
        rec.close()
    finally:
        executor.shutdown()
        source.destroy_node()
        rec.destroy_node()
    with BagReader(path) as bag:
        recording = bag.metadata['hsv_recording']
    assert recording[TOPIC_STATE] == '6 messages, 6 stamps, 4 missing'
    assert recording['complete'] == 'false' and '4 missing, expected 0 to 0.09 s (10 steps)' in recording[
        'completeness']


@pytest.mark.parametrize(('navigation', 'complete'), [('none', 'true'), ('ekf', 'false')])
def test_the_estimate_of_a_run_with_the_navigation_filter_must_be_recorded(
        ros_context: Context, tmp_path: Path, navigation: str, complete: str) -> None:
    """/hsv/navigation is optional (a run without the filter has none), but not in a run that flies the filter."""
    from hsv_ros.ros.run_bag import run_metadata

    path = tmp_path / 'run.mcap'
    rec = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('output', value=str(path)), Parameter('topics', value=[TOPIC_STATE, topics.NAVIGATION.name]),
        Parameter('parameter_wait', value=0.0)])
    values = {'duration': 0.1, 'sensor_profile': 'ins_grade', 'navigation': navigation}
    for name, data in run_metadata(values, 'inproc', '').items():
        rec.add_metadata(name, data)
    source = rclpy.create_node(PLANT, context=ros_context)  # the suite's publisher of states
    executor = EventsExecutor(context=ros_context)
    try:
        executor.add_node(rec)
        executor.add_node(source)
        publisher = source.create_publisher(JointState, TOPIC_STATE, topics.RELIABLE)
        assert spin_until(executor, lambda: publisher.get_subscription_count() > 0, 10.0), 'recorder never matched'
        for k, row in enumerate(state_rows(10)):
            publisher.publish(joint_state(k * 10_000_000, STATE, row))
        assert spin_until(executor, lambda: rec.counts[TOPIC_STATE] == 10, 10.0)
        rec.close()
    finally:
        executor.shutdown()
        source.destroy_node()
        rec.destroy_node()
    with BagReader(path) as bag:
        recording = bag.metadata['hsv_recording']
    assert recording['complete'] == complete, recording
    if complete == 'false':
        assert recording['completeness'] == f'{topics.NAVIGATION.name}: nothing recorded'


def test_an_unauthenticated_recording_keeps_only_the_suite_publishers_samples(ros_context: Context,
                                                                             tmp_path: Path) -> None:
    """Well-formed states with the run's stamps from a node that is not the plant: not recorded, counted with the
    publisher that sent them (its GID, hsv_ros.ros.take); the recording is complete over the plant's stamps."""
    from hsv_ros.ros.run_bag import run_metadata

    path = tmp_path / 'suite_only.mcap'
    rec = recorder(ros_context, path)
    for name, data in run_metadata({'duration': 0.1}, 'inproc', '').items():  # a run of 10 steps
        rec.add_metadata(name, data)
    plant = rclpy.create_node(PLANT, context=ros_context)
    stranger = rclpy.create_node('stranger', context=ros_context)
    executor = EventsExecutor(context=ros_context)
    try:
        for node in (rec, plant, stranger):
            executor.add_node(node)
        own = plant.create_publisher(JointState, TOPIC_STATE, topics.RELIABLE)
        foreign = stranger.create_publisher(JointState, TOPIC_STATE, topics.RELIABLE)
        clock = plant.create_publisher(Clock, TOPIC_CLOCK, topics.CLOCK_QOS)
        assert spin_until(executor, lambda: min(p.get_subscription_count() for p in (own, foreign, clock)) > 0,
                          10.0), 'recorder never matched'
        for k, row in enumerate(state_rows(10)):
            clock.publish(Clock(clock=Time(sec=0, nanosec=k * 10_000_000)))
            foreign.publish(joint_state(k * 10_000_000, STATE, [-1.0] * len(STATE)))
            own.publish(joint_state(k * 10_000_000, STATE, row))
        assert spin_until(executor, lambda: rec.counts[TOPIC_STATE] == 10 == rec.counts[TOPIC_CLOCK], 10.0)
        assert spin_until(executor, lambda: rec.dropped[TOPIC_STATE]['not from a suite publisher'] == 10, 10.0)
        rec.close()
    finally:
        executor.shutdown()
        for node in (plant, stranger, rec):
            node.destroy_node()
    assert recorded_states(path) == [(k * 10_000_000, row) for k, row in enumerate(state_rows(10))]
    with BagReader(path) as bag:
        recording = bag.metadata['hsv_recording']
    assert recording[TOPIC_STATE].startswith('10 messages, 10 stamps, 0 missing, 10 not from a suite publisher (not '
                                             'recorded; from /stranger (gid '), recording
    assert recording[TOPIC_STATE].endswith(', sensor_msgs/msg/JointState): 10)'), recording
    assert recording['complete'] == 'true', recording
