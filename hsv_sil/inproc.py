"""A SIL run with plant, reference and controller in this process, on one ``EventsExecutor``."""
from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from contextlib import ExitStack
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

from hsv_controller_node.node import ControllerNode
from hsv_navigation_node.node import NavigationNode
from hsv_plant_node.node import PEERS, PlantNode
from hsv_recorder_node.node import RecorderNode
from hsv_reference_node.node import ReferenceNode
from hsv_ros import navigation
from hsv_ros.configuration import Config
from hsv_ros.parameters import (
    ALLOW_RUNTIME_CHANGES,
    CONTROLLER,
    NAVIGATION,
    PLANT,
    RECORDER,
    REFERENCE,
    REQUIRE_SETPOINT_AUTH,
    USE_NAVIGATION,
)
from hsv_ros.ros import auth
from hsv_ros.ros.interrupt import Interrupted, signals_noted
from hsv_ros.ros.parameter_changes import summary
from hsv_ros.ros.spin import private_context, spin_until
from hsv_ros.run_record import RunRecord
from hsv_sil.collector import (
    COLLECTOR,
    POLL_PERIOD,
    RECORDED,
    Collector,
    Progress,
    SilError,
    drain,
    finish_record,
)
from hsv_sil.external import Externals, answering


def _overrides(node: str, config: Config, allow_runtime_changes: bool) -> list[Parameter]:
    """A node's parameters of the run; a run that refuses changes also refuses a setpoint without the run's code;
    with the navigation filter on, reference and controller read its estimate (the navigation node flies the
    plant's values)."""
    setpoints = [Parameter(REQUIRE_SETPOINT_AUTH.name, value=True)] if node == REFERENCE and not \
        allow_runtime_changes else []
    estimate = [Parameter(USE_NAVIGATION.name, value=True)] if node in (REFERENCE, CONTROLLER) and \
        navigation.is_on(config) else []
    section = config.section(PLANT if node == NAVIGATION else node)
    return [*(Parameter(name, value=value) for name, value in section.items()),
            Parameter(ALLOW_RUNTIME_CHANGES.name, value=allow_runtime_changes), *setpoints, *estimate]


def rec_auth(keyed: list[Parameter]) -> auth.Authenticator | None:
    """The authenticator of the key file in ``keyed`` (the run's key parameter), else ``None``."""
    return auth.authenticator(str(keyed[0].value)) if keyed else None


def run_inproc(values: Mapping[str, Any] | Config, *, domain_id: int | None = None,
               extra_nodes: Iterable[Callable[[Context], Node]] = (),
               recorder: Callable[[Context, list[Parameter]], RecorderNode] | None = None,
               progress: Progress | None = None, allow_runtime_changes: bool = True,
               authenticate: bool = False, external: Mapping[str, str | None] | None = None,
               log_dir: str | Path | None = None) -> RunRecord:
    """One SIL run with all nodes in this process on one ``EventsExecutor`` in a private ``Context``.

    :param values: parameter values over the defaults, or a configuration (see :mod:`hsv_ros.parameters`).
    :param domain_id: ROS domain of the run (leased: :func:`~hsv_ros.ros.domain.lease`); default:
        ``ROS_DOMAIN_ID`` if exported, else a free one.
    :param extra_nodes: factories ``(context) -> Node`` of further nodes to spin with the run;
        they are created before the plant, so the plant waits for them to match.
    :param recorder: factory ``(context, parameter_overrides)`` of a
        :class:`~hsv_recorder_node.node.RecorderNode` to spin with the run (the overrides give
        it the run's key). When it records every signal topic, the run's samples are taken from
        it (its taps) instead of from subscriptions of their own: one delivery per sample.
    :param progress: called now and then with the simulated time.
    :param allow_runtime_changes: the nodes take parameter changes while they fly (else they refuse them).
    :param authenticate: a fresh key for the run (:func:`hsv_ros.ros.auth.run_key`): every node
        signs what it publishes and drops what lacks the run's code (:mod:`hsv_ros.ros.auth`).
    :param external: suite roles (``hsv_controller_node``, ``hsv_reference_node``) taken by a node of another
        make: the command that starts it, or ``None`` for one the user starts (:mod:`hsv_sil.external`); the
        suite's node of that role is not made. A controller given to ``extra_nodes`` under the role's name
        (``hsv_controller_node``) takes it with ``None``.
    :param log_dir: where the commands of ``external`` write their output (default: a temporary folder).
    :return: the recorded traces; ``meta`` has engine, steps, aborted (reason or ``None``),
        diverged, parameters, domain_id, wall_time (s, start-up included), stepping_time
        (s of wall time from the first state to the last), stepping_start (``time.monotonic()`` of the
        first state), peer_changes (the plant's lines on peers
        that went or restarted), parameter_changes (what the plant heard of the nodes' run-time parameter
        changes, ``''``: none), authenticated, refused (per node, samples refused by reason:
        :attr:`~hsv_ros.ros.inputs.InputChecks.refused`) and, for a free run, free_run_stats.
    :raises ConfigError: a bad parameter value.
    :raises SilError: a lock-step run whose samples did not all arrive.
    :raises DomainError: the domain asked for is another run's.
    """
    p = Config.of(values)
    started = time.monotonic()
    external = dict(external or {})
    with private_context(domain_id) as context, ExitStack() as stack:
        interrupted = stack.enter_context(signals_noted())  # a signal stops the run between callbacks
        nodes: list[Node] = []
        executor = None
        keyed = []
        key_file = None
        if authenticate:
            key_file = str(stack.enter_context(auth.run_key(context.get_domain_id())))
            keyed = [Parameter(auth.PARAMETER, value=key_file)]
        logs = Path(log_dir) if log_dir is not None else Path(stack.enter_context(TemporaryDirectory(prefix='hsv_')))
        others = stack.enter_context(Externals(external, context.get_domain_id(), key_file, logs, p.uncertainty_case))
        try:
            rec = recorder(context, keyed) if recorder is not None else None
            tapped = rec is not None and all(rec.records(topic) for topic in RECORDED)
            collector = Collector.for_run(p, progress, None if tapped or not keyed else rec_auth(keyed),
                                          foreign_controller=CONTROLLER in external)
            if rec is not None:
                nodes.append(rec)
            if rec is not None and tapped:
                for topic, sink in collector.sinks().items():
                    rec.tap(topic, sink)
            else:
                nodes.append(Node(COLLECTOR, context=context))
                collector.subscribe(nodes[-1])
            nodes.extend(factory(context) for factory in extra_nodes)
            allow = allow_runtime_changes
            suite: list[ReferenceNode | ControllerNode | NavigationNode | PlantNode] = []  # each stops the run on a
            # fault it sees
            if navigation.is_on(p):
                suite.append(NavigationNode(context=context,
                                            parameter_overrides=_overrides(NAVIGATION, p, allow) + keyed))
            if REFERENCE not in external:
                suite.append(ReferenceNode(context=context,
                                           parameter_overrides=_overrides(REFERENCE, p, allow) + keyed))
            if CONTROLLER not in external:
                suite.append(ControllerNode(context=context,
                                            parameter_overrides=_overrides(CONTROLLER, p, allow) + keyed))
            nodes += suite
            executor = EventsExecutor(context=context)
            for node in nodes:
                executor.add_node(node)
            others.start(present={node.get_name() for node in nodes})
            # The answers' first samples must reach whoever keeps them: the plant starts once they matched
            # (a recorder says so itself, and the plant waits for it: PlantNode).
            if not tapped and not spin_until(executor, lambda: collector.matched(collector.answers)
                                             or others.failure() is not None or bool(interrupted),
                                             p.peer_wait_timeout):
                who = answering(external, collector.unmatched(collector.answers))
                raise SilError(f'the run\'s collector did not match {who} within peer_wait_timeout '
                               f'({p.peer_wait_timeout:g} s)')
            if interrupted:
                raise Interrupted(interrupted[0])
            if others.failure():
                raise SilError(others.failure())
            peers = (*PEERS, RECORDER if rec is not None else COLLECTOR)
            plant = PlantNode(context=context, parameter_overrides=_overrides(PLANT, p, allow) + keyed,
                              state_subscribers=2 if navigation.is_on(p) else 3, peers=peers)
            suite.append(plant)
            nodes.append(plant)
            executor.add_node(plant)
            stopped = Future()
            for node in suite:
                node.finished.add_done_callback(lambda _f: stopped.done() or stopped.set_result(True))
            # The executor steps the run until a node has finished (a lock-step run never waits): a signal ends it.
            interrupted.wake = lambda: stopped.done() or stopped.set_result(True)
            spin_until(executor, lambda: stopped.done() or others.failure() is not None or bool(interrupted),
                       until=stopped, slice_s=POLL_PERIOD)
            if interrupted and not plant.over:  # the nodes are destroyed below: the recorder finishes its file
                plant.interrupt(interrupted[0])
                raise Interrupted(interrupted[0])
            if others.failure():
                raise SilError(others.failure())
            drain(executor, collector, p, ran_to_end=plant.k >= plant.steps)
            external_codes = others.stop()
            aborted = next((node.abort_reason for node in suite if node.abort_reason), None)
            refused = {node.get_name(): {k: n for k, n in node.refused.items() if n} for node in suite}
            if rec is not None:
                refused[rec.get_name()] = {f'{topic} {reason}': n for topic, counts in rec.dropped.items()
                                           for reason, n in counts.items() if n}
            return finish_record(collector, 'inproc', p, context.get_domain_id(), started, aborted,
                                 free_run_stats=plant.free_run_stats, peer_changes=plant.peer_changes,
                                 parameter_changes=summary(plant.parameter_changes, plant.parameter_change_count),
                                 authenticated=authenticate, refused=refused, external=external,
                                 external_exit_codes=external_codes)
        finally:
            if executor is not None:
                executor.shutdown()
            for node in reversed(nodes):
                node.destroy_node()
