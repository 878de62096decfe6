"""hsv_ros.ros.take: each message with the GID of the writer that sent it, as the graph names that writer.

Against real publishers on real DDS: the suite's node in this process and a foreign one in another under the
same node name (``-r __node:=hsv_plant_node``): the names cannot tell them apart, the GIDs do.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
import rclpy
from ros_fixtures import node_env
from sensor_msgs.msg import JointState

from hsv_ros import signals
from hsv_ros.parameters import PLANT
from hsv_ros.ros import graph, topics
from hsv_ros.ros.messages import joint_state
from hsv_ros.ros.spin import spin_until

pytestmark = pytest.mark.ros

#: A foreign node under the plant's name: 5 states stamped 1 s, once the test's reader matched it.
FOREIGN = textwrap.dedent('''
    import sys, time
    import rclpy
    from sensor_msgs.msg import JointState
    from hsv_ros import signals
    from hsv_ros.ros import topics
    from hsv_ros.ros.messages import joint_state
    rclpy.init(args=['--ros-args', '-r', '__node:=hsv_plant_node'])
    node = rclpy.create_node('foreign')
    pub = node.create_publisher(JointState, signals.TOPIC_STATE, topics.RELIABLE)
    while pub.get_subscription_count() == 0:
        time.sleep(0.01)
    for _ in range(5):
        pub.publish(joint_state(1_000_000_000, signals.STATE, [1.0] * len(signals.STATE)))
    pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10))
    print('sent', flush=True)
    sys.stdin.read()  # stay until told: the graph must still show this publisher
''')


def test_each_message_comes_with_its_writers_gid_as_the_graph_shows_it(ros_context, ros_domain_id) -> None:
    from rclpy.experimental import EventsExecutor

    from hsv_ros.ros.take import GidSubscription

    executor = EventsExecutor(context=ros_context)
    node = rclpy.create_node('reader', context=ros_context)
    suite = rclpy.create_node(PLANT, context=ros_context)
    executor.add_node(node)
    executor.add_node(suite)
    reader = foreign = None
    try:
        reader = GidSubscription(node, JointState, signals.TOPIC_STATE, topics.RECORDING)
        own = suite.create_publisher(JointState, signals.TOPIC_STATE, topics.RELIABLE)
        assert spin_until(executor, lambda: len(graph.publishers(node, signals.TOPIC_STATE)) == 1, 10.0)
        own_gid = graph.publishers(node, signals.TOPIC_STATE)[0].gid
        foreign = subprocess.Popen([sys.executable, '-c', FOREIGN], env=node_env(ros_domain_id),
                                   stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert foreign.stdout is not None
        assert 'sent' in (line.strip() for line in foreign.stdout), 'the foreign node sent nothing'  # Fast DDS logs too
        for k in range(3):
            own.publish(joint_state(k * 10_000_000, signals.STATE, [0.0] * len(signals.STATE)))
        taken: list[tuple[int, bytes, str]] = []

        def all_taken() -> bool:
            while (message := reader.take()) is not None:
                taken.append(message)
            return len(taken) == 8

        assert spin_until(executor, all_taken, 10.0), len(taken)
        named = lambda: [p for p in graph.publishers(node, signals.TOPIC_STATE) if not graph.unresolved(p)]  # noqa: E731
        assert spin_until(executor, lambda: len(named()) == 2, 10.0), graph.publishers(node, signals.TOPIC_STATE)
        pubs = {p.gid: p for p in named()}
        assert reader.get_publisher_count() == 2
    finally:
        if foreign is not None:
            foreign.communicate('', timeout=30)
        if reader is not None:
            reader.destroy()
        executor.shutdown()
        suite.destroy_node()
        node.destroy_node()
    assert {p.node for p in pubs.values()} == {f'/{PLANT}'}  # one name, two publishers
    by_gid: dict[str, set[int]] = {}
    for _received, data, gid in taken:
        by_gid.setdefault(gid, set()).add(int.from_bytes(data[4:8], 'little'))  # header.stamp.sec
    assert by_gid == {own_gid: {0}, next(g for g in pubs if g != own_gid): {1}}, (by_gid, pubs)
    assert [received for received, _, _ in taken] == sorted(received for received, _, _ in taken)


def test_a_message_bigger_than_the_buffer_and_the_small_ones_after_it_come_whole(ros_context) -> None:
    """rmw grows (moves) the take buffer for a message beyond its capacity: the bytes taken are the bytes sent, the
    big one's and the small ones' after it; a destroyed reader takes nothing."""
    from rclpy.experimental import EventsExecutor
    from rclpy.serialization import serialize_message

    from hsv_ros.ros.take import INITIAL_CAPACITY, GidSubscription

    executor = EventsExecutor(context=ros_context)
    node = rclpy.create_node('reader', context=ros_context)
    executor.add_node(node)
    reader = GidSubscription(node, JointState, '/hsv_test/take', topics.RECORDING)
    try:
        pub = node.create_publisher(JointState, '/hsv_test/take', topics.RELIABLE)
        assert spin_until(executor, lambda: reader.get_publisher_count() == 1, 10.0)
        names = [f'signal_{i}' for i in range(400)]
        sent = [serialize_message(joint_state(k * 10_000_000, names[:n], [0.5 * k] * n))
                for k, n in enumerate((3, 400, 2, 9, 400, 1))]
        assert max(map(len, sent)) > INITIAL_CAPACITY > min(map(len, sent))
        for data in sent:
            pub.publish(data)
        taken: list[bytes] = []

        def all_taken() -> bool:
            while (message := reader.take()) is not None:
                taken.append(message[1])
            return len(taken) == len(sent)

        assert spin_until(executor, all_taken, 10.0), len(taken)
        assert taken == sent
        pub.publish(sent[0])
        reader.destroy()
        assert reader.take() is None
    finally:
        reader.destroy()
        executor.shutdown()
        node.destroy_node()
