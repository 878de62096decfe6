"""Transport floor of one lock-step period: the suite's message pattern with no computation.

What the interface contract (DESIGN.md "Stepping") makes every period send, and
nothing else: the plant publishes ``/clock`` and ``/hsv/state``; the reference answers
the state with ``/hsv/reference``; the controller, holding state and reference of one
stamp, publishes ``/hsv/actuator_cmd`` and ``/hsv/controller/internals``; then the
plant sends the next state. Optionally a recorder subscribes to all five topics. The
messages are pre-encoded JointState bytes of the suite's sizes on the suite's topics,
types and QoS, through raw subscriptions, as the nodes send them; the callbacks
do no more than the stamp matching (the recorder's only append the bytes to a list).

No implementation of the contract on rclpy's EventsExecutor (the fastest measured)
can take less per period than this:
``direct / (direct + floor)`` is an upper bound of the throughput ratio of the node
suite to the direct engine. Roles run in one process on one ``EventsExecutor``, or
reference, controller and recorder each in its own process
(``python bench/floor.py --role <name>``) with the plant in this one.
"""
from __future__ import annotations

import itertools
import os
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, ClassVar

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from hsv_ros import signals
from hsv_ros.control import IIController
from hsv_ros.ros import topics
from hsv_ros.ros.messages import JointStateCodec, clock_bytes
from hsv_ros.ros.spin import private_context, spin_until

ROLES = ('reference', 'controller', 'recorder')
_STAMP = struct.Struct('<iI')  # JointState and Clock CDR both start with header (4 bytes), then the stamp


def _bytes(names: tuple[str, ...]) -> bytearray:
    return bytearray(JointStateCodec(names).encode(0, [0.0] * len(names)))


def _stamp(data: bytes | bytearray) -> tuple[int, int]:
    return _STAMP.unpack_from(data, 4)


class Reference(Node):
    """Answers every state with a reference of its stamp."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('floor_reference', **kwargs)
        self._out = _bytes(signals.REFERENCE)
        self._pub = self.create_publisher(JointState, signals.TOPIC_REFERENCE, topics.RELIABLE)
        self.create_subscription(JointState, signals.TOPIC_STATE, self._on_state, topics.RELIABLE, raw=True)

    def _on_state(self, data: bytes) -> None:
        self._out[4:12] = data[4:12]
        self._pub.publish(bytes(self._out))


class Controller(Node):
    """Publishes command and internals once it holds state and reference of a new stamp."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('floor_controller', **kwargs)
        self._cmd, self._int = _bytes(signals.COMMAND), _bytes(IIController.INTERNALS)
        self._state = self._ref = self._done = (-1, 0)
        self._cmd_pub = self.create_publisher(JointState, signals.TOPIC_COMMAND, topics.RELIABLE)
        self._int_pub = self.create_publisher(JointState, signals.TOPIC_INTERNALS, topics.RELIABLE)
        self.create_subscription(JointState, signals.TOPIC_STATE, self._on_state, topics.RELIABLE, raw=True)
        self.create_subscription(JointState, signals.TOPIC_REFERENCE, self._on_ref, topics.RELIABLE, raw=True)

    def _on_state(self, data: bytes) -> None:
        self._state = _stamp(data)
        self._answer(data)

    def _on_ref(self, data: bytes) -> None:
        self._ref = _stamp(data)
        self._answer(data)

    def _answer(self, data: bytes) -> None:
        if self._state == self._ref != self._done:
            self._done = self._state
            self._cmd[4:12] = self._int[4:12] = data[4:12]
            self._cmd_pub.publish(bytes(self._cmd))
            self._int_pub.publish(bytes(self._int))


class Recorder(Node):
    """Raw subscriptions of the five topics; each callback is a bound ``list.append``."""

    TOPICS: ClassVar[dict[str, type]] = {
        signals.TOPIC_CLOCK: ClockMsg, signals.TOPIC_STATE: JointState, signals.TOPIC_REFERENCE: JointState,
        signals.TOPIC_COMMAND: JointState, signals.TOPIC_INTERNALS: JointState}

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('floor_recorder', **kwargs)
        self.received: list[bytes] = []
        for topic, msg_type in self.TOPICS.items():
            self.create_subscription(msg_type, topic, self.received.append, topics.RELIABLE, raw=True)


class Plant(Node):
    """Publishes ``/clock`` and the state of step k; the command of step k triggers step k + 1."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('floor_plant', **kwargs)
        self._state = _bytes(signals.STATE)
        self.k = 0
        self.limit = 0  #: the last step to publish: the exchange stops there
        self.times: list[float] = []
        self._clock_pub = self.create_publisher(ClockMsg, signals.TOPIC_CLOCK, topics.CLOCK_QOS)
        self.state_pub = self.create_publisher(JointState, signals.TOPIC_STATE, topics.RELIABLE)
        self.cmd_sub = self.create_subscription(JointState, signals.TOPIC_COMMAND, self._on_cmd, topics.RELIABLE,
                                                raw=True)

    def publish(self) -> None:
        ns = self.k * 10_000_000
        self._state[4:12] = _STAMP.pack(*divmod(ns, 1_000_000_000))
        self._clock_pub.publish(clock_bytes(ns))
        self.state_pub.publish(bytes(self._state))

    def _on_cmd(self, data: bytes) -> None:
        if _stamp(data) == _stamp(self._state):
            self.times.append(time.perf_counter())
            if self.k < self.limit:
                self.k += 1
                self.publish()


def period_us(periods: int, warmup: int, *, recorder: bool = False, processes: bool = False,
              domain_id: int = 78) -> list[float]:
    """Wall-clock microseconds of each of ``periods`` lock-step periods after ``warmup`` ones."""
    with private_context(domain_id) as context:
        return _period_us(context, periods, warmup, recorder, processes, domain_id)


def _period_us(context: Any, periods: int, warmup: int, recorder: bool, processes: bool,
               domain_id: int) -> list[float]:
    roles = ['reference', 'controller'] + ['recorder'] * recorder
    procs: list[subprocess.Popen[bytes]] = []
    nodes: list[Node] = []
    try:
        ex = EventsExecutor(context=context)
        if processes:
            env = {**os.environ, 'ROS_DOMAIN_ID': str(domain_id)}
            procs = [subprocess.Popen([sys.executable, str(Path(__file__).resolve()), '--role', r], env=env)
                     for r in roles]
        else:
            nodes = [{'reference': Reference, 'controller': Controller, 'recorder': Recorder}[r](context=context)
                     for r in roles]
        plant = Plant(context=context)
        nodes.append(plant)
        for node in nodes:
            ex.add_node(node)
        subscribers = 2 + recorder
        if not spin_until(ex, lambda: plant.state_pub.get_subscription_count() >= subscribers
                           and plant.cmd_sub.get_publisher_count() >= 1, 30.0):
            raise TimeoutError('floor: roles did not match within 30 s')
        # Discovery is not symmetric: re-send the first state until it is answered.
        plant.limit = warmup + periods + 1
        for _ in range(300):
            plant.publish()
            if spin_until(ex, lambda: plant.k > 0, 0.1):
                break
        else:
            raise TimeoutError('floor: the first state was never answered')
        if not spin_until(ex, lambda: len(plant.times) > plant.limit, 60.0 + periods * 0.01):
            raise TimeoutError(f'floor: stalled at period {plant.k}')
        t = plant.times[-periods - 1:]
        return [(b - a) * 1e6 for a, b in itertools.pairwise(t)]
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait(10)
        for node in nodes:
            node.destroy_node()


def _role_main(role: str) -> None:
    rclpy.init()
    node = {'reference': Reference, 'controller': Controller, 'recorder': Recorder}[role]()
    ex = EventsExecutor()
    ex.add_node(node)
    try:
        spin_until(ex, lambda: not rclpy.ok(), slice_s=0.1)  # SIGTERM shuts the context down
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException, RCLError):
        pass  # SIGTERM may shut the context down under a callback that is about to publish
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__' and '--role' in sys.argv:
    _role_main(sys.argv[sys.argv.index('--role') + 1])
