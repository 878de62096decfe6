"""Checked input, shared by the nodes: decode, validate, or reject with a throttled warning and count it.

A rejected sample never reaches the core; the node keeps going on its last good input.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, TypeVar

from hsv_ros.ros.messages import JointStateCodec

if TYPE_CHECKING:
    from rclpy.impl.rcutils_logger import RcutilsLogger

LOG_THROTTLE = 1.0  #: s between repeated warnings of one kind

T = TypeVar('T')


class InputChecks:
    """Mixin for an ``rclpy`` node: :attr:`rejected` counts what :meth:`_reject` refused."""

    rejected: int = 0

    if TYPE_CHECKING:  # provided by rclpy's Node, which the nodes also derive from
        def get_logger(self) -> RcutilsLogger: ...

    def _reject(self, why: str) -> None:
        self.rejected += 1
        self.get_logger().warning(f'{why}; ignored', throttle_duration_sec=LOG_THROTTLE)

    def _checked(self, codec: JointStateCodec, data: bytes, convert: Callable[..., T],
                 what: str) -> tuple[int, T] | None:
        """``(stamp_ns, convert(t, names, values))`` of a serialized sample, or ``None`` once rejected."""
        try:
            ns, names, values = codec.decode(data)
            return ns, convert(ns * 1e-9, names, values)
        except ValueError as exc:  # SignalError included
            self._reject(f'bad {what}: {exc}')
            return None


__all__ = ['LOG_THROTTLE', 'InputChecks']
