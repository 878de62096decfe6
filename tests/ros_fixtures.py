"""Helpers for node tests: a probe node that talks to the node under test, and deadlines.

Import the fixtures into a test module (``from ros_fixtures import harness``); they
build on ``ros_context`` of ``conftest.py`` (a private context and domain per test).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable


def node_env(domain_id: int) -> dict[str, str]:
    """Environment of a node process under test: its own domain, localhost, this checkout first."""
    path = os.environ.get('PYTHONPATH')
    return {**os.environ, 'ROS_DOMAIN_ID': str(domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'AMENT_PREFIX_PATH': os.environ.get('AMENT_PREFIX_PATH', sys.prefix),
            'PYTHONPATH': str(REPO) if not path else f'{REPO}{os.pathsep}{path}'}


def wait_for(condition: Callable[[], bool], timeout: float, poll: float = 0.02) -> bool:
    """Poll ``condition`` until true or ``timeout`` s passed (for subprocesses and files)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(poll)
    return True


class Harness:
    """One EventsExecutor with the nodes under test and a probe node.

    The probe publishes JointState messages built by rclpy (as any foreign node would)
    and records what the nodes publish, decoded, per topic.
    """

    def __init__(self, context: Any) -> None:
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node

        self.context = context
        self.executor = EventsExecutor(context=context)
        self.nodes: list[Any] = []
        self.probe = self.add(Node('test_probe', context=context))
        self.publishers: dict[str, Any] = {}
        self.senders: dict[str, Any] = {}  # nodes publishing under a name of their own (publisher(sender=...))
        self.received: dict[str, list[tuple[int, dict[str, float]]]] = {}
        self.subscriptions: dict[str, Any] = {}

    def add(self, node: Any) -> Any:
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def publisher(self, topic: str, msg_type: Any = None, qos: Any = None, sender: str | None = None) -> Any:
        """The probe's publisher of ``topic``; ``sender``: from a node of that name instead (a suite node's, whose
        samples a recorder keeps)."""
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from hsv_ros.ros import topics as hsv_topics

        if topic not in self.publishers:
            node = self.probe
            if sender is not None:
                node = self.senders.get(sender) or self.add(Node(sender, context=self.context))
                self.senders[sender] = node
            self.publishers[topic] = node.create_publisher(msg_type or JointState, topic, qos or hsv_topics.RELIABLE)
        return self.publishers[topic]

    def listen(self, *topics: str) -> None:
        """Record what arrives on ``topics`` as ``(stamp_ns, {name: value})``."""
        from sensor_msgs.msg import JointState

        from hsv_ros.ros import topics as hsv_topics
        from hsv_ros.ros.messages import stamp_ns

        def receive(topic: str, msg: JointState) -> None:
            self.received[topic].append((stamp_ns(msg.header.stamp), dict(zip(msg.name, msg.position))))

        for topic in topics:
            self.received[topic] = []
            self.subscriptions[topic] = self.probe.create_subscription(
                JointState, topic, partial(receive, topic), hsv_topics.RELIABLE)

    def send(self, topic: str, ns: int, names: Sequence[str], values: Sequence[float], qos: Any = None) -> None:
        """Publish a JointState (any names and values, even inconsistent ones) stamped ``ns``."""
        from hsv_ros.ros.messages import joint_state

        self.publisher(topic, qos=qos).publish(joint_state(ns, names, values))

    def spin_until(self, condition: Callable[[], bool], timeout: float = 5.0) -> bool:
        """Spin until ``condition()`` or ``timeout`` s; return whether it came true."""
        from hsv_ros.ros.spin import spin_until

        return spin_until(self.executor, condition, timeout)

    def settle(self, duration: float = 0.1) -> None:
        """Spin for ``duration`` s so that anything in flight is handled (to show that nothing came)."""
        self.spin_until(lambda: False, duration)

    def set_parameters(self, node_name: str, values: dict[str, Any], timeout: float = 5.0) -> list[Any]:
        """Set parameters of a node through its parameter service; the ``SetParametersResult`` of each."""
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self.probe, node_name)
        assert self.spin_until(lambda: client.services_are_ready(), timeout), f'no parameter service of {node_name}'
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        assert self.spin_until(future.done, timeout), 'set_parameters did not answer'
        return list(future.result().results)

    def matched(self) -> bool:
        """Every probe publisher and subscription has matched a peer."""
        return (all(p.get_subscription_count() > 0 for p in self.publishers.values())
                and all(s.get_publisher_count() > 0 for s in self.subscriptions.values()))

    def close(self) -> None:
        self.executor.shutdown()
        for node in reversed(self.nodes):
            node.destroy_node()


@pytest.fixture
def harness(ros_context: Any) -> Iterator[Harness]:
    """A :class:`Harness` on the test's own context, torn down afterwards."""
    h = Harness(ros_context)
    try:
        yield h
    finally:
        h.close()


def start_node(module: str, domain_id: int, *args: str, log: Path) -> subprocess.Popen[bytes]:
    """Start ``python -m <module> <args>`` with its output in ``log``."""
    with open(log, 'wb') as out:
        return subprocess.Popen([PYTHON, '-m', module, *args], env=node_env(domain_id), stdout=out,
                                stderr=subprocess.STDOUT)


#: s a node process gets to exit: a deadline, not a speed (destroying a DDS participant takes
#: seconds on a machine loaded by other test runs).
EXIT_DEADLINE = 30.0
#: s a node process gets to start (import rclpy, discovery) on a loaded machine.
START_DEADLINE = 60.0


def stop(proc: subprocess.Popen[bytes], timeout: float = EXIT_DEADLINE) -> int:
    """Wait for ``proc`` to exit (killing it after ``timeout``) and return its exit code."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise
