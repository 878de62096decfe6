"""A flooder for fault tests: a real rclpy node that publishes malformed bytes on every suite topic.

What a hostile or just buggy node on the run's domain sends (issue 31): random bytes behind a CDR
header, truncated messages, a length field of 2^31, flipped bytes, strings that are not UTF-8, a
negative ``/clock``, and well-formed JointStates without the run's code (or with a made-up one),
stamped anywhere (+1000 s among them). Seeded: the same bytes in the same order every time.

Run it as a process beside a run (``python tests/flooder.py --rate 1000 --seconds 60``, on the
run's ``ROS_DOMAIN_ID``): it publishes ``--rate`` messages a second on each topic until killed or
``--seconds`` passed, and prints how many it sent (``sent N messages in S s``) at the end.
"""
from __future__ import annotations

import argparse
import random
import signal
import struct
import sys
import time
from typing import Any

#: The suite's topics and the word on /hsv/recorder/ready, each with its type.
FLOODED = ('/clock', '/hsv/state', '/hsv/state_true', '/hsv/reference', '/hsv/actuator_cmd',
           '/hsv/controller/internals', '/hsv/setpoint', '/hsv/parameter_changes', '/diagnostics', '/hsv/faults',
           '/hsv/recorder/ready')
HEADER = b'\x00\x01\x00\x00'
PERIOD_NS = 10_000_000
POOL = 997  #: messages made per topic


def garbage(rng: random.Random, topic: str) -> bytes:
    """One malformed (or well-formed but foreign) message for ``topic``."""
    from hsv_ros import signals
    from hsv_ros.ros.messages import JointStateCodec

    names = signals.SIGNALS.get(topic, signals.STATE)
    valid = JointStateCodec(names).encode(rng.randrange(0, 2000) * PERIOD_NS, [rng.uniform(-1e3, 1e3)] * len(names))
    how = rng.randrange(9)
    if how == 0:
        return HEADER + rng.randbytes(rng.randrange(1, 200))
    if how == 1:
        return valid[:rng.randrange(1, len(valid))]
    if how == 2:  # a length of 2^31: the frame_id's, then the names'
        data = bytearray(valid)
        at = 12 if rng.random() < 0.5 else 16
        data[at:at + 4] = struct.pack('<I', 2**31)
        return bytes(data)
    if how == 3:
        data = bytearray(valid)
        for _ in range(rng.randrange(1, 5)):
            data[rng.randrange(len(data))] ^= rng.randrange(1, 256)
        return bytes(data)
    if how == 4:  # a negative time
        return HEADER + struct.pack('<iI', -rng.randrange(1, 2**31), rng.randrange(10**9))
    if how == 5:  # not UTF-8: the first name's bytes
        data = bytearray(valid)
        data[28:30] = b'\xff\xfe'
        return bytes(data)
    if how == 6:  # well-formed, 1000 s ahead (or stamped off the grid)
        return JointStateCodec(names).encode(1000 * 10**9 + rng.choice([0, 1234]), [0.0] * len(names))
    if how == 7:  # well-formed, with a made-up code
        from hsv_ros.ros.auth import Authenticator

        return JointStateCodec(names, Authenticator(rng.randbytes(32)).signer(topic)).encode(
            rng.randrange(0, 2000) * PERIOD_NS, [0.0] * len(names))
    return rng.randbytes(rng.randrange(4, 64))


class Flooder:
    """Publishes :func:`garbage` on every topic of :data:`FLOODED`, ``rate`` messages a second each.

    :ivar sent: messages published (Fast DDS refuses some byte strings: not counted).
    """

    def __init__(self, context: Any, rate: float = 1000.0, seed: int = 31, name: str = 'flooder') -> None:
        from rclpy.clock import Clock, ClockType
        from rclpy.node import Node

        from hsv_ros.ros import topics
        from hsv_ros.ros.messages import message_class

        self.node = Node(name, context=context)
        rng = random.Random(seed)
        self.sent = 0
        #: the messages of each topic, made once (making one costs more than publishing it), sent in turn
        self.pool = {topic: [garbage(rng, topic) for _ in range(POOL)] for topic in FLOODED}
        self._next = 0
        qos = {**{t.name: t.qos for t in topics.TOPICS.values()}, topics.READY.name: topics.READY.qos}
        types = {**{t.name: t.type_name for t in topics.TOPICS.values()}, topics.READY.name: topics.STRING_TYPE}
        self.publishers = {topic: self.node.create_publisher(message_class(types[topic]), topic, qos[topic])
                           for topic in FLOODED}
        self.rate = rate
        self.rounds = 0  # messages sent per topic (one round: one on each)
        self.start = time.monotonic()
        self.node.create_timer(0.005, self.flood, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def flood(self) -> None:
        """Catch up with ``rate`` messages a second on each topic since the start."""
        from rclpy._rclpy_pybind11 import RCLError

        due = int(self.rate * (time.monotonic() - self.start))
        for _ in range(due - self.rounds):
            self.rounds += 1
            self._next = (self._next + 1) % POOL
            for topic, pub in self.publishers.items():
                try:
                    pub.publish(self.pool[topic][self._next])
                    self.sent += 1
                except RCLError:
                    pass  # Fast DDS refuses to serialize some byte strings


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='messages a second on each topic')
    parser.add_argument('--seconds', type=float, default=60.0, help='stop after this long')
    options = parser.parse_args()
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init()
    flooder = Flooder(None, options.rate)
    executor = SingleThreadedExecutor()
    executor.add_node(flooder.node)
    start = time.monotonic()
    stop: list[int] = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    print('flooding', flush=True)
    try:
        while not stop and time.monotonic() - start < options.seconds:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    print(f'sent {flooder.sent} messages ({flooder.rounds} on each of {len(FLOODED)} topics, Fast DDS refused '
          f'the rest) in {time.monotonic() - start:.1f} s', flush=True)
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
