"""Spinning and contexts, done one way everywhere: :func:`spin_until`, :func:`private_context`
and :func:`quiet_after_shutdown`."""
from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.context import Context
from rclpy.task import Future

from hsv_ros.ros.domain import lease

SLICE = 0.01  #: s an executor spins at most before the condition is checked again


def spin_until(executor: Any, condition: Callable[[], bool] | None = None, timeout: float | None = None, *,
               until: Future | None = None, slice_s: float = SLICE, each: Callable[[], None] | None = None) -> bool:
    """Spin ``executor`` until ``condition()`` is true, or at most ``timeout`` s.

    - With ``until`` (a future) the executor waits on it in slices of ``slice_s``: a
      slice ends as soon as it completes, and no Python code runs between callbacks
      (what a lock-step run needs to be fast). Without ``condition``, ``until.done()``
      is the condition.
    - Without ``until`` the executor handles one callback (or waits ``slice_s``) before
      every check of ``condition``.
    - With ``executor`` ``None`` this process only sleeps in slices (a process that
      polls subscriptions nobody spins, in ``each``).

    rclpy 7.1.6's ``EventsExecutor.spin()`` and ``spin_until_future_complete()``
    without a timeout busy-wait holding the GIL and run no callback, so the executor
    always gets a finite timeout here.

    :param each: called before every check (e.g. to poll subscriptions).
    :return: whether the condition came true.
    :raises ExternalShutdownException: the context was shut down (SIGINT, SIGTERM).
    """
    if condition is None:
        if until is None:
            raise ValueError('spin_until needs a condition or a future')
        condition = until.done
    deadline = None if timeout is None else time.monotonic() + timeout
    while True:
        if each is not None:
            each()
        if condition():
            return True
        if deadline is not None and time.monotonic() >= deadline:
            return False
        if executor is None:
            time.sleep(slice_s)
        elif until is not None:
            executor.spin_until_future_complete(until, timeout_sec=slice_s)
        else:
            executor.spin_once(timeout_sec=slice_s)


@contextmanager
def private_context(domain_id: int | None = None) -> Iterator[Context]:
    """An initialized rclpy ``Context`` of its own on a leased domain, shut down on exit.

    :param domain_id: ROS domain (the user's choice); ``None``: ``ROS_DOMAIN_ID`` if exported,
        else a free one (:func:`hsv_ros.ros.domain.lease`). The lease is held until exit.
    :raises DomainError: the domain asked for is another run's.
    """
    with lease(domain_id) as held:
        context = Context()
        rclpy.init(args=[], context=context, domain_id=held.domain_id)  # not sys.argv: hsv -p x:=y is no remap
        try:
            yield context
        finally:
            rclpy.try_shutdown(context=context)


def quiet_after_shutdown(context: Context, callback: Callable[[], None]) -> Callable[[], None]:
    """``callback`` (a timer's) that ends quietly when a signal shut ``context`` down under it.

    SIGINT/SIGTERM make rclpy shut the context down at once, possibly while a timer
    callback runs: its next graph query or publish then raises ``RCLError`` (context
    invalid), which the executor would log as a FATAL exception of the node. That is a
    stop, not a crash; any error while the context is still valid is raised as before.
    """
    def guarded() -> None:
        try:
            callback()
        except RCLError:
            if context.ok():
                raise

    return guarded
