"""Console entry points: import the program, then run it; Ctrl-C while importing ends it quietly.

A program's module imports rclpy, numpy and scipy before anything else (about half a
second). A Ctrl-C in that time used to end in a KeyboardInterrupt traceback; here it
gives the exit code the program gives for a Ctrl-C once it runs: 0 for a node
(:func:`hsv_ros.ros.node_params.run`), 130 for ``hsv``. This module imports nothing heavy.
"""
from __future__ import annotations

import importlib
import sys


def _start(module: str, interrupted: int, name: str = '') -> int:
    """``main()`` of ``module``, or ``interrupted`` if a Ctrl-C came while importing it.

    :param name: the program's name, to say ``<name>: interrupted`` (nodes say nothing).
    """
    try:
        main = importlib.import_module(module).main
    except KeyboardInterrupt:
        if name:
            print(f'{name}: interrupted', file=sys.stderr)
        return interrupted
    return main()


def hsv() -> int:
    return _start('hsv_ros.cli', 130, 'hsv')


def plant_node() -> int:
    return _start('hsv_plant_node.node', 0)


def reference_node() -> int:
    return _start('hsv_reference_node.node', 0)


def controller_node() -> int:
    return _start('hsv_controller_node.node', 0)


def recorder_node() -> int:
    return _start('hsv_recorder_node.node', 0)
