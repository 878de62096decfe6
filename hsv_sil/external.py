"""Nodes of another make in a suite role (``hsv sil --external ROLE[=CMD]``): started, watched, stopped.

A run with an external controller (or reference) starts the suite without its own node
of that role and, for a role given a command, that command (split as a shell would, run
without one) in a session of its own, with the run's ``ROS_DOMAIN_ID``, localhost
discovery and, in an authenticated run, ``HSV_AUTH_KEY_FILE`` naming the run's key file
(:mod:`hsv_ros.ros.auth`) in its environment; its output goes to a log file. A role
without a command waits for a node the user starts: what to give it is printed. The node
must take the role's name itself (``--ros-args -r __node:=hsv_controller_node``) and
keep the contract of docs/interface.md. At the end every started command's session gets
SIGINT, then SIGKILL after :data:`~hsv_sil.processes.STOP_TIMEOUT`.
"""
from __future__ import annotations

import contextlib
import os
import shlex
import signal
import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import TracebackType

from hsv_ros.parameters import CONTROLLER, REFERENCE

#: The roles a node of another make may take, by ``--external`` name. Not the plant's: it owns the run's
#: time, its envelope and its outcome (docs/interface.md).
ROLES = {'controller': CONTROLLER, 'reference': REFERENCE}
STOP_TIMEOUT = 15.0  #: s a started command has to exit after SIGINT before its session is killed


class ExternalError(ValueError):
    """A ``--external`` that cannot be used (exit code 2)."""


def parse(items: list[str]) -> dict[str, str | None]:
    """``{node name: command or None}`` of ``--external ROLE[=CMD]`` items.

    :raises ExternalError: an unknown role, a role given twice, a command that does not split.
    """
    out: dict[str, str | None] = {}
    for item in items:
        role, sep, command = item.partition('=')
        node = ROLES.get(role.strip())
        if node is None:
            raise ExternalError(f'--external {item!r}: no such role (roles: {", ".join(ROLES)}; the plant is the '
                                'suite\'s)')
        if node in out:
            raise ExternalError(f'--external {role}: given twice')
        try:
            if sep and not shlex.split(command):
                raise ExternalError(f'--external {item!r}: empty command')
        except ValueError as exc:
            raise ExternalError(f'--external {item!r}: {exc}') from None
        out[node] = command if sep else None
    return out


def described(roles: Mapping[str, str | None]) -> dict[str, str]:
    """What a run's recording says of each external node (``hsv_run`` ``foreign.<node>``)."""
    return {node: f'started by hsv sil --external: {command}' if command else 'started by the user'
            for node, command in roles.items()}


def answering(roles: Mapping[str, str | None], nodes: Iterable[str] = (REFERENCE, CONTROLLER)) -> str:
    """Who answers the states (or ``nodes`` of them), in words: the suite's nodes, or the roles' external nodes."""
    return ' and '.join(f'{"your " if node in roles else ""}{node}' for node in nodes)


def _tail(path: Path, lines: int = 3) -> str:
    text = path.read_text(errors='replace').strip().splitlines() if path.exists() else []
    return ' | '.join(text[-lines:]) or 'no output'


class Externals:
    """The external nodes of one run: :meth:`start` them, watch them (:meth:`failure`), :meth:`stop` them.

    :param roles: ``{node name: command or None}`` (:func:`parse`).
    :param domain_id: the run's ROS domain.
    :param key_file: the run's key file, ``None`` for an unauthenticated run.
    :param log_dir: where each command's output goes (``<case>-<node>.log``).
    :param case: the run's uncertainty case (names the logs).
    """

    def __init__(self, roles: Mapping[str, str | None], domain_id: int, key_file: str | Path | None,
                 log_dir: Path, case: str) -> None:
        self.roles = dict(roles)
        self.domain_id = domain_id
        self.key_file = key_file
        self.logs = {node: Path(log_dir) / f'{case}-{node}.log' for node, command in self.roles.items() if command}
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.ended = False

    def environment(self) -> dict[str, str]:
        """What a node of the run needs in its environment: the domain, localhost discovery, the key file."""
        from hsv_ros.ros import auth
        env = {'ROS_DOMAIN_ID': str(self.domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
        return env if self.key_file is None else {**env, auth.ENV: str(self.key_file)}

    def start(self, present: Iterable[str] = ()) -> None:
        """Start every command; say what a node the user starts must be given.

        :param present: names of the nodes in the run already (in process): a role one of them takes needs
            nobody else.
        """
        from hsv_ros.ros import auth
        env = {k: v for k, v in os.environ.items() if k != auth.ENV}
        env.update(self.environment())
        present = set(present)
        for node, command in self.roles.items():
            if command is None and node in present:
                continue
            if command is None:
                given = ' '.join(f'{k}={shlex.quote(v)}' for k, v in self.environment().items())
                print(f'hsv sil: waiting for your {node} (start it with {given} and '
                      f'--ros-args -r __node:={node})', file=sys.stderr, flush=True)
                continue
            self.logs[node].parent.mkdir(parents=True, exist_ok=True)
            with open(self.logs[node], 'wb') as log:
                try:
                    self.procs[node] = subprocess.Popen(shlex.split(command), env=env, stdout=log,
                                                        stderr=subprocess.STDOUT, start_new_session=True)
                except OSError as exc:
                    raise ExternalError(f'--external {node}: cannot start {command!r}: '
                                        f'{exc.strerror or exc}') from None

    def failure(self) -> str | None:
        """Why the run cannot go on: a started command that exited before the end, else ``None``."""
        for node, proc in self.procs.items():
            if not self.ended and proc.poll() is not None:
                return (f'{node} ({self.roles[node]}) exited with code {proc.returncode} before the run ended: '
                        f'{_tail(self.logs[node])}')
        return None

    def stop(self) -> dict[str, int]:
        """SIGINT to every started command's session, SIGKILL to those still there after :data:`STOP_TIMEOUT`.

        :return: the exit codes (``-9``: killed).
        """
        self.ended = True
        for proc in self.procs.values():
            if proc.poll() is None:
                _signal(proc, signal.SIGINT)
        codes = {}
        for node, proc in self.procs.items():
            try:
                codes[node] = proc.wait(timeout=STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                _signal(proc, signal.SIGKILL)
                codes[node] = proc.wait()
        return codes

    def __enter__(self) -> Externals:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                _signal(proc, signal.SIGKILL)
                proc.wait()


def _signal(proc: subprocess.Popen[bytes], signum: int) -> None:
    """``signum`` to the session of ``proc`` (a ``ros2 run`` or a shell script starts children)."""
    with contextlib.suppress(ProcessLookupError):  # gone already
        os.killpg(proc.pid, signum)


__all__ = ['ROLES', 'ExternalError', 'Externals', 'answering', 'described', 'parse']
