"""JointState and Clock conversion: stamps are exact integer nanoseconds."""
from __future__ import annotations

import importlib
import struct
from collections.abc import Sequence

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from hsv_ros.ros.auth import CODE_AT, CODE_END, FRAME_ID_LENGTH, PAYLOAD_AT, PREFIX, Signer


def message_class(type_name: str) -> type:
    """The Python class of ``pkg/msg/Type``.

    :raises ValueError: a name not of that form, or a type that is not installed.
    """
    pkg, _, name = type_name.partition('/msg/')
    try:
        if not pkg or not name:
            raise ImportError
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError):
        raise ValueError(f'message type {type_name} is not installed') from None


def seconds_to_ns(t: float) -> int:
    """Simulation time in seconds to integer nanoseconds (``k * T`` rounds exactly)."""
    return round(t * 1e9)


def stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(t: Time) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


def stamp_seconds(t: Time) -> float:
    """A stamp as seconds, the way the core's ``t`` values are (``ns * 1e-9``)."""
    return stamp_ns(t) * 1e-9


def joint_state(ns: int, names: Sequence[str], values: Sequence[float]) -> JointState:
    """A JointState carrying named signal values in ``position``."""
    msg = JointState()
    msg.header.stamp = stamp(ns)
    msg.name = list(names)
    msg.position = [float(v) for v in values]
    return msg


def clock(ns: int) -> Clock:
    return Clock(clock=stamp(ns))


class JointStateCodec:
    """``sensor_msgs/JointState`` straight to and from CDR bytes, without Python message objects.

    Converting a JointState to or from its Python object costs rclpy 10-20 us each way,
    and a lock-step period moves about ten of them; raw subscriptions and
    ``publish(bytes)`` with this codec cost about 1 us a message. Layout (XCDR1, as rmw_fastrtps writes it): a 4-byte
    encapsulation header, then ``stamp`` (int32, uint32), ``frame_id`` (string), ``name``
    (sequence of strings), ``position``, ``velocity``, ``effort`` (sequences of float64);
    alignment counts from the end of the header. :meth:`encode` patches a template made
    by rclpy itself (trimmed to its exact length, padding zeroed: :mod:`hsv_ros.ros.cdr`),
    so only the stamp, the positions and the frame_id's code are ever written here.

    :param names: signal names of the messages :meth:`encode` makes.
    :param signer: makes the code each message carries in ``header.frame_id`` (an
        authenticated run, :mod:`hsv_ros.ros.auth`); ``None``: an empty frame_id.
    """

    def __init__(self, names: Sequence[str] = (), signer: Signer | None = None) -> None:
        from hsv_ros.ros.cdr import serialize

        self.names = tuple(names)
        self.signer = signer
        template = joint_state(0, self.names, [0.0] * len(self.names))
        if signer is not None:  # the code's prefix once; encode writes its digits
            template.header.frame_id = (PREFIX + b'0' * (FRAME_ID_LENGTH - len(PREFIX))).decode()
        self._template = bytearray(serialize(template))
        self._view = memoryview(self._template)
        self._key = b''  # name bytes of the last decoded layout
        self._key_frame = -1  # its frame_id length (with the NUL)
        self._key_at = 0  # where its names begin
        self._key_names: tuple[str, ...] = ()
        self._key_values = _NO_VALUES
        self._key_offset = 0
        self._key_length = -1  # its whole length (empty velocity and effort)
        self.end = 0  #: where the message last decoded ends in its bytes
        self.decode(bytes(self._template))
        self._values = self._key_values
        self._offset = self._key_offset

    def encode(self, ns: int, values: Sequence[float]) -> bytes:
        """CDR bytes of a JointState stamped ``ns`` with ``position = values`` (one per name).

        With a ``signer`` the frame_id carries the message's code (:mod:`hsv_ros.ros.auth`).
        """
        buf = self._template
        _STAMP.pack_into(buf, 4, *divmod(ns, 1_000_000_000))
        self._values.pack_into(buf, self._offset, *values)
        if self.signer is not None:
            view = self._view
            buf[CODE_AT:CODE_END] = self.signer.hex_code(view[4:12], view[PAYLOAD_AT:])
            # What decode would give for these bytes (the positions as the doubles they were packed to), for the
            # other nodes of the process (none: nothing kept).
            return self.signer.signed(bytes(buf), (ns, self.names, tuple(map(float, values)))
                                      if self.signer.shared else None)
        return bytes(buf)

    def decode(self, data: bytes) -> tuple[int, tuple[str, ...], tuple[float, ...]]:
        """``(stamp_ns, names, positions)`` of serialized JointState bytes (whatever their frame_id).

        The whole message is checked, as strict CDR readers (rosbags) read it: the header, every
        length within the data, every string NUL-terminated UTF-8, ``velocity`` and ``effort``
        read too. Bytes after its end are not the message's (:attr:`end` says where it ends): a
        message object published by rclpy arrives with the stray bytes of rmw_fastrtps's size
        estimate behind it (40 for a setpoint with a velocity, measured), which rosbags refuses.

        :raises ValueError: bytes that are not a serialized JointState.
        """
        try:
            if data[1] == 1 and data[0] == 0 and len(data) == self._key_length \
                    and _U32.unpack_from(data, _NAMES_AT)[0] == self._key_frame \
                    and data.startswith(self._key, self._key_at) and data.endswith(_NO_VELOCITY_NOR_EFFORT) \
                    and _U32.unpack_from(data, self._key_at + len(self._key))[0] == len(self._key_names):
                if self._key_frame > 1:  # the frame_id (an authenticated run's code): text, NUL-terminated
                    end = _FRAME_AT + self._key_frame - 1
                    if data[end]:
                        raise ValueError('not a serialized JointState: frame_id not NUL-terminated')
                    data[_FRAME_AT:end].decode()
                sec, nanosec = _STAMP.unpack_from(data, 4)
                self.end = self._key_length
                return (sec * 1_000_000_000 + nanosec, self._key_names,
                        self._key_values.unpack_from(data, self._key_offset))
            return self._parse(data)
        except (struct.error, IndexError, UnicodeDecodeError) as exc:
            raise ValueError(f'not a serialized JointState: {exc}') from None

    def _parse(self, data: bytes) -> tuple[int, tuple[str, ...], tuple[float, ...]]:
        if len(data) < _NAMES_AT or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError('not a serialized JointState: bad CDR header')
        little = data[1] == 1
        order = '<' if little else '>'
        u32 = struct.Struct(order + 'I')
        sec, nanosec = struct.unpack_from(order + 'iI', data, 4)

        def count(offset: int, size: int) -> tuple[int, int]:
            offset = _align(offset, 4)
            n = u32.unpack_from(data, offset)[0]
            if offset + 4 + n * size > len(data):
                raise ValueError(f'not a serialized JointState: length {n} beyond the data')
            return n, offset + 4

        def text(offset: int) -> tuple[str, int]:
            length, offset = count(offset, 1)
            if length < 1 or data[offset + length - 1]:
                raise ValueError('not a serialized JointState: a string not NUL-terminated')
            return data[offset:offset + length - 1].decode(), offset + length

        _frame_id, offset = text(_NAMES_AT)
        frame = offset - _FRAME_AT
        names_at = _align(offset, 4)
        n_names, offset = count(offset, 4)
        names = []
        for _ in range(n_names):
            name, offset = text(offset)
            names.append(name)
        key_end = _align(offset, 4)
        n_values, offset = count(offset, 8)
        if n_values:  # no alignment before an empty sequence's (no) elements
            offset = _align(offset, 8)
        values = struct.Struct(f'{order}{n_values}d')
        positions = values.unpack_from(data, offset)
        end = offset + values.size
        for _ in ('velocity', 'effort'):
            n, end = count(end, 8)
            if n:  # the length was checked before the padding to 8 bytes: the elements after it must be there too
                end = _align(end, 8) + 8 * n
                if end > len(data):
                    raise ValueError(f'not a serialized JointState: {n} values beyond the data')
        self.end = end
        result = sec * 1_000_000_000 + nanosec, tuple(names), positions
        if little and n_values == n_names and end == offset + values.size + 8 and len(data) == end:
            self._key, self._key_names = data[names_at:key_end], result[1]
            self._key_frame, self._key_at = frame, names_at
            self._key_values, self._key_offset, self._key_length = values, offset, end
        return result


def clock_ns(data: bytes) -> int:
    """The time a serialized ``rosgraph_msgs/Clock`` says, in ns: a ROS time (not negative, ``nanosec`` below 1e9).

    :raises ValueError: bytes that are not one (a header and 8 bytes; any after them are not its), or a time ROS has not
        (rclpy's ``Time`` refuses a negative one).
    """
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError(f'not a serialized Clock ({len(data)} bytes)' if data[:1] == b'\0' and len(data) > 1
                         else 'not a serialized Clock: bad CDR header')
    sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    if sec < 0 or nanosec >= 1_000_000_000:
        raise ValueError(f'not a ROS time: sec {sec}, nanosec {nanosec}')
    return sec * 1_000_000_000 + nanosec


def clock_bytes(ns: int) -> bytes:
    """CDR bytes of a ``rosgraph_msgs/Clock`` at ``ns`` (little-endian, as :class:`JointStateCodec`)."""
    return _CLOCK_HEADER + _STAMP.pack(*divmod(ns, 1_000_000_000))


_STAMP = struct.Struct('<iI')
_NO_VALUES = struct.Struct('<')  #: before the first decode (never used: no layout matches yet)
_NO_VELOCITY_NOR_EFFORT = bytes(8)  #: the end of a suite JointState: two empty sequences
_U32 = struct.Struct('<I')
_NAMES_AT = 12  #: offset of ``frame_id`` (its length): after the header (4) and the stamp (8)
_FRAME_AT = _NAMES_AT + 4  #: its first character
_CLOCK_HEADER = b'\x00\x01\x00\x00'


def _align(offset: int, size: int) -> int:
    """``offset`` rounded up to a multiple of ``size`` counted from the end of the 4-byte header."""
    return 4 + (offset - 4 + size - 1) // size * size
