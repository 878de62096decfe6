"""The CDR fast path the nodes publish and receive with, against rclpy's own serialization."""
from __future__ import annotations

import random
from typing import cast

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hsv_ros import signals
from hsv_ros.control import IIController
from hsv_ros.ros.messages import JointStateCodec, clock, clock_bytes, joint_state, stamp, stamp_ns

pytestmark = pytest.mark.ros  # needs rclpy and DDS


@pytest.mark.parametrize('names', [signals.STATE, signals.REFERENCE, signals.COMMAND, IIController.INTERNALS, (),
                                   ('a',), ('abc', 'de', 'fffffff')])
def test_encode_gives_what_rclpy_reads(names: tuple[str, ...]) -> None:
    codec = JointStateCodec(names)
    rng = random.Random(len(names))
    for _ in range(50):
        ns = rng.randrange(0, 2**45)
        values = [rng.uniform(-1e9, 1e9) for _ in names]
        msg = deserialize_message(codec.encode(ns, values), JointState)
        assert stamp_ns(msg.header.stamp) == ns and msg.header.frame_id == ''
        assert tuple(msg.name) == names and list(msg.position) == values
        assert len(msg.velocity) == len(msg.effort) == 0
        assert codec.decode(codec.encode(ns, values)) == (ns, names, tuple(values))


def test_decode_reads_any_joint_state_rclpy_writes() -> None:
    rng = random.Random(7)
    codec = JointStateCodec()
    for _ in range(300):
        msg = JointState()
        msg.header.stamp = stamp(rng.randrange(0, 2**45))
        msg.header.frame_id = 'f' * rng.randrange(0, 6)
        msg.name = ['n' * rng.randrange(0, 6) + str(i) for i in range(rng.randrange(0, 10))]
        msg.position = [rng.uniform(-1, 1) for _ in range(rng.randrange(0, 10))]
        msg.velocity = [rng.uniform(-1, 1) for _ in range(rng.randrange(0, 3))]
        msg.effort = [rng.uniform(-1, 1) for _ in range(rng.randrange(0, 3))]
        data = serialize_message(msg)
        want = (stamp_ns(msg.header.stamp), tuple(msg.name), tuple(msg.position))
        assert codec.decode(data) == want
        assert codec.decode(data) == want  # the cached layout gives the same


# Named ids: rclpy leaves CDR padding uninitialised, so the truncated message's bytes (and an id made of
# them) may differ between processes, which pytest-xdist's workers must not see.
@pytest.mark.parametrize('data', [b'', b'\x00\x01\x00\x00', b'\x00\x01\x00\x00' + b'\xff' * 24, b'\x07' * 40,
                                  bytes(serialize_message(joint_state(5, signals.STATE, [1.0] * 9)))[:100]],
                         ids=['empty', 'header only', 'header and junk', 'not cdr', 'truncated state'])
def test_decode_refuses_what_is_not_a_joint_state(data: bytes) -> None:
    with pytest.raises(ValueError, match='not a serialized JointState'):
        JointStateCodec().decode(data)


def test_the_cached_layout_refuses_a_bad_encapsulation_as_the_full_read_does() -> None:
    """A codec that read a state takes the same layout again on its fast path; bytes of that layout behind a
    representation id that is not CDR (first byte 0x3f: found by tests/test_fuzz.py in a recording) are refused
    there too, as rosbags refuses them."""
    codec = JointStateCodec()
    data = JointStateCodec(signals.STATE).encode(5_000_000_000, [1.0] * len(signals.STATE))  # exact, as nodes send
    codec.decode(data)
    for first in (0x3f, 0x01, 0xff):
        with pytest.raises(ValueError, match='not a serialized JointState'):
            codec.decode(bytes([first]) + data[1:])
    assert codec.decode(data)[0] == 5_000_000_000


def test_decode_refuses_a_joint_state_whose_last_values_are_cut_after_their_padding() -> None:
    """A velocity or effort sequence whose elements follow 4 bytes of padding (to 8), cut within its last value:
    the length check counted no padding, so a message 1-4 bytes short passed (found by tests/test_fuzz.py: a
    recording that rosbags refused; no names and a 4-7 character frame_id have that layout). Every cut is
    refused, and the whole message is what rosbags reads."""
    from rosbags.typesys import Stores, get_typestore

    from hsv_ros.ros.cdr import serialize  # exact bytes (rclpy's publishers send stray bytes behind the end)

    store = get_typestore(Stores.ROS2_JAZZY)
    padded = 0
    for frame in range(8):
        for names in ((), ('a',), ('a', 'bb')):
            for field in ('velocity', 'effort'):
                msg = joint_state(5, names, [1.0] * len(names))
                msg.header.frame_id = 'f' * frame
                setattr(msg, field, [2.0, 3.0, 4.0])
                data = serialize(msg)
                if field == 'effort':
                    padded += (len(data) - 3 * 8 - 4) % 8 == 0  # its length 8-aligned (from byte 4): padding after
                assert JointStateCodec().decode(data)[1:] == (names, (1.0,) * len(names))
                store.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
                for cut in range(1, 9):
                    with pytest.raises(ValueError, match='not a serialized JointState'):
                        JointStateCodec().decode(data[:-cut])
    assert padded, 'no layout with padding before the values: the test tried nothing'


@pytest.mark.parametrize('ns', [0, 1, 999_999_999, 1_000_000_000, 123_456_789_012])
def test_clock_bytes_are_a_clock_message(ns: int) -> None:
    assert deserialize_message(clock_bytes(ns), Clock) == clock(ns)


@pytest.mark.parametrize('names', [signals.STATE, signals.COMMAND, IIController.INTERNALS])
def test_encode_is_exact_cdr_that_strict_readers_accept(names: tuple[str, ...]) -> None:
    """No stray tail bytes, zeroed padding: byte-equal to the exact serialization; rosbags reads it."""
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__JointState

    from hsv_ros.ros.cdr import serialize

    codec = JointStateCodec(names)
    values = [float(i) + 0.5 for i in range(len(names))]
    data = codec.encode(123_456_789, values)
    assert data == serialize(joint_state(123_456_789, names, values))
    msg = cast(sensor_msgs__msg__JointState,
               get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(data, 'sensor_msgs/msg/JointState'))
    assert list(msg.name) == list(names) and list(msg.position) == values
