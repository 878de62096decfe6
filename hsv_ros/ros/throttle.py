"""Warnings of one kind at most once a :data:`LOG_THROTTLE`, decided before rclpy's logger is called.

rclpy 7.1's own ``throttle_duration_sec`` decides only after it has found its caller
(``inspect.getframeinfo`` on every call, which reads the caller's source): 306 us for a
warning it then suppresses (2000 calls, the 2-core VM, 2026-12-25). A node that drops a
flood's messages one by one spent its time there, 3000 drops a second at most
(tests/test_flood.py); deciding here first costs a dictionary look-up.
"""
from __future__ import annotations

import math
import time
from collections.abc import Hashable
from typing import Protocol

LOG_THROTTLE = 1.0  #: s between repeated warnings of one kind


class Logger(Protocol):
    """What is used of an rclpy logger."""

    def warning(self, message: str) -> bool: ...


class Throttled:
    """A logger's warnings, each kind (any hashable key) at most once a ``period`` (steady clock)."""

    def __init__(self, logger: Logger, period: float = LOG_THROTTLE) -> None:
        self._logger = logger
        self._period = period
        self._last: dict[Hashable, float] = {}

    def warning(self, kind: Hashable, message: str) -> None:
        """Log ``message`` unless a warning of ``kind`` was logged less than a period ago."""
        now = time.monotonic()
        if now - self._last.get(kind, -math.inf) < self._period:
            return
        self._last[kind] = now
        self._logger.warning(message)


__all__ = ['LOG_THROTTLE', 'Logger', 'Throttled']
