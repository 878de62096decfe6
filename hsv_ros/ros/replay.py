"""Replay a recorded run: publish it with its timing, or re-verify the controller against it.

:class:`Player` mirrors ``ros2 bag play``: recorded CDR bytes are published as
they are (no decoding), at the recorded log-time spacing divided by ``rate``, with
the QoS the recording's publishers offered; ``--clock`` publishes ``/clock`` with
the playback time, ``--loop`` repeats, ``--start-offset`` skips the beginning,
remaps rename topics.

:func:`verify_controller` drives a fresh controller node, configured from the
file's metadata, with the recorded ``/hsv/state`` and ``/hsv/reference`` in
lock-step, and compares every command it answers with the recorded
``/hsv/actuator_cmd`` bit for bit.
"""
from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
import yaml
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from hsv_ros import signals
from hsv_ros.parameters import CONTROLLER, specs_for, validate
from hsv_ros.ros.bag import BagMessage, BagReader
from hsv_ros.ros.messages import clock, message_class, stamp_ns
from hsv_ros.ros.qos import RELIABLE
from hsv_ros.ros.run_bag import parameters_from_metadata


class ReplayError(Exception):
    """A replay that cannot run; the message names the file and the problem."""


_POLICIES = {
    'reliability': (ReliabilityPolicy, ReliabilityPolicy.RELIABLE),
    'durability': (DurabilityPolicy, DurabilityPolicy.VOLATILE),
    'history': (HistoryPolicy, HistoryPolicy.KEEP_LAST),
}


def qos_from_offered(text: str, default: QoSProfile = RELIABLE) -> QoSProfile:
    """A publisher QoS that matches what the recording's publishers offered.

    As ``ros2 bag play``: RELIABLE only if every recorded publisher offered it,
    TRANSIENT_LOCAL only if every one did; depth is the largest offered.
    """
    try:
        offered = yaml.safe_load(text) if text and text.strip() else []
    except yaml.YAMLError:
        offered = []
    if not isinstance(offered, list) or not offered or not all(isinstance(p, dict) for p in offered):
        return default

    def policy(key: str, strict: str) -> Any:
        enum, fallback = _POLICIES[key]
        values = [str(p.get(key, '')).upper() for p in offered]
        if all(v == strict for v in values):
            return enum[strict]
        lenient = {'reliability': 'BEST_EFFORT', 'durability': 'VOLATILE', 'history': 'KEEP_LAST'}[key]
        return enum[lenient] if values else fallback

    depth = max(int(p.get('depth', 0) or 0) for p in offered) or default.depth
    return QoSProfile(history=policy('history', 'KEEP_LAST'), depth=depth,
                      reliability=policy('reliability', 'RELIABLE'),
                      durability=policy('durability', 'TRANSIENT_LOCAL'))


@dataclass
class PlayOptions:
    """``ros2 bag play`` options that ``hsv replay`` supports."""

    rate: float = 1.0
    topics: Sequence[str] = ()
    exclude_topics: Sequence[str] = ()
    clock_hz: float | None = None
    loop: bool = False
    start_offset: float = 0.0
    remaps: dict[str, str] = field(default_factory=dict)
    wait_for_subscribers: float = 0.0  #: s to wait for each topic to have a subscriber first

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ReplayError(f'--rate must be > 0, got {self.rate}')
        if self.clock_hz is not None and not (math.isfinite(self.clock_hz) and self.clock_hz > 0):
            raise ReplayError(f'--clock must be > 0 Hz, got {self.clock_hz}')
        if not (math.isfinite(self.start_offset) and self.start_offset >= 0):
            raise ReplayError(f'--start-offset must be >= 0 s, got {self.start_offset}')


class Player:
    """Publishes a bag's messages on a node, with their recorded timing."""

    def __init__(self, node: Node, reader: BagReader, options: PlayOptions,
                 warn: Callable[[str], None] | None = None) -> None:
        self.node, self.reader, self.options = node, reader, options
        self.warn = warn or node.get_logger().warning
        self.publishers: dict[str, Any] = {}
        self.published = 0
        wanted = set(options.topics) if options.topics else set(reader.topics)
        for topic, info in reader.topics.items():
            if topic not in wanted or topic in options.exclude_topics:
                continue
            if options.clock_hz is not None and topic == signals.TOPIC_CLOCK:
                continue  # --clock replaces the recorded clock
            try:
                cls = message_class(info.type_name)
            except ValueError as exc:
                self.warn(f'skipping topic {topic}: {exc}')
                continue
            name = options.remaps.get(topic, topic)
            self.publishers[topic] = node.create_publisher(cls, name, qos_from_offered(info.offered_qos_profiles))
        missing = set(options.topics) - set(reader.topics)
        if missing:
            self.warn(f'topic(s) not in {reader.path.name}: {", ".join(sorted(missing))}')
        self.clock_pub = None
        if options.clock_hz is not None:
            self.clock_pub = node.create_publisher(type(clock(0)), '/clock', 10)

    def _messages(self) -> Iterable[BagMessage]:
        first = self.reader.start_ns + round(self.options.start_offset * 1e9)
        for msg in self.reader.messages(topics=list(self.publishers)):
            if msg.log_time_ns >= first:
                yield msg

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + self.options.wait_for_subscribers
        pubs = [*self.publishers.values(), *([self.clock_pub] if self.clock_pub is not None else [])]
        while time.monotonic() < deadline and not all(p.get_subscription_count() for p in pubs):
            time.sleep(0.01)

    def play(self, keep_going: Callable[[], bool] = lambda: True) -> int:
        """Publish until the end (forever with ``loop``) or until ``keep_going()`` is false.

        :return: the number of messages published.
        """
        if self.options.wait_for_subscribers > 0:
            self._wait_for_subscribers()
        rate = self.options.rate
        clock_period = 1.0 / self.options.clock_hz if self.options.clock_hz else None
        while True:
            start_wall = time.perf_counter()
            bag_start: int | None = None
            next_clock = start_wall
            for msg in self._messages():
                if bag_start is None:
                    bag_start = msg.log_time_ns
                due = start_wall + (msg.log_time_ns - bag_start) * 1e-9 / rate
                while True:
                    now = time.perf_counter()
                    if clock_period is not None and next_clock <= min(due, now):
                        self._publish_clock(bag_start + round((next_clock - start_wall) * rate * 1e9))
                        next_clock += clock_period
                        continue
                    if now >= due:
                        break
                    wake = due if clock_period is None else min(due, next_clock)
                    time.sleep(max(0.0, min(wake - now, 0.05)))
                    if not keep_going():
                        return self.published
                self.publishers[msg.topic].publish(msg.data)
                self.published += 1
            if not self.options.loop or bag_start is None or not keep_going():
                return self.published

    def _publish_clock(self, ns: int) -> None:
        assert self.clock_pub is not None
        self.clock_pub.publish(clock(ns))


# --- Controller re-verification -------------------------------------------------------------

@dataclass(frozen=True)
class Mismatch:
    """The first command that differs from the recording."""

    t: float
    signal: str
    recorded: float
    replayed: float

    def __str__(self) -> str:
        return (f't = {self.t:.6f} s: {self.signal} recorded {self.recorded!r} '
                f'({_hex(self.recorded)}), replayed {self.replayed!r} ({_hex(self.replayed)})')


def _hex(x: float) -> str:
    return struct.pack('>d', x).hex()


@dataclass(frozen=True)
class VerifyResult:
    steps: int
    mismatch: Mismatch | None
    missing: int  #: recorded commands the fresh controller did not answer

    @property
    def ok(self) -> bool:
        return self.mismatch is None and self.missing == 0 and self.steps > 0


class _Driver(Node):
    """Publishes recorded state and reference; collects the controller's commands."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('hsv_verify_driver', **kwargs)
        self.state_pub = self.create_publisher(JointState, signals.TOPIC_STATE, RELIABLE)
        self.ref_pub = self.create_publisher(JointState, signals.TOPIC_REFERENCE, RELIABLE)
        self.clock_pub = self.create_publisher(type(clock(0)), signals.TOPIC_CLOCK, 10)
        self.commands: dict[int, JointState] = {}
        self.create_subscription(JointState, signals.TOPIC_COMMAND, self._on_command, RELIABLE)

    def _on_command(self, msg: JointState) -> None:
        self.commands[stamp_ns(msg.header.stamp)] = msg

    def matched(self) -> bool:
        return (self.state_pub.get_subscription_count() > 0 and self.ref_pub.get_subscription_count() > 0
                and self.count_publishers(signals.TOPIC_COMMAND) > 0)


def _spin_until(executor: EventsExecutor, cond: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def verify_controller(path: str | Path, overrides: dict[str, Any] | None = None, *, domain_id: int | None = None,
                      step_timeout: float = 5.0) -> VerifyResult:
    """Re-run a fresh controller node on a recording and compare its commands bit for bit.

    :param overrides: controller parameters to change against the recording (a
        changed gain must make the verification fail).
    :raises ReplayError: the file lacks what verification needs.
    """
    from hsv_controller_node.node import ControllerNode
    from hsv_ros.ros.domain import pick_domain_id

    with BagReader(path) as reader:
        for topic in (signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND):
            if topic not in reader.topics:
                raise ReplayError(f'{reader.path}: no {topic} recorded')
        values = parameters_from_metadata(reader.metadata)
        if not values:
            raise ReplayError(f'{reader.path}: no hsv_parameters metadata record (not an hsv_ros run)')
        by_stamp: dict[str, dict[int, bytes]] = {signals.TOPIC_STATE: {}, signals.TOPIC_REFERENCE: {},
                                                 signals.TOPIC_COMMAND: {}}
        for msg in reader.messages(topics=list(by_stamp)):
            decoded = deserialize_message(msg.data, JointState)
            by_stamp[msg.topic].setdefault(stamp_ns(decoded.header.stamp), msg.data)
    controller_values = {s.name: values[s.name] for s in specs_for(CONTROLLER) if s.name in values}
    controller_values.update(validate(overrides or {}, 'verification overrides'))
    states, refs, cmds = (by_stamp[t] for t in (signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND))
    stamps = sorted(set(states) & set(refs) & set(cmds))

    context = Context()
    rclpy.init(context=context, domain_id=pick_domain_id() if domain_id is None else domain_id)
    nodes: list[Node] = []
    try:
        executor = EventsExecutor(context=context)
        params = [Parameter(k, value=v) for k, v in controller_values.items()]
        params.append(Parameter('use_sim_time', value=True))
        controller = ControllerNode(context=context, parameter_overrides=params)
        driver = _Driver(context=context)
        nodes += [controller, driver]
        for node in nodes:
            executor.add_node(node)
        if not _spin_until(executor, driver.matched, 30.0):
            raise ReplayError('the controller node did not match the verification driver')
        missing = 0
        for i, ns in enumerate(stamps):
            driver.clock_pub.publish(clock(ns))
            for attempt in range(3):  # the first samples may race discovery: re-send, the node is idempotent
                driver.state_pub.publish(states[ns])
                driver.ref_pub.publish(refs[ns])
                if _spin_until(executor, lambda: ns in driver.commands, step_timeout if attempt else 0.5):
                    break
            if ns not in driver.commands:
                missing += 1
                continue
            replayed = driver.commands.pop(ns)
            recorded = deserialize_message(cmds[ns], JointState)
            for name in signals.COMMAND:
                a = recorded.position[list(recorded.name).index(name)]
                b = replayed.position[list(replayed.name).index(name)]
                if struct.pack('>d', a) != struct.pack('>d', b):
                    return VerifyResult(i + 1, Mismatch(ns * 1e-9, name, a, b), missing)
        return VerifyResult(len(stamps), None, missing)
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)

