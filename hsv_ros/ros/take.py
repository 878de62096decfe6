"""A subscription whose messages are taken with the GID of the writer that sent each one.

rclpy 7.1.6 (Jazzy) hands a callback the bytes and at most a ``MessageInfo`` without the
publisher's GID (:mod:`hsv_ros.ros.graph`; ``publisher_gid`` came with ros2/rclpy#1466, not in
the Jazzy wheels). The layer below has it: ``rcl_take_serialized_message`` fills an
``rmw_message_info_t`` whose ``publisher_gid`` is the writer's endpoint GID, the same 16 bytes
``get_publishers_info_by_topic`` gives as ``endpoint_gid``. :class:`GidSubscription` makes an
rclpy subscription the node's executor does not know (rclpy's own handle class, never added to the
node's list, so no executor takes from it) and takes from it with ctypes, on the caller's
thread: a timer callback, never a DDS listener thread.

The layouts, from the Jazzy headers the wheels ship (``include/rmw/rmw/types.h``,
``include/rcutils/rcutils/types/uint8_array.h``, ``include/rcl/rcl/subscription.h``):

- ``rmw_gid_t``: ``const char * implementation_identifier; uint8_t data[RMW_GID_STORAGE_SIZE = 16]``;
- ``rmw_message_info_t``: ``int64 source_timestamp, received_timestamp; uint64
  publication_sequence_number, reception_sequence_number; rmw_gid_t publisher_gid; bool
  from_intra_process``;
- ``rcl_serialized_message_t`` = ``rcutils_uint8_array_t``: ``uint8_t * buffer; size_t
  buffer_length, buffer_capacity; rcutils_allocator_t allocator`` (four function pointers and a
  state pointer);
- ``rcl_ret_t rcl_take_serialized_message(const rcl_subscription_t *, rcl_serialized_message_t *,
  rmw_message_info_t *, rmw_subscription_allocation_t *)``: ``RCL_RET_OK`` (0), or
  ``RCL_RET_SUBSCRIPTION_TAKE_FAILED`` (401) when nothing is there.
"""
from __future__ import annotations

import ctypes
import struct
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

GID_BYTES = 16  #: RMW_GID_STORAGE_SIZE (Jazzy)
RCL_RET_OK = 0
RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401
INITIAL_CAPACITY = 4096  #: bytes the buffer starts with (rmw grows it for a bigger message)


class _Gid(ctypes.Structure):
    _fields_ = [('implementation_identifier', ctypes.c_char_p), ('data', ctypes.c_uint8 * GID_BYTES)]


class _MessageInfo(ctypes.Structure):
    _fields_ = [('source_timestamp', ctypes.c_int64), ('received_timestamp', ctypes.c_int64),
                ('publication_sequence_number', ctypes.c_uint64), ('reception_sequence_number', ctypes.c_uint64),
                ('publisher_gid', _Gid), ('from_intra_process', ctypes.c_bool)]


class _Allocator(ctypes.Structure):
    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p), ('reallocate', ctypes.c_void_p),
                ('zero_allocate', ctypes.c_void_p), ('state', ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):
    _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


def _libraries() -> tuple[Any, Any]:
    """librcl and librcutils as rclpy loaded them (by soname: the same copies)."""
    rcl, rcutils = ctypes.CDLL('librcl.so'), ctypes.CDLL('librcutils.so')
    rcl.rcl_take_serialized_message.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Uint8Array),
                                                ctypes.POINTER(_MessageInfo), ctypes.c_void_p]
    rcl.rcl_take_serialized_message.restype = ctypes.c_int
    rcutils.rcutils_get_default_allocator.argtypes = []
    rcutils.rcutils_get_default_allocator.restype = _Allocator
    rcutils.rcutils_uint8_array_init.argtypes = [ctypes.POINTER(_Uint8Array), ctypes.c_size_t,
                                                 ctypes.POINTER(_Allocator)]
    rcutils.rcutils_uint8_array_init.restype = ctypes.c_int
    rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(_Uint8Array)]
    rcutils.rcutils_uint8_array_fini.restype = ctypes.c_int
    return rcl, rcutils


_RCL, _RCUTILS = _libraries()
_TAKE = _RCL.rcl_take_serialized_message
#: The start of an ``rcutils_uint8_array_t``: ``buffer`` (a pointer) and ``buffer_length`` (a ``size_t``).
_BUFFER = struct.Struct('PN')
_GID_AT = _MessageInfo.publisher_gid.offset + _Gid.data.offset  #: the GID's bytes in an ``rmw_message_info_t``
_RECEIVED = struct.Struct('q')  #: ``received_timestamp``, at its offset
_RECEIVED_AT = _MessageInfo.received_timestamp.offset


class GidSubscription:
    """A raw subscription of ``node`` to ``topic`` that no executor takes from; :meth:`take` gives each
    message with its writer's GID.

    :param msg_type: the topic's message class (its type support).
    :ivar topic_name: the topic, as :func:`hsv_ros.ros.graph.suite_matches` asks a subscription.
    """

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile) -> None:
        check_is_valid_msg_type(msg_type)  # imports its type support, as Node.create_subscription does
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())
        self.topic_name = topic
        self._message = _Uint8Array()
        allocator = _RCUTILS.rcutils_get_default_allocator()
        if _RCUTILS.rcutils_uint8_array_init(ctypes.byref(self._message), INITIAL_CAPACITY,
                                             ctypes.byref(allocator)) != RCL_RET_OK:
            raise MemoryError(f'{topic}: cannot allocate a {INITIAL_CAPACITY}-byte buffer')
        self._info = _MessageInfo()
        # A take reads the buffer's address and length and the info's fields through views of the structures'
        # bytes, and copies the message out of a view of the buffer (made again when rmw moves it to grow it):
        # 5.5 us a take in a loop against 7-9 us through ctypes' objects; rcl's own call is 4 us of it.
        self._arguments = (self.handle.pointer, ctypes.byref(self._message), ctypes.byref(self._info), None)
        self._array = memoryview(self._message).cast('B')
        self._info_bytes = memoryview(self._info).cast('B')
        self._buffer_at = 0
        self._buffer = memoryview(b'')
        self._destroyed = False

    def get_publisher_count(self) -> int:
        """Publishers the subscription has matched."""
        with self.handle:
            return int(self.handle.get_publisher_count())

    def take(self) -> tuple[int, bytes, str] | None:
        """The next message as its receive time (ns, the middleware's clock), its serialized bytes and its
        writer's GID (hex), or ``None`` when none is there.

        :raises RuntimeError: rcl refused the take (its return code).
        """
        if self._destroyed:
            return None
        with self.handle:
            ret = _TAKE(*self._arguments)
        if ret == RCL_RET_SUBSCRIPTION_TAKE_FAILED:
            return None
        if ret != RCL_RET_OK:
            raise RuntimeError(f'{self.topic_name}: rcl_take_serialized_message returned {ret}')
        at, length = _BUFFER.unpack_from(self._array)
        if at != self._buffer_at or length > len(self._buffer):
            self._buffer = memoryview((ctypes.c_char * self._message.buffer_capacity).from_address(at)).cast('B')
            self._buffer_at = at
        info = self._info_bytes
        return (_RECEIVED.unpack_from(info, _RECEIVED_AT)[0], bytes(self._buffer[:length]),
                info[_GID_AT:_GID_AT + GID_BYTES].hex())

    def destroy(self) -> None:
        """Free the buffer and the subscription (idempotent)."""
        if self._destroyed:
            return
        self._destroyed = True
        _RCUTILS.rcutils_uint8_array_fini(ctypes.byref(self._message))
        self.handle.destroy_when_not_in_use()


__all__ = ['GID_BYTES', 'GidSubscription']
