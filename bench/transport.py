"""Transport floor: ping-pong round trip of a /hsv/state-sized JointState.

One node publishes on ``/bench/ping`` and waits for the echo on ``/bench/pong``;
the echo comes from a node in the same process (same executor) or in another
process (``python bench/transport.py --echo``). RELIABLE QoS, depth 100, as the
lock-step suite uses.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hsv_ros.ros.cdr import serialize
from hsv_ros.ros.spin import private_context, spin_until
from hsv_ros.ros.topics import RELIABLE
from hsv_ros.signals import STATE

EXECUTORS = {'events': EventsExecutor, 'single_threaded': SingleThreadedExecutor}


def _state_message() -> JointState:
    msg = JointState()
    msg.name = list(STATE)
    msg.position = [float(i) for i in range(len(STATE))]
    return msg


class Echo(Node):
    """Publishes every ping back as a pong.

    :param raw: take and publish serialized bytes, as the hsv nodes do (no message objects).
    """

    def __init__(self, raw: bool = False, **kwargs: Any) -> None:
        super().__init__('bench_echo', **kwargs)
        self.pub = self.create_publisher(JointState, '/bench/pong', RELIABLE)
        self.create_subscription(JointState, '/bench/ping', self.pub.publish, RELIABLE, raw=raw)


class Pinger(Node):
    """Sends a ping when the previous pong arrived; records round trips (s)."""

    def __init__(self, raw: bool = False, **kwargs: Any) -> None:
        super().__init__('bench_pinger', **kwargs)
        self.pub = self.create_publisher(JointState, '/bench/ping', RELIABLE)
        self.create_subscription(JointState, '/bench/pong', self._pong, RELIABLE, raw=raw)
        self.msg = serialize(_state_message()) if raw else _state_message()
        self.sent = 0.0
        self.rtts: list[float] = []
        self.waiting = False

    def ping(self) -> None:
        self.waiting = True
        self.sent = time.perf_counter()
        self.pub.publish(self.msg)

    def _pong(self, _msg: JointState) -> None:
        self.rtts.append(time.perf_counter() - self.sent)
        self.waiting = False

    def matched(self) -> bool:
        return self.pub.get_subscription_count() > 0 and self.count_publishers('/bench/pong') > 0


def _spin_until(executor: Any, cond: Any, timeout: float) -> None:
    if not spin_until(executor, cond, timeout):
        raise TimeoutError('ping-pong peer did not answer')


def round_trips(n: int, warmup: int, executor: str = 'events', processes: int = 1,
                domain_id: int = 77, raw: bool = False) -> list[float]:
    """``n`` round-trip times in seconds after ``warmup`` discarded ones.

    :param raw: serialized bytes both ways (raw subscriptions, ``publish(bytes)``), as the suite sends.
    """
    with private_context(domain_id) as context:
        return _round_trips(context, n, warmup, executor, processes, domain_id, raw)


def _round_trips(context: Any, n: int, warmup: int, executor: str, processes: int, domain_id: int,
                 raw: bool) -> list[float]:
    echo_proc = None
    nodes: list[Node] = []
    try:
        ex = EXECUTORS[executor](context=context)
        pinger = Pinger(raw=raw, context=context)
        nodes.append(pinger)
        if processes == 1:
            nodes.append(Echo(raw=raw, context=context))
        else:
            env = {**os.environ, 'ROS_DOMAIN_ID': str(domain_id)}
            echo_proc = subprocess.Popen([sys.executable, __file__, '--echo'] + ['--raw'] * raw, env=env)
        for node in nodes:
            ex.add_node(node)
        _spin_until(ex, pinger.matched, 30.0)
        # Discovery is not symmetric: repeat the first ping until the echo has matched it.
        for _ in range(100):
            pinger.ping()
            try:
                _spin_until(ex, lambda: not pinger.waiting, 0.2)
                break
            except TimeoutError:
                continue
        for _ in range(warmup + n):
            pinger.ping()
            _spin_until(ex, lambda: not pinger.waiting, 10.0)
        return pinger.rtts[-n:]
    finally:
        if echo_proc is not None:
            echo_proc.terminate()
            echo_proc.wait(10)
        for node in nodes:
            node.destroy_node()


def _echo_main() -> None:
    rclpy.init()
    node = Echo(raw='--raw' in sys.argv)
    ex = EventsExecutor()
    ex.add_node(node)
    try:
        spin_until(ex, lambda: not rclpy.ok(), slice_s=0.1)  # SIGTERM shuts the context down
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__' and '--echo' in sys.argv:
    _echo_main()
