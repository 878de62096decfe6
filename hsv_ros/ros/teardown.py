"""A deadline on a node process's teardown: past it the process ends with the exit code it already has.

A node's work is done when its spin ends (the recorder's file finished, the plant's outcome
written); what is left is the middleware's teardown: rclpy destroys the node, and with the
last node of the process rmw_fastrtps deletes the DDS participant. Once in 2700 stressed
test executions (``bench/stress.py``, 2026-12-25) that deletion did not return within 15 s:
the stack (bench/results/stress-2026-12-25-0705-vm-run35.log) is in rclpy's
``Node.destroy_node`` at ``destroy_when_not_in_use``, a C++ call that holds the GIL, so no
Python thread can end it. :func:`arm` sets two deadlines that need no GIL:

- at ``after`` s, Python's :mod:`faulthandler` (a C thread) writes every thread's stack to
  stderr, or to a file in :data:`DUMPS` when that folder is given, headed ``Timeout (...)!``;
- :data:`GRACE` s later a POSIX timer (``timer_create`` with ``SIGEV_THREAD``, its thread
  function ``_exit`` itself) ends the process with ``code``: the exit code the node's work
  earned, not a failure of its own. Output buffered in Python is flushed before arming.

A teardown that finishes in time exits as usual and the timer dies with the process.
"""
from __future__ import annotations

import ctypes
import faulthandler
import os
import sys
from pathlib import Path
from typing import IO

#: s from the end of a node's work to the stack dump: a reference node's whole stop, SIGINT to exit with its
#: teardown in it, takes 0.5-0.7 s on the 2-core VM idle and 0.7-1.2 s beside two busy loops (2026-12-25)
AFTER = 5.0
GRACE = 0.5  #: s from the dump to the forced exit
#: Environment variable: a folder where a node past its deadline writes its stacks (``<node>-<pid>.txt``)
#: instead of stderr; bench/stress.py counts them.
DUMPS = 'HSV_TEARDOWN_DUMPS'

_CLOCK_MONOTONIC = 1
_SIGEV_THREAD = 2


class _SigevThread(ctypes.Structure):
    _fields_ = [('function', ctypes.c_void_p), ('attribute', ctypes.c_void_p)]


class _SigevUnion(ctypes.Union):
    _fields_ = [('pad', ctypes.c_int * 12), ('tid', ctypes.c_int), ('thread', _SigevThread)]


class _Sigevent(ctypes.Structure):
    """glibc's ``struct sigevent`` (64 bytes on 64-bit Linux)."""
    _fields_ = [('value', ctypes.c_void_p), ('signo', ctypes.c_int), ('notify', ctypes.c_int), ('un', _SigevUnion)]


class _Timespec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [('interval', _Timespec), ('value', _Timespec)]


_kept: list[object] = []  # the dump file and the timer, alive to the end of the process


def exit_at(seconds: float, code: int) -> None:
    """End the process with ``_exit(code)`` ``seconds`` from now, from a thread of the C library's own.

    :raises OSError: the timer could not be made.
    """
    libc = ctypes.CDLL(None, use_errno=True)
    event = _Sigevent(value=code & 0xFF, notify=_SIGEV_THREAD)
    event.un.thread.function = ctypes.cast(libc._exit, ctypes.c_void_p).value
    timer = ctypes.c_void_p()
    if libc.timer_create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
        raise OSError(ctypes.get_errno(), f'timer_create: {os.strerror(ctypes.get_errno())}')
    whole = int(seconds)
    spec = _Itimerspec(value=_Timespec(whole, max(1, int((seconds - whole) * 1e9))))
    if libc.timer_settime(timer, 0, ctypes.byref(spec), None) != 0:
        raise OSError(ctypes.get_errno(), f'timer_settime: {os.strerror(ctypes.get_errno())}')
    _kept.append(timer)


def arm(code: int, name: str, after: float = AFTER) -> None:
    """From now on the process has ``after`` + :data:`GRACE` s to exit; then it exits with ``code``.

    :param name: the node's name, for the dump file's name.
    """
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    folder = os.environ.get(DUMPS)
    out: IO[str] = sys.stderr
    if folder:
        out = open(Path(folder) / f'{name}-{os.getpid()}.txt', 'w')  # noqa: SIM115 (kept to the process's end)
        _kept.append(out)
    faulthandler.dump_traceback_later(after, exit=False, file=out)
    exit_at(after + GRACE, code)
