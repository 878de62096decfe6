"""hsv_recorder_node: record the hsv topics to a rosbag2-compatible MCAP file.

rosbag2 is not available as wheels, so this node does what ``ros2 bag record -s
mcap`` does for the topics of the suite (file layout: :mod:`hsv_ros.ros.bag`):

- raw (still serialized) subscriptions, RELIABLE with a deep history, so that
  lock-step runs lose nothing; a publisher offering BEST_EFFORT does not match;
- a topic's channel is created at its first message, with the offered QoS and the
  type hash of the suite's own publishers of the topic's type
  (``get_publishers_info_by_topic``: the expected node first, any other publisher of
  that type if it is not there; the local .json hash if the graph does not know
  one); a publisher of another type never matches and is warned about once
  (:class:`~hsv_ros.ros.graph.GraphWatch`);
- a message bigger than any suite message (:data:`~hsv_ros.ros.inputs.MAX_MESSAGE_BYTES`)
  is not recorded but counted: one topic's garbage costs no other topic anything;
- statistics take constant memory (:class:`~hsv_ros.stamp_set.StampSet`) and count
  missing stamps from t = 0 to the last stamp of any recorded topic (``hsv_recording``);
  every publisher seen on a recorded topic, foreign or restarted, is listed with
  when it was seen (``hsv_publishers``);
- ``log_time`` is the receive time on this node's clock (sim time with
  ``use_sim_time:=true``: the last ``/clock`` recorded, or the node's clock when
  ``/clock`` is not among the topics); ``publish_time`` is the receive time too: rclpy 7.1.6's
  EventsExecutor cannot call a callback with the message info that carries the
  source timestamp, and the sample's own time travels in its header anyway;
- on SIGINT/SIGTERM or :meth:`RecorderNode.close` it takes what DDS already
  delivered but no callback has handled yet, then finishes the file.

Parameters: ``output`` (file; default ``hsv_<UTC time>.mcap``), ``topics`` (default:
every topic of :data:`hsv_ros.ros.topics.TOPICS`), ``compression``
(``zstd``, ``lz4`` or ``none``), ``control_rate_hz`` (the period stamps are counted
on, as the other nodes have it).
"""
from __future__ import annotations

import struct
import sys
import time
from collections.abc import Callable, Iterable
from datetime import UTC, datetime
from functools import partial
from pathlib import Path
from typing import Any, cast

import rclpy
import yaml
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import ClockType, ROSClock
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.time import Time

from hsv_ros.parameters import SPEC_BY_NAME, Config, ConfigError
from hsv_ros.ros import graph
from hsv_ros.ros.bag import BagError, BagWriter, type_hash
from hsv_ros.ros.inputs import LOG_THROTTLE, MAX_MESSAGE_BYTES
from hsv_ros.ros.messages import message_class
from hsv_ros.ros.node_params import descriptor, run
from hsv_ros.ros.topics import CLOCK, RECORDING, TOPICS
from hsv_ros.stamp_set import StampSet

NODE_NAME = 'hsv_recorder_node'


def _metadata_records(path: str) -> dict[str, dict[str, str]]:
    """Metadata records from a YAML file ``{name: {key: value}}``.

    :raises ConfigError: unreadable file or another layout, naming the file.
    """
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f'{NODE_NAME}: metadata file {path}: {exc}') from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise ConfigError(f'{NODE_NAME}: metadata file {path}: expected {{record name: {{key: value}}}}')
    return {str(name): {str(k): str(v) for k, v in record.items()} for name, record in data.items()}


class RecorderNode(Node):
    """Subscribe to the configured topics and write every message to one MCAP file.

    :param kwargs: passed to :class:`rclpy.node.Node` (``context=``, ``parameter_overrides=``, ...).
    :raises ConfigError: a topic without a known type, a bad metadata file, an output not writable.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        default_output = datetime.now(UTC).strftime('hsv_%Y%m%d_%H%M%S.mcap')
        output = self._declare('output', default_output, 'MCAP file to write (overwritten if it exists).')
        topics = self._declare('topics', list(TOPICS), 'Topics to record; each must be one of the hsv topics.')
        compression = self._declare('compression', 'zstd', 'Chunk compression: zstd, lz4 or none.')
        metadata = self._declare('metadata', '', 'YAML file of MCAP metadata records to attach '
                                 '({record name: {key: value}}), e.g. how the run was made; empty for none.')
        rate = SPEC_BY_NAME['control_rate_hz']
        try:
            period_ns = Config.of({rate.name: self.declare_parameter(rate.name, rate.default, descriptor(rate)).value},
                                  NODE_NAME).control_period_ns
        except (ParameterException, ValueError) as exc:
            raise ConfigError(f'{NODE_NAME}: {rate.name}: {exc}') from None
        unknown = [t for t in topics if t not in TOPICS]
        if unknown:
            raise ConfigError(f'{NODE_NAME}: cannot record {", ".join(unknown)}: type unknown '
                              f'(known: {", ".join(TOPICS)})')
        records = _metadata_records(metadata) if metadata else {}
        try:
            self._bag = BagWriter(output, compression=compression)
        except BagError as exc:
            raise ConfigError(f'{NODE_NAME}: output: {exc}') from None
        for name, data in records.items():
            self._bag.add_metadata(name, data)
        self._counts = dict.fromkeys(topics, 0)
        self._stamps = {topic: StampSet(period_ns) for topic in topics}
        self._refused = dict.fromkeys(topics, 0)  # too big to be a suite message
        self._taps: dict[str, list[Callable[[bytes], None]]] = {topic: [] for topic in topics}
        self._sim_ns: int | None = None  # stamp of the last recorded /clock
        self._ros_clock = cast(ROSClock, self.get_clock())  # a node's clock is a ROSClock
        self._on_sim_time = self._ros_clock.ros_time_is_active
        self._clock_recorded = CLOCK.name in topics
        self._drives_clock = self._clock_recorded and self._take_over_time_source()
        self._first_look = time.monotonic()
        self._seen: dict[tuple[str, graph.Publisher], list[float]] = {}  # first and last look, s since start
        self.graph = graph.GraphWatch(self, topics, on_look=self._looked)
        self._recording: dict[str, Subscription] = {
            topic: self.create_subscription(message_class(TOPICS[topic].type_name), topic,
                                            partial(self._receive, topic), RECORDING, raw=True)
            for topic in topics}
        self.get_logger().info(f'recording {len(topics)} topics to {self._bag.path}')

    def _declare(self, name: str, default: Any, description: str) -> Any:
        descriptor = ParameterDescriptor(description=description, read_only=True)
        try:
            return self.declare_parameter(name, default, descriptor).value
        except ParameterException as exc:
            raise ConfigError(f'{NODE_NAME}: {name}: {exc}') from None

    @property
    def output(self) -> str:
        """The file being written."""
        return str(self._bag.path)

    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded so far, per topic."""
        return dict(self._counts)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Attach an MCAP metadata record (e.g. :func:`hsv_ros.ros.run_bag.run_metadata`); on disk at once."""
        self._bag.add_metadata(name, data)

    def records(self, topic: str) -> bool:
        """``topic`` is one of the recorded topics."""
        return topic in self._counts

    def matched(self, topics: Iterable[str]) -> bool:
        """Each of ``topics`` (recorded ones) has a publisher matched to this recorder."""
        return all(self._recording[t].get_publisher_count() >= 1 for t in topics if t in self._recording)

    def tap(self, topic: str, sink: Callable[[bytes], None]) -> None:
        """Also hand every recorded message of ``topic`` (its CDR bytes) to ``sink``, once written.

        A node in the same process that needs the samples takes them here instead of
        subscribing a second time (:func:`hsv_sil.inproc.run_inproc`).

        :raises ValueError: a topic that is not recorded.
        """
        if topic not in self._counts:
            raise ValueError(f'{NODE_NAME}: cannot tap {topic}: not recorded')
        self._taps[topic].append(sink)

    def _take_over_time_source(self) -> bool:
        """Set this node's clock from the ``/clock`` messages it records; ``True`` if it does.

        rclpy's time source subscribes to ``/clock`` a second time only to set that clock:
        a BEST_EFFORT subscription with a Python message and callback per tick, about a
        third of what recording a lock-step period costs in process (measured: 60 of 128 us
        a period over not recording, on a slow phase of the development VM). Detaching it
        leaves its ``use_sim_time`` handling in place. Falls back to rclpy's when its
        internals are not as expected.
        """
        detach = getattr(getattr(self, '_time_source', None), 'detach_node', None)
        if not callable(detach):
            return False
        detach()
        return True

    def _now(self) -> int:
        """Log time of a message received now (ns).

        With ``/clock`` recorded: on sim time the last ``/clock`` recorded (what this
        node's clock says, without asking rclpy per message), otherwise the system clock,
        which is what rclpy's ROS clock reads without sim time; a change of
        ``use_sim_time`` takes effect at the next ``/clock``. Without it: this node's clock.
        """
        if not self._clock_recorded:
            return self._ros_clock.now().nanoseconds
        if not self._on_sim_time:
            return time.time_ns()
        return self._ros_clock.now().nanoseconds if self._sim_ns is None else self._sim_ns

    def _tick(self, stamp_ns: int) -> None:
        """A recorded ``/clock``: the sim time from now on (and this node's clock, if it drives it)."""
        self._sim_ns = stamp_ns
        self._on_sim_time = self._ros_clock.ros_time_is_active
        if self._drives_clock and self._on_sim_time:
            self._ros_clock.set_ros_time_override(Time(nanoseconds=stamp_ns, clock_type=ClockType.ROS_TIME))

    def _looked(self, topic: str, pubs: list[graph.Publisher]) -> None:
        """Note when each publisher of a recorded topic was seen (for ``hsv_publishers``)."""
        now = time.monotonic() - self._first_look
        for pub in pubs:
            self._seen.setdefault((topic, pub), [now, now])[1] = now

    def _receive(self, topic: str, data: bytes) -> None:
        if len(data) > MAX_MESSAGE_BYTES:
            self._refused[topic] += 1
            self.get_logger().warning(f'{topic}: a message of {len(data)} bytes, more than a suite message '
                                      f'has ({MAX_MESSAGE_BYTES}); not recorded', throttle_duration_sec=LOG_THROTTLE)
            return
        if len(data) >= 12:  # JointState and Clock both start with a stamp (int32 sec, uint32 nanosec)
            sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
            stamp_ns = sec * 1_000_000_000 + nanosec
            self._stamps[topic].add(stamp_ns)
            if topic == CLOCK.name:
                self._tick(stamp_ns)
        if self._counts[topic] == 0:
            self._add_topic(topic)
        self._bag.write(topic, data, self._now())
        self._counts[topic] += 1
        for sink in self._taps[topic]:
            sink(data)

    def gaps(self) -> dict[str, int]:
        """Stamps missing per periodic topic, from t = 0 to the last stamp of any of them.

        In lock-step every topic has one message per step, so any missing stamp is a lost
        message; in free-run one of ``/hsv/state`` is a drop, one of ``/hsv/actuator_cmd``
        may also be a command the controller did not send in time. ``/hsv/setpoint`` is
        not periodic: never missing.
        """
        periodic = {t: s for t, s in self._stamps.items() if t in graph.EXPECTED_PUBLISHER}
        last = max((s.last for s in periodic.values()), default=-1)
        return {topic: stamps.missing(last) if topic in periodic else 0 for topic, stamps in self._stamps.items()}

    def _add_topic(self, topic: str) -> None:
        """The channel of ``topic``: type hash and QoS of the suite's publisher of its type."""
        type_name = TOPICS[topic].type_name
        infos = [p for p in self.get_publishers_info_by_topic(topic) if p.topic_type == type_name]
        want = graph.EXPECTED_PUBLISHER.get(topic)
        infos = [p for p in infos if p.node_name == want] or infos
        local = type_hash(type_name)
        hashes = {str(p.topic_type_hash) for p in infos}
        self._bag.add_topic(topic, type_name, [p.qos_profile for p in infos], local if local in hashes or not hashes
                            else next(iter(sorted(hashes))))

    def close(self) -> None:
        """Record what DDS already delivered, stop subscribing and finish the file. Idempotent."""
        if not self._recording:
            return
        for topic, subscription in self._recording.items():
            # Taking directly works after the context shut down (SIGINT), when no executor spins any more.
            while (taken := subscription.handle.take_message(subscription.msg_type, True)) is not None:
                self._receive(topic, taken[0])
            self.destroy_subscription(subscription)
        self._recording = {}
        if self.context.ok():
            self.graph.check()
        self.graph.destroy()
        gaps = self.gaps()
        self._bag.add_metadata('hsv_recording', {topic: self._statistics(topic, gaps[topic]) for topic in self._counts})
        self._bag.add_metadata('hsv_publishers', self._publisher_lines())
        self._bag.close()
        # After SIGINT the context (and with it /rosout) is gone: then say it on the console only.
        logger = self.get_logger() if self.context.ok() else rclpy.logging.get_logger(f'{NODE_NAME}.console')
        logger.info(f'wrote {sum(self._counts.values())} messages to {self._bag.path}')
        lost = {t: n for t, n in gaps.items() if n}
        if lost:
            logger.warning('stamps missing (dropped or never sent): '
                           + ', '.join(f'{t}: {n}' for t, n in lost.items()))

    def _statistics(self, topic: str, missing: int) -> str:
        stamps = self._stamps[topic]
        line = f'{self._counts[topic]} messages, {stamps.distinct} stamps, {missing} missing'
        if stamps.off_grid:
            line += f', {stamps.off_grid} off the {stamps.period_ns} ns grid'
        if self._refused[topic]:
            line += f', {self._refused[topic]} too big (not recorded)'
        return line

    def _publisher_lines(self) -> dict[str, str]:
        """Every publisher seen per recorded topic: node, GID, type, foreign or not, when (s after start)."""
        out: dict[str, list[str]] = {}
        for (topic, pub), (first, last) in sorted(self._seen.items(), key=lambda item: item[1][0]):
            flag = '' if graph.is_expected(topic, pub) else ' [foreign]'
            out.setdefault(topic, []).append(f'{pub}{flag} seen {first:.2f}-{last:.2f} s')
        return {topic: '; '.join(lines) for topic, lines in out.items()}

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Record until SIGINT or SIGTERM, then finish the file (exit 0); exit 2 on a bad parameter.

    The signal handling is that of every hsv node (:func:`hsv_ros.ros.node_params.run`):
    SIGINT ends the spin at a safe point, never inside a subscription callback.
    """
    return run(RecorderNode, args)


if __name__ == '__main__':
    sys.exit(main())
