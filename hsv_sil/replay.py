"""Replay a recorded run: publish it with its timing, as ``ros2 bag play`` does.

:class:`Player` mirrors ``ros2 bag play``: recorded CDR bytes are published as
they are (no decoding), at the recorded log-time spacing divided by ``rate``, with
the QoS the recording's publishers offered (a message that is not one of its topic's type,
:mod:`hsv_ros.ros.wire`, is skipped and counted: :attr:`Player.refused`); ``--clock`` publishes ``/clock`` with
the playback time, ``--loop`` repeats, ``--start-offset`` skips the beginning,
remaps rename topics.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import yaml
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hsv_ros.ros import topics
from hsv_ros.ros.bag import BagMessage, BagReader
from hsv_ros.ros.messages import clock, message_class
from hsv_ros.ros.wire import checker


class ReplayError(Exception):
    """A replay that cannot run; the message names the file and the problem."""


_POLICIES = {
    'reliability': (ReliabilityPolicy, ReliabilityPolicy.RELIABLE),
    'durability': (DurabilityPolicy, DurabilityPolicy.VOLATILE),
    'history': (HistoryPolicy, HistoryPolicy.KEEP_LAST),
}


def qos_from_offered(text: str, default: QoSProfile = topics.RELIABLE) -> QoSProfile:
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
        self._checks: dict[str, Callable[[bytes], object]] = {}
        self.published = 0
        self.refused: dict[str, int] = {}  #: messages skipped per topic: not of the topic's type
        wanted = set(options.topics) if options.topics else set(reader.topics)
        for topic, info in reader.topics.items():
            if topic not in wanted or topic in options.exclude_topics:
                continue
            if options.clock_hz is not None and topic == topics.CLOCK.name:
                continue  # --clock replaces the recorded clock
            try:
                cls = message_class(info.type_name)
            except ValueError as exc:
                self.warn(f'skipping topic {topic}: {exc}')
                continue
            name = options.remaps.get(topic, topic)
            self._checks[topic] = checker(info.type_name)
            self.publishers[topic] = node.create_publisher(cls, name, qos_from_offered(info.offered_qos_profiles))
        missing = set(options.topics) - set(reader.topics)
        if missing:
            self.warn(f'topic(s) not in {reader.path.name}: {", ".join(sorted(missing))}')
        self.clock_pub = None
        if options.clock_hz is not None:
            self.clock_pub = node.create_publisher(type(clock(0)), topics.CLOCK.name, topics.CLOCK.qos)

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
                if self._publishable(msg):
                    self.publishers[msg.topic].publish(msg.data)
                    self.published += 1
            if not self.options.loop or bag_start is None or not keep_going():
                return self.published

    def _publishable(self, msg: BagMessage) -> bool:
        """``msg`` is one of its topic's type, else it is counted (and the first of a topic warned about)."""
        try:
            self._checks[msg.topic](msg.data)
        except ValueError as exc:
            if msg.topic not in self.refused:
                self.warn(f'{msg.topic}: skipping messages that are not {self.reader.topics[msg.topic].type_name} '
                          f'(the first at log time {msg.log_time_ns} ns: {exc})')
            self.refused[msg.topic] = self.refused.get(msg.topic, 0) + 1
            return False
        return True

    def _publish_clock(self, ns: int) -> None:
        assert self.clock_pub is not None
        self.clock_pub.publish(clock(ns))
