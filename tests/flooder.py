"""A flooder for fault tests: real rclpy publishers of malformed bytes on every suite topic, a process a topic.

What a hostile or just buggy node on the run's domain sends (issue 31): random bytes behind a CDR
header, truncated messages, a length field of 2^31, flipped bytes, strings that are not UTF-8, a
negative ``/clock``, and well-formed JointStates without the run's code (or with a made-up one),
stamped anywhere (+1000 s among them). Seeded: the same bytes in the same order every time.

Run it beside a run (``python tests/flooder.py --rate 1000 --seconds 60``, on the run's
``ROS_DOMAIN_ID``): it starts one process per topic (``--topic T``: that process alone), each
publishing ``--rate`` pre-serialized messages a second on its topic until killed or ``--seconds``
passed; it prints ``flooding`` once every one publishes, and how many each sent at the end. One process
a topic because a publish costs 26 us of CPU here and more than 80 us of wall time when its readers
are busy (rclpy 7.1, Fast DDS 2.14, the 2-core VM): one process could not keep 11 topics at 1000 a second.
"""
from __future__ import annotations

import argparse
import random
import re
import signal
import struct
import subprocess
import sys
import time
import zlib

#: The suite's topics and the word on /hsv/recorder/ready.
FLOODED = ('/clock', '/hsv/state', '/hsv/state_true', '/hsv/reference', '/hsv/actuator_cmd',
           '/hsv/controller/internals', '/hsv/setpoint', '/hsv/parameter_changes', '/diagnostics', '/hsv/faults',
           '/hsv/recorder/ready')
HEADER = b'\x00\x01\x00\x00'
PERIOD_NS = 10_000_000
POOL = 997  #: messages made per topic
SLEEP = 0.001  #: s between two looks at the time (the messages due then are sent at once)


#: The authenticated run flown under the flood (tests/test_flood.py, bench/flood.py): 50 steps, wall-clock timeouts
#: long enough for a machine the flood slows down (a command waits behind the flood's).
RUN = {'duration': 0.5, 'uncertainty_case': 'minus40', 'command_timeout': 60.0, 'peer_wait_timeout': 60.0}


def sent_rates(text: str) -> dict[str, float]:
    """What each topic's process said it sent a second (its last line, ``sent N on TOPIC in S s ...``)."""
    return {topic: int(n) / float(s) for n, topic, s in re.findall(r'sent (\d+) on (\S+) in ([\d.]+) s', text)}


def not_recorded(line: str) -> int:
    """Messages a line of a recording's ``hsv_recording`` says it did not record (``, N <reason> (not recorded``)."""
    return sum(int(n) for n in re.findall(r'(?:^|, )(\d+) [a-z ]+ \(not recorded', line))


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


def _accepted(publisher: object, data: bytes) -> bool:
    """Whether Fast DDS takes ``data`` from ``publisher`` (it refuses a byte string longer than a fixed-size
    type's, e.g. most made for a Clock): the pool keeps only those, so that the flood is at its rate and no
    process spins on refusals."""
    from rclpy._rclpy_pybind11 import RCLError

    try:
        publisher.publish(data)  # type: ignore[attr-defined]
    except RCLError:
        return False
    return True


def flood(topic: str, rate: float, seconds: float, seed: int) -> int:
    """Publish :func:`garbage` on ``topic`` at ``rate`` a second (catching up after a stall) for ``seconds``."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.node import Node

    from hsv_ros.ros import topics
    from hsv_ros.ros.messages import message_class

    rclpy.init()
    qos = {**{t.name: t.qos for t in topics.TOPICS.values()}, topics.READY.name: topics.READY.qos}
    types = {**{t.name: t.type_name for t in topics.TOPICS.values()}, topics.READY.name: topics.STRING_TYPE}
    node = Node(f'flooder_{FLOODED.index(topic)}')
    publisher = node.create_publisher(message_class(types[topic]), topic, qos[topic])
    rng = random.Random(seed * 1000 + zlib.crc32(topic.encode()))
    pool = [garbage(rng, topic) for _ in range(POOL)]  # made once: making one costs more than publishing it
    pool = [data for data in pool if _accepted(publisher, data)]  # each sent once, before 'flooding'
    if not pool:
        raise SystemExit(f'flooder: Fast DDS refuses every message made for {topic}')
    stop: list[int] = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    print('flooding', flush=True)
    start = time.monotonic()
    sent = 0
    while not stop and (now := time.monotonic()) - start < seconds:
        due = int(rate * (now - start))
        while sent < due and not stop:
            try:
                publisher.publish(pool[sent % len(pool)])
            except RCLError:  # the context shut down under the loop: a stop
                stop.append(1)
                break
            sent += 1
        time.sleep(SLEEP)
    print(f'sent {sent} on {topic} in {time.monotonic() - start:.1f} s ({len(pool)} different messages)', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='messages a second on each topic')
    parser.add_argument('--seconds', type=float, default=60.0, help='stop after this long')
    parser.add_argument('--seed', type=int, default=31)
    parser.add_argument('--topic', choices=FLOODED, help='flood this topic alone, in this process')
    options = parser.parse_args()
    if options.topic:
        return flood(options.topic, options.rate, options.seconds, options.seed)
    children = [subprocess.Popen([sys.executable, __file__, '--topic', topic, '--rate', str(options.rate),
                                  '--seconds', str(options.seconds), '--seed', str(options.seed)],
                                 stdout=subprocess.PIPE, text=True) for topic in FLOODED]

    def stop(*_: object) -> None:
        for child in children:
            child.terminate()

    signal.signal(signal.SIGTERM, stop)
    try:
        for child in children:
            assert child.stdout is not None
            if child.stdout.readline().strip() != 'flooding':
                return 1
        print('flooding', flush=True)
        for child in children:
            out, _ = child.communicate()
            print(out.strip(), flush=True)
    except KeyboardInterrupt:
        stop()
        for child in children:
            child.wait()
    return max(child.returncode or 0 for child in children)


if __name__ == '__main__':
    sys.exit(main())
