"""Exact CDR bytes of a ROS message.

rmw_fastrtps 8.4 (the Jazzy wheels) reports its size *estimate* as the length of
``rclpy.serialization.serialize_message`` output, so the bytes end in stray heap
bytes (8 for a JointState, measured) and the alignment padding is left
uninitialised. Strict readers (rosbags) reject the former; the latter makes equal
runs give different files. :func:`serialize` trims and zeroes both.
"""
from __future__ import annotations

from typing import Any

from rclpy.serialization import serialize_message
from rosidl_parser.definition import AbstractNestedType, AbstractString, Array, BasicType, NamespacedType

_PRIMITIVE_SIZE = {'boolean': 1, 'octet': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2, 'uint16': 2,
                   'int32': 4, 'uint32': 4, 'float': 4, 'int64': 8, 'uint64': 8, 'double': 8}


class _Layout:
    """Walks a message's classic-CDR layout (alignment from the start of the payload), noting padding."""

    def __init__(self) -> None:
        self.offset = 0
        self.padding: list[tuple[int, int]] = []

    def align(self, size: int) -> None:
        gap = -self.offset % size
        if gap:
            self.padding.append((self.offset, self.offset + gap))
            self.offset += gap

    def primitive(self, size: int, count: int = 1) -> None:
        self.align(size)
        self.offset += size * count

    def field(self, kind: Any, value: Any) -> None:
        if isinstance(kind, BasicType):
            self.primitive(_PRIMITIVE_SIZE[kind.typename])
        elif isinstance(kind, AbstractString):
            self.primitive(4)
            self.offset += len(value.encode()) + 1
        elif isinstance(kind, NamespacedType):
            self.message(value)
        elif isinstance(kind, AbstractNestedType):
            if not isinstance(kind, Array):
                self.primitive(4)
            if isinstance(kind.value_type, BasicType):
                if len(value):
                    self.primitive(_PRIMITIVE_SIZE[kind.value_type.typename], len(value))
            else:
                for item in value:
                    self.field(kind.value_type, item)
        else:
            raise TypeError(f'cannot lay out a CDR field of type {kind!r}')

    def message(self, msg: Any) -> None:
        fields = msg.get_fields_and_field_types()
        if not fields:  # an empty structure is sent as one uint8
            self.offset += 1
        for name, kind in zip(fields, msg.SLOT_TYPES):
            self.field(kind, getattr(msg, name))


def serialize(msg: Any) -> bytes:
    """The CDR bytes of a message, exactly as long as the message and with zeroed padding."""
    layout = _Layout()
    layout.message(msg)
    data = bytearray(serialize_message(msg)[:4 + layout.offset])
    for start, end in layout.padding:
        data[4 + start:4 + end] = bytes(end - start)
    return bytes(data)
