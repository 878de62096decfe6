"""Received bytes checked against their topic's type before anything counts, keeps or forwards them.

Every receiver of the suite takes its messages as the bytes DDS delivered (raw
subscriptions, a recording's messages): the nodes, the recorder, the collector of
``hsv sil``, ``hsv replay`` and the Foxglove bridge. Anybody on the domain may publish
anything on a topic (random bytes behind a CDR header, a truncated message, a length of
2^31, a negative ``/clock``), so each checks the bytes first and drops what is not a
message of the topic's type, as strict CDR readers (rosbags) read it:

- a JointState: :meth:`hsv_ros.ros.messages.JointStateCodec.decode` (every field);
- a ``rosgraph_msgs/Clock``: :func:`hsv_ros.ros.messages.clock_ns`, a ROS time too (not negative);
- any other type (``std_msgs/String``, ``rcl_interfaces/ParameterEvent``,
  ``diagnostic_msgs/DiagnosticArray``): :func:`check_cdr`, a walk of its classic-CDR layout
  from the type's own definition (rosidl's ``SLOT_TYPES``): the header, every primitive
  and length within the data, every string NUL-terminated UTF-8 within its bound, every
  bounded sequence within its bound.

Bytes after a message's end are not its: rmw_fastrtps 8.4 sends its size estimate, so a
message object published by rclpy arrives with stray bytes behind it (40 for a small
JointState, measured), which strict readers refuse; a check says where the message ends,
and the recorder and the bridge keep only that much. A check raises :class:`ValueError`
with what is wrong; :func:`checker` gives the check of a type,
:func:`read` the message object of checked bytes (what a receiver that needs one takes instead of
rclpy's own deserialization, which drops bad bytes silently, uncounted, and prints rcutils' error state).
"""
from __future__ import annotations

import importlib
import struct
from collections.abc import Callable
from typing import Any

from rclpy.serialization import deserialize_message
from rosidl_parser.definition import (
    AbstractNestedType,
    AbstractString,
    AbstractWString,
    Array,
    BasicType,
    BoundedSequence,
    BoundedString,
    NamespacedType,
)

from hsv_ros.ros.messages import JointStateCodec, clock_ns, message_class
from hsv_ros.ros.topics import CLOCK_TYPE, JOINT_STATE

_FORMATS = {'boolean': '?', 'octet': 'B', 'char': 'B', 'int8': 'b', 'uint8': 'B', 'int16': 'h', 'uint16': 'H',
            'int32': 'i', 'uint32': 'I', 'float': 'f', 'int64': 'q', 'uint64': 'Q', 'double': 'd'}


class _Walk:
    """Reads a message's classic-CDR layout, alignment counted from the end of the 4-byte header."""

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError('bad CDR header')
        self.data = data
        self.order = '<' if data[1] == 1 else '>'
        self.pos = 4

    def _take(self, size: int, count: int = 1) -> int:
        """Offset of ``count`` aligned items of ``size`` bytes, moved past them."""
        self.pos = 4 + (self.pos - 4 + size - 1) // size * size
        at, self.pos = self.pos, self.pos + size * count
        if self.pos > len(self.data):
            raise ValueError(f'truncated at byte {at} ({len(self.data)} bytes)')
        return at

    def _count(self, item_size: int, bound: int | None) -> int:
        n = struct.unpack_from(self.order + 'I', self.data, self._take(4))[0]
        if n * item_size > len(self.data) - self.pos:
            raise ValueError(f'a length of {n} beyond the data at byte {self.pos - 4}')
        if bound is not None and n > bound:
            raise ValueError(f'a length of {n} over its bound {bound}')
        return n

    def field(self, kind: Any) -> None:
        if isinstance(kind, BasicType):
            at = self._take(struct.calcsize(_FORMATS[kind.typename]))
            if kind.typename == 'boolean' and self.data[at] > 1:
                raise ValueError(f'a boolean of {self.data[at]} at byte {at}')
        elif isinstance(kind, AbstractWString):
            raise ValueError('wide strings are not read here')
        elif isinstance(kind, AbstractString):
            n = self._count(1, None)
            at = self._take(1, n)
            if n < 1 or self.data[at + n - 1]:
                raise ValueError(f'a string not NUL-terminated at byte {at}')
            if isinstance(kind, BoundedString) and n - 1 > kind.maximum_size:
                raise ValueError(f'a string of {n - 1} characters over its bound {kind.maximum_size}')
            self.data[at:at + n - 1].decode()
        elif isinstance(kind, NamespacedType):
            self.message(_class_of(kind))
        elif isinstance(kind, AbstractNestedType):
            item = kind.value_type
            if isinstance(kind, Array):
                n = kind.size
            else:
                size = struct.calcsize(_FORMATS[item.typename]) if isinstance(item, BasicType) else 1
                n = self._count(size, kind.maximum_size if isinstance(kind, BoundedSequence) else None)
            for _ in range(n):
                self.field(item)
        else:
            raise ValueError(f'a field of type {kind!r} is not read here')

    def message(self, cls: Any) -> None:
        if not cls.SLOT_TYPES:  # an empty structure is sent as one uint8
            self._take(1)
        for kind in cls.SLOT_TYPES:
            self.field(kind)


def _class_of(kind: NamespacedType) -> Any:
    return getattr(importlib.import_module('.'.join(kind.namespaces)), kind.name)


def check_cdr(cls: Any, data: bytes) -> int:
    """Check that ``data`` is a serialized ``cls`` (a ROS message class); where it ends in ``data``.

    :raises ValueError: what is wrong, and where.
    """
    try:
        walk = _Walk(data)
        walk.message(cls)
        return walk.pos
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f'not a serialized {cls.__name__}: {exc}') from None
    except ValueError as exc:
        raise ValueError(f'not a serialized {cls.__name__}: {exc}') from None


def read(cls: Any, data: bytes) -> Any:
    """The ``cls`` message of serialized ``data``, once :func:`check_cdr` found it one.

    :raises ValueError: bytes that are not one.
    """
    check_cdr(cls, data)
    try:
        return deserialize_message(data, cls)
    except Exception as exc:  # Fast CDR's exceptions reach Python as several types
        raise ValueError(f'not a serialized {cls.__name__} ({type(exc).__name__})') from None


def checker(type_name: str) -> Callable[[bytes], int]:
    """The check of messages of ``type_name`` (``pkg/msg/Type``): where the message ends in the bytes, or
    :class:`ValueError` for bytes that are not one (one codec per call for a JointState: it remembers the
    last layout it read)."""
    if type_name == JOINT_STATE:
        codec = JointStateCodec()

        def joint_state(data: bytes) -> int:
            codec.decode(data)
            return codec.end
        return joint_state
    if type_name == CLOCK_TYPE:
        def clock(data: bytes) -> int:
            clock_ns(data)
            return _CLOCK_LENGTH
        return clock
    cls = message_class(type_name)
    return lambda data: check_cdr(cls, data)


_CLOCK_LENGTH = 12  #: a Clock's header and stamp


__all__ = ['check_cdr', 'checker', 'read']
