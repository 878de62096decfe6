"""Console entry points: import the program, then run it; Ctrl-C while it starts ends it quietly.

A program's module imports rclpy, numpy and scipy before anything else (about half a
second), and its ``main`` builds a parser before it handles signals. A Ctrl-C in that
time used to end in a traceback; here it gives the exit code the program gives for a
Ctrl-C once it runs: 0 for a serving node, 130 for the plant (its run did not end, see
:func:`hsv_ros.ros.node_params.run`) and for ``hsv`` (143 for SIGTERM, which stops ``hsv`` as Ctrl-C
does: :mod:`hsv_ros.ros.interrupt`). This module imports nothing heavy.
"""
from __future__ import annotations

import importlib
import os
import signal
import sys

from hsv_ros.ros.interrupt import Interrupted, exit_code, raise_interrupted, stop_word

#: Exit code of a program whose reader closed the pipe (``hsv info | head``), as a shell
#: reports one ended by SIGPIPE: 128 + 13.
BROKEN_PIPE = 141


def _start(module: str, interrupted: int, name: str = '') -> int:
    """``main()`` of ``module``, or ``interrupted`` if a Ctrl-C came before ``main`` handles it.

    While importing, a Ctrl-C is only noted: raised as a KeyboardInterrupt it could be
    lost inside an import (the program then ran on, deaf to it: 6 starts in 240
    with a Ctrl-C 0.3-0.4 s after it, measured), or become rclpy's C-extension
    loader's ImportError "initialization failed". Then until ``main`` installs its own
    handler a Ctrl-C is a KeyboardInterrupt as usual.

    :param name: the program's name, to say ``<name>: interrupted`` (nodes say nothing).
    """
    caught: list[int] = []
    # A program (``name``) stops on SIGTERM as on Ctrl-C, its ``finally``s run (hsv_ros.ros.interrupt); a node's
    # signals are hsv_ros.ros.node_params.run's.
    signals = (signal.SIGINT, signal.SIGTERM) if name else (signal.SIGINT,)
    for sig in signals:
        signal.signal(sig, lambda signum, _frame: caught.append(signum))
    try:
        program = importlib.import_module(module)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        if name:
            signal.signal(signal.SIGTERM, raise_interrupted)
        if caught:
            raise Interrupted(caught[0])
        return program.main()
    except (KeyboardInterrupt, ImportError) as exc:
        cause = _interrupt(exc)
        if cause is None:
            raise
        if not name:
            return interrupted
        code = exit_code(cause)
        print(f'{name}: {stop_word(code)}', file=sys.stderr)
        return code
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        if name:
            signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _interrupt(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt that ``exc`` is or was caused by (rclpy's loader makes one an ImportError), if any."""
    seen = 0
    while exc is not None and seen < 20:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return None


def hsv() -> int:
    """``hsv``; a reader that closes the pipe early (``hsv info FILE | head``) ends it quietly."""
    try:
        code = _start('hsv_sil.cli', 130, 'hsv')
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        # Python's recipe (docs "Note on SIGPIPE"): point stdout at devnull so the flush at exit cannot fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return BROKEN_PIPE


def plant_node() -> int:
    return _start('hsv_plant_node.node', 130)


def reference_node() -> int:
    return _start('hsv_reference_node.node', 0)


def controller_node() -> int:
    return _start('hsv_controller_node.node', 0)


def navigation_node() -> int:
    return _start('hsv_navigation_node.node', 0)


def recorder_node() -> int:
    return _start('hsv_recorder_node.node', 0)


def foxglove_bridge() -> int:
    return _start('hsv_foxglove_bridge.node', 0)
