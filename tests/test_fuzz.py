"""Fuzzing: malformed CDR of every message type the suite reads, against every decoder and input check.

Seeded property-based generation (hypothesis, ``derandomize``: the same examples every run) of valid
messages of each type, then broken the ways a buggy or hostile node breaks them: truncated, bytes
flipped, a length field overwritten (2^31, 2^32 - 1, the message's length), random bytes behind a CDR
header, bytes appended, random bytes. Properties:

- every decoder and check either takes the bytes or refuses them with its own refusal (``ValueError``):
  nothing else escapes (no ``struct.error``, ``IndexError``, ``UnicodeDecodeError``, ``OverflowError``);
- what a check takes, rosbags reads, to the same values, up to the end the check says (a recording holds
  nothing a strict reader refuses);
- the real nodes' receiving callbacks (reference, controller, recorder) never raise on such bytes, and
  the recorder's file, read back by rosbags, holds only messages of their topics' types.
"""
from __future__ import annotations

import math
import re
import struct
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hsv_ros import signals

#: Seeded and bounded: the same examples in every run, a few seconds in all.
FUZZ = settings(derandomize=True, database=None, deadline=None, max_examples=150,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
KEY = b'k' * 32
TOPICS_READ = (signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND, signals.TOPIC_SETPOINT)

names = st.lists(st.text(min_size=0, max_size=12), max_size=8)
floats = st.floats(allow_nan=True, allow_infinity=True)


@st.composite
def joint_states(draw: Any) -> bytes:
    """A valid serialized JointState: any names, frame_id and values; sometimes one of the suite's, signed."""
    from hsv_ros.ros.auth import Authenticator
    from hsv_ros.ros.cdr import serialize
    from hsv_ros.ros.messages import JointStateCodec, joint_state

    if draw(st.booleans()):
        topic = draw(st.sampled_from(TOPICS_READ))
        wanted = signals.SIGNALS[topic]
        signer = Authenticator(KEY).signer(topic) if draw(st.booleans()) else None
        stamp = draw(st.integers(0, 10**12)) // 10_000_000 * 10_000_000
        return JointStateCodec(wanted, signer).encode(stamp, draw(st.lists(floats, min_size=len(wanted),
                                                                               max_size=len(wanted))))
    n = draw(names)
    msg = joint_state(draw(st.integers(0, 2**62)), n, draw(st.lists(floats, min_size=len(n), max_size=len(n))))
    msg.header.frame_id = draw(st.text(max_size=40))
    msg.velocity = draw(st.lists(floats, max_size=3))
    msg.effort = draw(st.lists(floats, max_size=3))
    return serialize(msg)


@st.composite
def others(draw: Any) -> tuple[Any, bytes]:
    """A valid serialized Clock, String (a ready word, a fault), ParameterEvent or DiagnosticArray."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue
    from std_msgs.msg import String

    from hsv_ros.ros.cdr import serialize
    from hsv_ros.ros.messages import clock_bytes

    text = st.text(max_size=30)
    kind = draw(st.sampled_from(['clock', 'string', 'event', 'diagnostics']))
    if kind == 'clock':
        from rosgraph_msgs.msg import Clock
        return Clock, clock_bytes(draw(st.integers(0, 2**40)))
    if kind == 'string':
        return String, serialize(String(data=draw(text)))
    stamp = Time(sec=draw(st.integers(0, 2**31 - 1)), nanosec=draw(st.integers(0, 999_999_999)))
    if kind == 'event':
        params = [Parameter(name=draw(text), value=ParameterValue(type=3, double_value=draw(floats)))
                  for _ in range(draw(st.integers(0, 3)))]
        return ParameterEvent, serialize(ParameterEvent(stamp=stamp, node=draw(text), changed_parameters=params))
    status = [DiagnosticStatus(level=b'\x01', name=draw(text), message=draw(text),
                               values=[KeyValue(key=draw(text), value=draw(text))])
              for _ in range(draw(st.integers(0, 2)))]
    msg = DiagnosticArray(status=status)
    msg.header.stamp = stamp
    return DiagnosticArray, serialize(msg)


@st.composite
def broken(draw: Any, valid: bytes) -> bytes:
    """``valid`` broken one of the ways a buggy or hostile publisher breaks a message."""
    data = bytearray(valid)
    how = draw(st.sampled_from(['truncate', 'flip', 'length', 'header', 'append', 'random', 'negative']))
    if how == 'truncate':
        return bytes(data[:draw(st.integers(0, max(0, len(data) - 1)))])
    if how == 'flip':
        for _ in range(draw(st.integers(1, 4))):
            data[draw(st.integers(0, len(data) - 1))] ^= draw(st.integers(1, 255))
        return bytes(data)
    if how == 'length':  # a length (or any 4-byte field) made huge, or the message's own length
        at = 4 + draw(st.integers(0, max(0, (len(data) - 8) // 4))) * 4
        value = draw(st.sampled_from([2**31, 2**32 - 1, len(data), 0]))
        data[at:at + 4] = struct.pack('<I', value)
        return bytes(data)
    if how == 'header':
        return b'\x00\x01\x00\x00' + draw(st.binary(max_size=200))
    if how == 'append':
        return bytes(data) + draw(st.binary(min_size=1, max_size=16))
    if how == 'negative':  # the stamp's seconds negative
        data[4:8] = struct.pack('<i', -draw(st.integers(1, 2**31)))
        return bytes(data)
    return draw(st.binary(max_size=300))


def malformed_joint_states() -> st.SearchStrategy[bytes]:
    return joint_states().flatmap(lambda valid: broken(valid))


def malformed_others() -> st.SearchStrategy[tuple[Any, bytes]]:
    return others().flatmap(lambda pair: broken(pair[1]).map(lambda data: (pair[0], data)))


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


STORE = _typestore()


def type_name(cls: Any) -> str:
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def refused_or_taken(check: Any, data: bytes) -> Any:
    """``check(data)``, or ``None`` when it refuses the bytes with its own refusal (``ValueError``)."""
    try:
        return check(data)
    except ValueError:
        return None


def takes(check: Any, data: bytes) -> bool:
    """``check`` takes ``data`` (else it refused them with its own refusal)."""
    try:
        check(data)
    except ValueError:
        return False
    return True


# -- the decoders and checks ----------------------------------------------------------------


@FUZZ
@given(malformed_joint_states())
def test_joint_state_decoders_refuse_or_read_what_rosbags_reads(data: bytes) -> None:
    from hsv_ros.ros.auth import Authenticator
    from hsv_ros.ros.inputs import Input
    from hsv_ros.ros.messages import JointStateCodec
    from hsv_ros.ros.wire import checker

    cold = JointStateCodec()
    warm = JointStateCodec()  # the fast path: a suite layout read just before
    warm.decode(JointStateCodec(signals.STATE).encode(0, [0.0] * len(signals.STATE)))
    results = [refused_or_taken(codec.decode, data) for codec in (cold, warm)]
    assert results[0] == results[1] or all(isinstance(r, tuple) and _same(r, results[0]) for r in results)
    refused_or_taken(checker('sensor_msgs/msg/JointState'), data)
    for topic in TOPICS_READ:
        assert Authenticator(KEY).check(topic, data) in (None, 'unauthenticated', 'bad code')
    decoded = results[0]
    if decoded is None:
        return
    stamp, msg_names, values = decoded
    # what the check took, rosbags reads (to its end: a publisher's stray bytes after it are not the message's)
    msg = STORE.deserialize_cdr(data[:cold.end], 'sensor_msgs/msg/JointState')
    assert stamp == msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    assert list(msg_names) == list(msg.name) and _same_floats(values, msg.position)
    for convert in (signals.state_from, signals.reference_from, signals.command_from):
        refused_or_taken(lambda _d: convert(stamp * 1e-9, msg_names, values), data)
    refused_or_taken(lambda _d: signals.setpoint_from(msg_names, values), data)
    Input(signals.TOPIC_STATE, 'state', signals.state_from, 10_000_000).classify(stamp)


@FUZZ
@given(malformed_others())
def test_the_other_types_checks_refuse_or_read_what_rosbags_reads(pair: tuple[Any, bytes]) -> None:
    from rcl_interfaces.msg import ParameterEvent
    from std_msgs.msg import String

    from hsv_ros.ros import auth, graph, parameter_changes
    from hsv_ros.ros.messages import clock_ns
    from hsv_ros.ros.wire import check_cdr, checker, read

    cls, data = pair
    taken = takes(checker(type_name(cls)), data)  # a Clock's also needs a ROS time
    walked = takes(lambda d: check_cdr(cls, d), data)
    assert walked or not taken
    if type_name(cls) == 'rosgraph_msgs/msg/Clock':
        ns = refused_or_taken(clock_ns, data)
        assert ns is None or ns >= 0
    msg = refused_or_taken(lambda d: read(cls, d), data)
    if msg is None:
        return
    assert walked
    STORE.deserialize_cdr(data[:check_cdr(cls, data)], type_name(cls))  # what the check took, rosbags reads
    if cls is String:
        refused_or_taken(lambda _d: graph.announced(auth.strip_code(msg.data)), data)
        assert auth.Authenticator(KEY).open_text('/hsv/recorder/ready', msg.data)[1] in (None, 'unauthenticated',
                                                                                          'bad code')
    if cls is ParameterEvent:
        parameter_changes.from_message(msg)
        assert parameter_changes.check(msg, auth.Authenticator(KEY).signer('/hsv/parameter_changes')) in (
            None, 'unauthenticated', 'bad code')


@pytest.mark.parametrize('data', [
    b'', b'\x00', b'\x00\x01\x00\x00', b'\x01\x01\x00\x00' + bytes(20),
    b'\x00\x01\x00\x00' + bytes(8) + struct.pack('<I', 2**31) + bytes(40),  # frame_id of 2^31 characters
    b'\x00\x01\x00\x00' + bytes(8) + struct.pack('<I', 2) + b'\xff\x00\x00\x00' + bytes(12),  # not UTF-8
], ids=['empty', 'one-byte', 'header-only', 'bad-header', 'length-2^31', 'not-utf8'])
def test_the_issues_bytes_are_refused_by_every_check(data: bytes) -> None:
    from hsv_ros.ros.messages import JointStateCodec
    from hsv_ros.ros.wire import checker

    for check in (JointStateCodec().decode, checker('std_msgs/msg/String'),
                  checker('rcl_interfaces/msg/ParameterEvent'), checker('diagnostic_msgs/msg/DiagnosticArray')):
        with pytest.raises(ValueError):
            check(data)


def test_a_negative_clock_is_no_ros_time() -> None:
    from hsv_ros.ros.messages import clock_bytes, clock_ns

    with pytest.raises(ValueError, match='not a ROS time'):
        clock_ns(b'\x00\x01\x00\x00' + struct.pack('<iI', -5, 0))
    for data in (b'', b'\x00\x01\x00\x00', b'\x01\x01\x00\x00' + bytes(8)):
        with pytest.raises(ValueError, match='not a serialized Clock'):
            clock_ns(data)
    assert clock_ns(clock_bytes(5)) == 5


# -- the nodes' receiving callbacks -------------------------------------------------------------

SUITE_GID = '00' * 16  #: the publisher the recorder is told the fuzz's bytes come from, one of the suite's


@pytest.mark.ros
@FUZZ
@given(st.lists(st.one_of(malformed_joint_states().map(lambda d: (None, d)), malformed_others()),
                min_size=1, max_size=8))
def test_the_nodes_callbacks_never_raise_and_the_recorder_keeps_only_messages_of_their_type(
        fuzz_nodes: dict[str, Any], batch: list[tuple[Any, bytes]]) -> None:
    from hsv_ros.ros.topics import TOPICS

    reference, controller, recorder = fuzz_nodes['reference'], fuzz_nodes['controller'], fuzz_nodes['recorder']
    for _cls, data in batch:
        reference._on_state(data)
        reference._on_setpoint(data)
        controller._on_state(data)
        controller._on_reference(data)
        for topic in TOPICS:
            recorder._receive(topic, data, SUITE_GID)
    assert not reference.finished.done() or reference.abort_reason  # a conflict stops a node: that is a refusal


@pytest.fixture
def fuzz_nodes(ros_context: Any, tmp_path: Any) -> Any:
    """A reference, a controller and a recorder on a private context (not spun: their callbacks are called)."""
    from rclpy.parameter import Parameter

    from hsv_controller_node.node import ControllerNode
    from hsv_recorder_node.node import RecorderNode
    from hsv_reference_node.node import ReferenceNode
    from hsv_ros.ros.bag import BagReader
    from hsv_ros.ros.topics import TOPICS

    path = tmp_path / 'fuzz.mcap'
    nodes: dict[str, Any] = {
        'reference': ReferenceNode(context=ros_context), 'controller': ControllerNode(context=ros_context),
        'recorder': RecorderNode(context=ros_context, parameter_overrides=[
            Parameter('output', value=str(path)), Parameter('parameter_wait', value=0.0)])}
    for topic in TOPICS:  # the fuzz's bytes come as from the suite's publishers: what the recorder checks then
        nodes['recorder']._senders[topic][SUITE_GID] = True
    try:
        yield nodes
    finally:
        for node in nodes.values():
            node.destroy_node()
    recorded = 0
    with BagReader(path) as bag:
        for msg in bag.messages():
            STORE.deserialize_cdr(msg.data, TOPICS[msg.topic].type_name)
            recorded += 1
        refused = sum(n for line in bag.metadata['hsv_recording'].values() for n in _counts(line))
    assert refused > 0, 'the fuzz recorded everything: it broke nothing'
    assert recorded > 0, 'the fuzz recorded nothing: every example was refused'


def _counts(line: str) -> list[int]:
    """The counts of messages not recorded in a line of ``hsv_recording`` (``, N <reason> (not recorded; ...)``)."""
    return [int(n) for n in re.findall(r'(?:^|, )(\d+) [a-z ]+ \(not recorded', line)]


def _same_floats(a: Any, b: Any) -> bool:
    return len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b))


def _same(a: Any, b: Any) -> bool:
    return isinstance(b, tuple) and a[0] == b[0] and a[1] == b[1] and _same_floats(a[2], b[2])
