"""The parameter values a user typed, read back from the ROS command line (``--ros-args``).

rcl merges every ``--params-file`` and ``-p`` into one table per node name, and a
plain ``-p name:=value`` is a ``/**`` rule: a node-named section of a parameter file
beats it, whatever the order on the command line (ROS2_NOTES.md "Parameters"). A user
who types ``--params-file f.yaml -p duration:=30.0`` means 30 s, so the hsv nodes
re-read their command line and give these values to rclpy as ``parameter_overrides``
(which win over everything rcl parsed), in this order of precedence, later over earlier:

1. a file's ``/**`` section, then its section named after the node (file by file,
   as rcl does);
2. ``-p name:=value``;
3. ``-p node:name:=value`` naming this node.

Within one level the last value on the command line wins. Values are read as rcl
reads them (YAML). Arguments outside ``--ros-args ... --`` are the program's own.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import yaml

#: rcl flags that take the next argument as their value.
_WITH_VALUE = frozenset({'-r', '--remap', '-p', '--param', '--params-file', '-e', '--enclave', '--log-level',
                         '--log-file-name', '--log-config-file'})
#: Node names of a ``-p`` rule that mean every node.
_EVERY_NODE = frozenset({'*', '**', '/*', '/**'})


@dataclass(frozen=True)
class ParamRule:
    """One ``-p [node:]name:=value``; ``node`` is ``''`` for a rule without a node name."""

    node: str
    name: str
    value: Any


@dataclass(frozen=True)
class RosArguments:
    """The parameter part of a ROS command line: files and ``-p`` rules, in command-line order."""

    params_files: tuple[str, ...] = ()
    rules: tuple[ParamRule, ...] = field(default=())

    def __add__(self, other: RosArguments) -> RosArguments:
        return RosArguments(self.params_files + other.params_files, self.rules + other.rules)

    def for_node(self, node: str) -> tuple[dict[str, Any], dict[str, Any]]:
        """``(plain, qualified)``: values of the rules without a node name and of those naming ``node``."""
        plain: dict[str, Any] = {}
        qualified: dict[str, Any] = {}
        for rule in self.rules:
            if not rule.node or rule.node in _EVERY_NODE:
                plain[rule.name] = rule.value
            elif rule.node.lstrip('/') == node:
                qualified[rule.name] = rule.value
        return plain, qualified


def _rule(text: str) -> ParamRule:
    """``[node:]name:=value`` as rcl reads it; the value as YAML."""
    target, sep, value = text.partition(':=')
    if not sep:
        raise ValueError(f'-p {text}: expected [node:]name:=value')
    node, _, name = target.rpartition(':')
    if not name:
        raise ValueError(f'-p {text}: no parameter name')
    try:
        parsed = yaml.safe_load(value) if value else ''
    except yaml.YAMLError:
        parsed = value
    return ParamRule(node, name, parsed)


def parse(argv: list[str] | None) -> RosArguments:
    """Parameter files and ``-p`` rules of every ``--ros-args`` section of ``argv``.

    :raises ValueError: a ``-p`` rule rcl would refuse too (no ``:=``), or a flag without its value.
    """
    files: list[str] = []
    rules: list[ParamRule] = []
    inside = False
    args = list(argv or [])
    i = 0
    while i < len(args):
        arg = args[i]
        i += 1
        if arg == '--ros-args':
            inside = True
            continue
        if not inside:
            continue
        if arg == '--':
            inside = False
            continue
        if arg not in _WITH_VALUE:
            continue
        if i >= len(args):
            raise ValueError(f'{arg}: missing its value')
        value = args[i]
        i += 1
        if arg == '--params-file':
            files.append(value)
        elif arg in ('-p', '--param'):
            rules.append(_rule(value))
    return RosArguments(tuple(files), tuple(rules))


def program_args(argv: list[str]) -> list[str]:
    """``argv`` without its ``--ros-args ... --`` sections (what the program itself parses)."""
    out: list[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif inside and arg == '--':
            inside = False
        elif not inside:
            out.append(arg)
    return out
