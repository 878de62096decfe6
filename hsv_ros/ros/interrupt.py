"""A run's signals: SIGINT and SIGTERM stop a run at a safe point (:func:`signals_noted`), and a program
stopped by one exits ``128 + signum`` (:class:`Interrupted`).

SIGTERM, which a supervisor (systemd, a CI runner, ``kill``) sends, stops a run as Ctrl-C does: without a
handler Python ends at once, with no ``finally`` run, leaving its node processes, its key file and an
unfinished recording behind. Imports nothing heavy (``hsv``'s entry point installs it before anything).
"""
from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

#: What a second signal says (a third ends the program at once).
AGAIN = b'hsv: stopping: the run\'s nodes and recording are finishing; a third signal abandons them\n'


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal (``signum``: SIGINT or SIGTERM); a program exits ``128 + signum``."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def exit_code(exc: KeyboardInterrupt) -> int:
    """``128 + signum`` of the signal that raised ``exc`` (a plain KeyboardInterrupt: SIGINT, 130)."""
    return 128 + getattr(exc, 'signum', signal.SIGINT)


def stop_word(code: int) -> str:
    """What a program says of a stop with exit ``code``: ``terminated`` (SIGTERM) or ``interrupted``."""
    return 'terminated' if code == 128 + signal.SIGTERM else 'interrupted'


def raise_interrupted(signum: int, _frame: object) -> None:
    """A signal handler: :class:`Interrupted` (for SIGTERM what SIGINT's KeyboardInterrupt is)."""
    raise Interrupted(signum)


class Noted(list[int]):
    """The signals noted (:func:`signals_noted`); ``wake``, if set, is called at the first (a loop that waits on
    something else, an executor's future, ends its wait)."""

    wake: Callable[[], None] | None = None


@contextmanager
def signals_noted() -> Iterator[Noted]:
    """In the block SIGINT and SIGTERM are only noted, in the list yielded: a run's loop checks it and stops at
    a safe point, never inside a callback (a KeyboardInterrupt there loses what the callback held: the
    recorder's messages taken but not yet written), and :class:`Interrupted` (of the first signal) leaves the
    block when it ends, even if its run ended meanwhile. A second signal (a double Ctrl-C) says that the stop
    is finishing the recording; a third raises at once (a stop that hangs can still be ended, its file
    unfinished). The handlers before are back after the block. Outside the main thread nothing is installed
    (signals reach the main thread only) and the list stays empty."""
    noted = Noted()
    if threading.current_thread() is not threading.main_thread():
        yield noted
        return

    def note(signum: int, _frame: object) -> None:
        noted.append(signum)
        if len(noted) == 1 and noted.wake is not None:
            noted.wake()
        elif len(noted) == 2:  # os.write: a print here could land inside another print of this thread
            os.write(2, AGAIN)
        elif len(noted) > 2:
            raise Interrupted(noted[0])

    previous = {sig: signal.signal(sig, note) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield noted
        if noted:  # a signal after the block's last look (its run had just ended): stopped all the same
            raise Interrupted(noted[0])
    finally:
        for sig, handler in previous.items():  # None: a handler not installed from Python (rclpy's own)
            signal.signal(sig, handler if handler is not None else
                          signal.default_int_handler if sig == signal.SIGINT else signal.SIG_DFL)


__all__ = ['Interrupted', 'Noted', 'exit_code', 'raise_interrupted', 'signals_noted', 'stop_word']
