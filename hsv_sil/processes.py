"""A SIL run with each node its own OS process, supervised from this one, which collects the samples.

Each node runs as a deployment runs it (``python -m <pkg>.node --ros-args
--params-file ...``); this process starts them in order, watches their exit codes
and stops them when the plant has ended the run.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import yaml
from rclpy.node import Node

import hsv_ros
from hsv_ros import configuration, navigation, parameters
from hsv_ros.configuration import Config
from hsv_ros.outcome import Outcome
from hsv_ros.parameters import CONTROLLER, NAVIGATION, PLANT, RECORDER, REFERENCE
from hsv_ros.ros import auth, teardown
from hsv_ros.ros.interrupt import Interrupted, signals_noted
from hsv_ros.ros.node_params import SUPERVISOR_ENV
from hsv_ros.ros.run_bag import run_metadata
from hsv_ros.ros.spin import private_context, spin_until
from hsv_ros.run_record import RunRecord
from hsv_sil.collector import (
    COLLECTOR,
    POLL_PERIOD,
    Collector,
    Progress,
    SilError,
    drain,
    finish_record,
)
from hsv_sil.external import Externals, answering, described

#: s a node process gets to exit after SIGINT before it is killed: a deadline for a hung node, not a speed
#: (six parallel runs, 24 node processes on 2 loaded cores, took the reference node over 5 s)
STOP_TIMEOUT = 15.0
MODULES = {PLANT: 'hsv_plant_node.node', REFERENCE: 'hsv_reference_node.node',
           CONTROLLER: 'hsv_controller_node.node', RECORDER: 'hsv_recorder_node.node',
           NAVIGATION: 'hsv_navigation_node.node'}


def node_command(node: str, params_file: str | Path | None, *args: str) -> list[str]:
    """Command line that starts one node process; ``args`` go before ``--ros-args``, ``ros_args`` after."""
    ros_args = ['--params-file', str(params_file)] if params_file is not None else []
    return [sys.executable, '-m', MODULES[node], *args, '--ros-args', *ros_args]


def node_env(domain_id: int, key_file: str | Path | None = None) -> dict[str, str]:
    """Environment of a node process: isolated domain, localhost discovery, this checkout importable,
    the run's key file (``HSV_AUTH_KEY_FILE``; none exported for an unauthenticated run)."""
    root = str(Path(hsv_ros.__file__).resolve().parents[1])
    path = os.environ.get('PYTHONPATH')
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'PYTHONPATH': root if not path else root + os.pathsep + path}
    env.pop(auth.ENV, None)
    return env if key_file is None else {**env, auth.ENV: str(key_file)}


#: A node process's fault handler (Python's ``faulthandler``): on SIGABRT it writes every thread's stack to its log,
#: which says where a node that would not stop was.
FAULT_HANDLER = {'PYTHONFAULTHANDLER': '1'}
ABORT_TIMEOUT = 5.0  #: s a node has to write its stacks after SIGABRT before it is killed


def _tail(path: Path, lines: int = 5) -> str:
    text = path.read_text(errors='replace').strip().splitlines() if path.exists() else []
    return ' | '.join(text[-lines:])


def run_processes(values: Mapping[str, Any] | Config, *, domain_id: int | None = None, progress: Progress | None = None,
                  record_path: str | Path | None = None, scenario: str = '',
                  allow_runtime_changes: bool = True, authenticate: bool = False,
                  external: Mapping[str, str | None] | None = None, log_dir: str | Path | None = None) -> RunRecord:
    """One SIL run with each node its own OS process; the collector runs in this one.

    Discovery between a running process and a new one takes up to about 3 s (Fast DDS
    answers some newcomers only at its next periodic announcement), so nothing may be
    published before its subscribers matched: reference and controller (and the
    recorder) start first, the plant once the collector has matched their publishers,
    and the plant waits for every state subscriber (reference, controller, collector,
    recorder), and for the recorder's word that it matched every suite publisher, before
    its first step; at the end of the run it waits for the recorder's word that it holds every
    stamp (:data:`hsv_plant_node.node.HELD_WAIT`). When the plant process has exited and its
    samples are in, the others get SIGINT; a node that passed its teardown deadline
    (:mod:`hsv_ros.ros.teardown`) is said on stderr.

    :param values: parameter values over the defaults, or a configuration (see :mod:`hsv_ros.parameters`).
    :param domain_id: ROS domain of the run (leased: :func:`~hsv_ros.ros.domain.lease`); default:
        ``ROS_DOMAIN_ID`` if exported, else a free one.
    :param progress: called now and then with the simulated time.
    :param record_path: also run ``hsv_recorder_node`` writing this MCAP file.
    :param allow_runtime_changes: the nodes take parameter changes while they fly (else they refuse them).
    :param authenticate: a fresh key for the run, given to every node process in ``HSV_AUTH_KEY_FILE``
        (:mod:`hsv_ros.ros.auth`); the collector checks the codes too.
    :param external: suite roles taken by a node of another make (:func:`hsv_sil.inproc.run_inproc`).
    :param log_dir: where the commands of ``external`` write their output (default: the run's temporary folder).
    :return: as :func:`~hsv_sil.inproc.run_inproc` (without free_run_stats), plus the exit codes
        in ``meta['exit_codes']`` and the nodes past their teardown deadline in ``meta['teardown_deadline']``.
    :raises ConfigError: a bad parameter value.
    :raises SilError: a node that failed or would not stop, or a lock-step run recorded with gaps.
    :raises DomainError: the domain asked for is another run's.
    """
    p = Config.of(values)
    started = time.monotonic()
    external = dict(external or {})
    procs: dict[str, subprocess.Popen[bytes]] = {}
    collector_node = None
    with private_context(domain_id) as context, tempfile.TemporaryDirectory(prefix='hsv_sil_') as tmp, \
            ExitStack() as stack:
        domain_id = context.get_domain_id()
        interrupted = stack.enter_context(signals_noted())  # a signal stops the nodes, the recorder finishing its file
        key_file = stack.enter_context(auth.run_key(domain_id)) if authenticate else None
        others = stack.enter_context(Externals(external, domain_id, key_file, Path(log_dir or tmp),
                                               p.uncertainty_case))
        params_file = Path(tmp) / 'params.yaml'
        params = configuration.ros_parameter_file(p, told=True)
        params[parameters.COMMON]['ros__parameters'][parameters.ALLOW_RUNTIME_CHANGES.name] = allow_runtime_changes
        if not allow_runtime_changes:  # an experiment: a stranger's setpoint must not change it
            params[parameters.REFERENCE]['ros__parameters'][parameters.REQUIRE_SETPOINT_AUTH.name] = True
        navigated = navigation.is_on(p)  # reference and controller read the estimate of the navigation node
        for node in (REFERENCE, CONTROLLER) if navigated else ():
            params[node]['ros__parameters'][parameters.USE_NAVIGATION.name] = True
        params_file.write_text(yaml.safe_dump(params, sort_keys=False))
        logs: dict[str, Path] = {}

        def start(node: str, command: list[str]) -> None:
            logs[node] = Path(tmp) / f'{node}.log'
            with open(logs[node], 'wb') as log:
                procs[node] = subprocess.Popen(command, env={**node_env(domain_id, key_file), **FAULT_HANDLER,
                                                             SUPERVISOR_ENV: str(os.getpid())},  # killed: they stop
                                               stdout=log, stderr=subprocess.STDOUT)

        def failure() -> str | None:
            for node, proc in procs.items():
                if proc.poll() is not None and (node != PLANT or proc.returncode not in (0, 1)):
                    return f'{node} exited with code {proc.returncode}: {_tail(logs[node])}'
            return others.failure()

        try:
            collector = Collector.for_run(p, progress, None if key_file is None else auth.authenticator(str(key_file)),
                                          foreign_controller=CONTROLLER in external)
            collector_node = Node(COLLECTOR, context=context)  # polled, not spun: this process sleeps
            collector.subscribe(collector_node, polled=True)
            for node in (*((NAVIGATION,) if navigated else ()), REFERENCE, CONTROLLER):
                if node not in external:
                    start(node, node_command(node, params_file))
            others.start()
            if record_path is not None:
                meta_file = Path(tmp) / 'metadata.yaml'
                records = run_metadata(p, 'processes', scenario, foreign=described(external))
                meta_file.write_text(yaml.safe_dump(records))
                start(RECORDER, [*node_command(RECORDER, None), '-p', f'output:={Path(record_path).resolve()}',
                                 '-p', f'metadata:={meta_file}', '-p', 'use_sim_time:=true', '-p',  # as the reference:
                                 f'{parameters.REQUIRE_SETPOINT_AUTH.name}:={str(not allow_runtime_changes).lower()}'])
            if not spin_until(None, lambda: collector.matched(collector.answers) or failure() is not None
                              or bool(interrupted), p.peer_wait_timeout, slice_s=POLL_PERIOD, each=collector.poll) \
                    or interrupted or failure():
                if interrupted:
                    raise Interrupted(interrupted[0])
                who = answering(external, collector.unmatched(collector.answers))
                raise SilError(failure() or f'{who} did not appear within peer_wait_timeout '
                               f'({p.peer_wait_timeout:g} s)')
            subscribers = (2 if navigated else 3) + (record_path is not None)
            wait_for = ['--wait-for', COLLECTOR, *(['--wait-for', RECORDER] if record_path is not None else [])]
            outcome_file = Path(tmp) / 'outcome.json'
            start(PLANT, node_command(PLANT, params_file, '--state-subscribers', str(subscribers), *wait_for,
                                      '--outcome', str(outcome_file)))
            spin_until(None, lambda: procs[PLANT].poll() is not None or failure() is not None or bool(interrupted),
                       slice_s=POLL_PERIOD, each=collector.poll)
            if interrupted:
                raise Interrupted(interrupted[0])
            if failure():
                raise SilError(failure())
            code = procs[PLANT].returncode
            drain(None, collector, p, ran_to_end=code == 0)
            codes = {PLANT: code, **_stop({n: pr for n, pr in procs.items() if n != PLANT}, logs)}
            external_codes = others.stop()
            late = past_teardown_deadline(logs)
            outcome = Outcome.read(outcome_file)
            if outcome is None or outcome.exit_code != code:
                raise SilError(f'{PLANT} exited with code {code} without an outcome: {_tail(logs[PLANT])}')
            return finish_record(collector, 'processes', p, domain_id, started, outcome.aborted, exit_codes=codes,
                                 parameter_changes=outcome.parameter_changes, authenticated=authenticate,
                                 external=external, external_exit_codes=external_codes, teardown_deadline=late)
        finally:
            _end(procs)
            if collector_node is not None:
                collector_node.destroy_node()


#: The head of :mod:`faulthandler`'s dump of a node past its teardown deadline (:mod:`hsv_ros.ros.teardown`).
TEARDOWN_MARK = 'Timeout ('


def past_teardown_deadline(logs: Mapping[str, Path]) -> list[str]:
    """The nodes whose log holds the stacks of a teardown past its deadline, each said on stderr: the process
    ended with the exit code its work had earned, but the middleware's teardown had not returned."""
    late = [node for node, path in logs.items()
            if path.exists() and TEARDOWN_MARK in path.read_text(errors='replace')]
    for node in late:
        print(f'hsv sil: warning: {node}: the middleware\'s teardown did not return within {teardown.AFTER:g} s; '
              f'the process ended with its exit code at the deadline (its stacks: in its log)', file=sys.stderr)
    return late


def _end(procs: Mapping[str, subprocess.Popen[bytes]]) -> None:
    """After a run that did not end as it should (a node failed, a signal): SIGINT to every node still running,
    the plant first (it says the run was interrupted), so that the recorder finishes its file; SIGKILL to those
    still there after :data:`STOP_TIMEOUT`."""
    running = sorted((proc for proc in procs.values() if proc.poll() is None),
                     key=lambda proc: proc is not procs.get(PLANT))
    for proc in running:
        proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + STOP_TIMEOUT
    for proc in running:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _stop(procs: dict[str, subprocess.Popen[bytes]], logs: dict[str, Path]) -> dict[str, int]:
    """SIGINT, wait, kill the stragglers; every node must have exited cleanly.

    :raises SilError: a node that needed killing or exited with a non-zero code.
    """
    for proc in procs.values():
        proc.send_signal(signal.SIGINT)
    codes = {}
    for node, proc in procs.items():
        try:
            codes[node] = proc.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGABRT)  # its fault handler writes every thread's stack into its log
            try:
                proc.wait(timeout=ABORT_TIMEOUT)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            raise SilError(f'{node} did not exit within {STOP_TIMEOUT} s of SIGINT; where it was: '
                           f'{_tail(logs[node], 12)}') from None
        if codes[node] != 0:
            raise SilError(f'{node} exited with code {codes[node]}: {_tail(logs[node])}')
    return codes
