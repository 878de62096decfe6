"""What every hsv node shares: parameters from the one table, checked twice, and ``main``.

Parameters are declared from :func:`hsv_ros.configuration.specs_for` with a
``ParameterDescriptor`` (description, read-only, range), so ``ros2 param describe``
shows what the table says. Values are checked with :meth:`ParamSpec.validate` at
start-up (a bad value is a :class:`~hsv_ros.parameters.ConfigError` naming it) and
at run time (an on-set callback rejects it with the reason); accepted run-time
changes reach the node through an ``apply`` callback and are logged and published
with the stamp from which they act (:mod:`hsv_ros.ros.parameter_changes`), unless
``allow_runtime_changes`` is false: then every change is refused.

What the user typed takes effect: :func:`user_overrides` re-reads the node's command
line (:mod:`hsv_ros.ros.command_line`), so ``-p name:=value`` beats a parameter
file's node section, and a whole number given for a double (``-p duration:=30``,
``ros2 param set node k_V 1``) is taken as that number.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import weakref
from collections.abc import Callable, Iterable
from typing import Any, Protocol, runtime_checkable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rclpy.utilities import get_default_context

from hsv_ros import configuration, parameters
from hsv_ros.configuration import Config, spec_named, specs_for
from hsv_ros.control import registry
from hsv_ros.parameters import ALLOW_RUNTIME_CHANGES, COMMON, NODE_OPTIONS, ConfigError, ParamSpec
from hsv_ros.ros import auth, command_line, teardown
from hsv_ros.ros.parameter_changes import ParameterChanges, refusal
from hsv_ros.ros.spin import spin_until

#: Exit codes of the node executables; a run stopped by a signal exits ``128 + signal``.
EXIT_OK, EXIT_ABORTED, EXIT_CONFIG = 0, 1, 2
SPIN_SLICE = 1.0  #: s a node's executor waits for its end at a time

#: The command line each context was initialised with (:func:`init`); rclpy keeps none.
_context_args: weakref.WeakKeyDictionary[Any, list[str]] = weakref.WeakKeyDictionary()


def init(args: list[str] | None = None, *, context: Any = None, domain_id: int | None = None) -> None:
    """``rclpy.init`` that remembers ``args`` for the nodes of ``context`` (see :func:`user_overrides`)."""
    rclpy.init(args=args, context=context, domain_id=domain_id)
    _context_args[context if context is not None else get_default_context()] = list(
        sys.argv if args is None else args)


def _arguments(kwargs: dict[str, Any]) -> command_line.RosArguments:
    """The node's ROS arguments: its context's command line (:func:`init`, else ``sys.argv``), then ``cli_args``."""
    context = kwargs.get('context') or get_default_context()
    global_args = _context_args.get(context, sys.argv) if kwargs.get('use_global_arguments', True) else []
    try:
        return command_line.parse(global_args) + command_line.parse(kwargs.get('cli_args'))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _file_sections(path: str, node: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(/**, node)`` parameters of a parameter file, as written (rcl has read it already)."""
    data = parameters.read_yaml(path) or {}

    def section(name: str) -> dict[str, Any]:
        body = data.get(name) if isinstance(data, dict) else None
        values = body.get('ros__parameters') if isinstance(body, dict) else None
        return values if isinstance(values, dict) else {}

    return section(COMMON), {**section(node), **section('/' + node)}


def coerce(name: str, value: Any) -> Any:
    """``value`` in the type of the hsv parameter ``name``: a whole number for a double is that number.

    rcl reads ``-5`` as an INTEGER and rclpy then refuses it for a DOUBLE parameter for its
    type, not for its value; so is ``1.5e8`` in YAML 1.1 a string. Anything else is unchanged.
    """
    spec = spec_named(name)
    if spec is None or type(spec.default) is not float or isinstance(value, bool):
        return value
    if isinstance(value, int):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def user_overrides(node: str, names: Iterable[str], kwargs: dict[str, Any], reads: str = '') -> dict[str, Any]:
    """``kwargs`` for ``Node.__init__`` with the command line's values of ``names`` as parameter overrides.

    Precedence as :mod:`hsv_ros.ros.command_line` says; ``parameter_overrides`` already in
    ``kwargs`` (in-process runs, tests) win over all of them.

    :param node: the node's name.
    :param names: the parameters it declares.
    :param reads: another node whose values of ``names`` this one flies (the navigation node the plant's): its
        file sections and ``-p reads:name:=value`` rules come before the node's own.
    :raises ConfigError: a ``-p node:name:=value`` for a parameter this node does not have, or a value for
        a parameter of another controller than the one the controller node flies (it would be ignored).
    """
    names = set(names) | set(NODE_OPTIONS)
    arguments = _arguments(kwargs)
    values: dict[str, Any] = {}
    node_values: dict[str, Any] = {}
    for path in arguments.params_files:
        common, own = _file_sections(path, node)
        values.update(common)
        if reads:
            node_values.update({k: v for k, v in _file_sections(path, reads)[1].items() if k in names})
        node_values.update(own)
    plain, qualified = arguments.for_node(node)
    if reads:
        qualified = {**{k: v for k, v in arguments.for_node(reads)[1].items() if k in names}, **qualified}
    merged = {**values, **node_values, **plain, **qualified}
    if node == parameters.CONTROLLER:  # the flown controller's table, not the default's
        flown = merged.get('controller', registry.DEFAULT)
        try:
            table = specs_for(node, registry.PARAMETERS[0].validate(flown))
        except ValueError:
            table = []  # an unusable controller: its declaration says so in one line
        if table:
            names = {s.name for s in table} | set(NODE_OPTIONS)
        for name, value in merged.items() if table else ():  # another controller's parameter: it would be ignored
            default = configuration.default_elsewhere(name)
            if name not in names and default is not ... and coerce(name, value) != default:
                raise ConfigError(f'{node}: {configuration.foreign_problem(name, flown)}')
    unknown = sorted(set(qualified) - names - {'use_sim_time', auth.PARAMETER})
    if unknown:
        raise ConfigError(f'{node}: unknown parameter {unknown[0]!r} (-p {node}:{unknown[0]}:=...)')
    overrides = [Parameter(name, value=coerce(name, merged[name])) for name in names if name in merged]
    return {**kwargs, 'parameter_overrides': [*overrides, *(kwargs.get('parameter_overrides') or [])]}


def check_command_line(args: list[str] | None) -> None:
    """Refuse what would make ``rclpy.init`` fail or a node ignore a value, with one line.

    Every parameter file must exist, be valid YAML and, in its hsv sections
    (:func:`hsv_ros.configuration.load_sections`), hold only known parameters with good values.

    :raises ConfigError: naming the file and key, or the bad argument.
    """
    try:
        arguments = command_line.parse(sys.argv if args is None else args)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    for path in arguments.params_files:
        configuration.load_sections(path)


def non_defaults(config: Config, section: str, exclude: Iterable[str] = ()) -> str:
    """``name=value (default d)`` of every parameter of ``section`` (and the common ones) not at its default."""
    skip = set(exclude)
    values = config.values()
    return ', '.join(f'{spec.name}={values[spec.name]!r} (default {spec.default!r})'
                     for spec in config.specs_for(section)
                     if spec.name not in skip and values[spec.name] != spec.default)


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of one table entry (range only where the table has bounds)."""
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only,
                            additional_constraints=spec.rule())
    if spec.low is not None or spec.high is not None:
        if type(spec.default) is int:
            first = -2**63 if spec.low is None else int(spec.low)
            last = 2**63 - 1 if spec.high is None else int(spec.high)
            d.integer_range = [IntegerRange(from_value=first, to_value=last, step=1)]
        else:
            low = -math.inf if spec.low is None else float(spec.low)
            high = math.inf if spec.high is None else float(spec.high)
            d.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    return d


def declare_parameters(node: Node, section: str,
                       apply: Callable[[Config, dict[str, Any]], None] | None = None,
                       changes: ParameterChanges | None = None, owners: Iterable[str] | None = None) -> Config:
    """Declare the parameters of ``section`` (plus the common ones) and return the node's configuration.

    After declaration an on-set callback refuses every change when ``allow_runtime_changes``
    is false (:func:`~hsv_ros.ros.parameter_changes.refusal`) and validates the others with
    the table; a post-set callback hands every accepted change (``use_sim_time`` included)
    to ``changes`` and those of our parameters to ``apply``.

    :param node: the node declaring them.
    :param section: a node name of :mod:`hsv_ros.parameters` (``hsv_plant_node`` ...).
    :param apply: called with the new configuration and ``{name: value}`` of the
        accepted run-time changes.
    :param changes: where accepted changes are logged and published with their stamp.
    :param owners: of ``section``, only the parameters of these components
        (:attr:`~hsv_ros.parameters.ParamSpec.owner`).
    :return: the declared parameters' values over the defaults, validated.
    :raises ConfigError: naming the node, the parameter and why its start-up value is unusable.
    """
    where = node.get_name()
    values: dict[str, Any] = {}

    def declare(spec: ParamSpec) -> Any:
        given = getattr(node, '_parameter_overrides', {}).get(spec.name)  # rclpy's overrides: say our rule first
        if given is not None:
            try:
                spec.validate(coerce(spec.name, given.value))
            except ValueError as exc:
                raise ConfigError(f'{where}: {spec.name} {exc}') from None
        try:
            value = node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
        except ParameterException as exc:
            reason = str(exc).split('Reason: ', 1)[-1].rsplit(': ', 1)[0]
            raise ConfigError(f'{where}: {spec.name}: {reason}') from None
        try:
            values[spec.name] = spec.validate(value)
        except ValueError as exc:
            raise ConfigError(f'{where}: {spec.name} {exc}') from None
        return values[spec.name]

    flown = registry.DEFAULT
    if section == parameters.CONTROLLER:  # which controller flies decides the rest of the table
        flown = declare(registry.PARAMETERS[0])
    table = {s.name: s for s in specs_for(section, flown) if owners is None or s.section == COMMON or s.owner in owners}
    for spec in table.values():
        if spec.name not in values:
            declare(spec)
    current = [Config.of(values, where)]
    allowed = _declare(node, ALLOW_RUNTIME_CHANGES)

    declaring: list[set[str]] = [set()]  # a parameter declared after these (auth_key_file) is no change

    def check(params: list[Parameter]) -> SetParametersResult:
        declaring[0] = {p.name for p in params if not node.has_parameter(p.name)}
        params = [p for p in params if p.name not in declaring[0]]
        if params and not allowed:
            return SetParametersResult(successful=False, reason=refusal(node))
        for p in params:
            spec = table.get(p.name)
            if spec is None or p.name not in values:
                continue
            try:
                spec.validate(p.value)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=f'{p.name} {exc}')
        return SetParametersResult(successful=True)

    def changed(params: list[Parameter]) -> None:
        params = [p for p in params if p.name not in declaring[0]]
        if not params:
            return
        before = current[0].values()
        ours = {p.name: table[p.name].validate(p.value) for p in params if p.name in values}
        if ours:
            current[0] = current[0].replace(**ours)
        if changes is not None:
            changes.accepted(params, before)
        if ours and apply is not None:
            apply(current[0], ours)

    def convert(params: list[Parameter]) -> list[Parameter]:
        return [Parameter(p.name, value=coerce(p.name, p.value)) if p.name in values else p for p in params]

    node.add_pre_set_parameters_callback(convert)
    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(changed)
    return current[0]


def declare_option(node: Node, spec: ParamSpec) -> Any:
    """Declare one node option (read-only), e.g. the reference's ``require_setpoint_auth``; its value, checked."""
    return _declare(node, spec)


def _declare(node: Node, spec: ParamSpec) -> Any:
    """Declare one node option (:data:`~hsv_ros.parameters.NODE_OPTIONS`); its start-up value, checked.

    :raises ConfigError: naming the node, the option and why its value is unusable.
    """
    try:
        return spec.validate(node.declare_parameter(spec.name, spec.default, descriptor(spec)).value)
    except ParameterException as exc:
        reason = str(exc).split('Reason: ', 1)[-1].rsplit(': ', 1)[0]
        raise ConfigError(f'{node.get_name()}: {spec.name}: {reason}') from None
    except ValueError as exc:
        raise ConfigError(f'{node.get_name()}: {spec.name} {exc}') from None
def declare_authentication(node: Node) -> auth.Authenticator | None:
    """Declare ``auth_key_file`` (read-only) and return the run's key from it, or from ``HSV_AUTH_KEY_FILE``.

    ``None`` (both empty): the node runs unauthenticated (:mod:`hsv_ros.ros.auth`).

    :raises ConfigError: a key file that is unreadable, empty or readable by others (one line).
    """
    descriptor = ParameterDescriptor(
        description=f'File of the run\'s secret key (mode 0600): every message this node publishes carries its '
                    f'code, and it drops every input without one; empty: ${auth.ENV}, else unauthenticated.',
        read_only=True)
    path = node.declare_parameter(auth.PARAMETER, '', descriptor).value
    try:
        return auth.authenticator(auth.key_file(str(path)))
    except auth.AuthError as exc:
        raise ConfigError(f'{node.get_name()}: {exc}') from None


@runtime_checkable
class FinishingNode(Protocol):
    """A node that ends its process itself (the plant): when ``finished`` completes, with ``exit_code()``;
    ``over`` once its run is over (the plant may then wait for the recorder's word before it finishes)."""

    finished: Future
    over: bool
    abort_reason: str | None

    def exit_code(self) -> int: ...

    def interrupt(self, signum: int) -> None:
        """The run was stopped by ``signum`` before its end: say so."""


@runtime_checkable
class ClosingNode(Protocol):
    """A node with work of its own after its spin (the recorder finishing its file), done before the
    middleware's teardown and its deadline (:mod:`hsv_ros.ros.teardown`)."""

    def close(self) -> None:
        """Finish the node's own work; idempotent (``destroy_node`` calls it too)."""


def _never_destroyed(executor: object) -> None:
    """Keep a shut-down ``executor`` to the end of the process (one more reference, never given back).

    rclpy 7.1's EventsExecutor aborts the process in its destructor ("Destroying callback manager with
    callbacks remaining", SIGABRT) when a callback stayed registered, which a SIGTERM or SIGINT during its
    first entity update leaves behind: a plant stopped 3 ms after its start line exited -6 instead of 143 in
    4 of 80 tries here (2026-12-21), and in 5 of 80 with the executor kept until the interpreter's
    finalization. ``shutdown`` has already stopped it and unregistered what it tracks; the process is about
    to exit, so the destructor is not run at all (0 aborts in 240 tries; tests/test_nodes_process.py).
    """
    import ctypes

    ctypes.pythonapi.Py_IncRef(ctypes.py_object(executor))


#: Environment of a node that a supervisor started (``hsv sil``'s process engine): the supervisor's process id. A node
#: whose parent is no longer that process (the supervisor was killed: its SIGINT will never come) stops as on
#: SIGTERM, within :data:`SUPERVISOR_LOOK` s: the recorder finishes its file, and no node flies on, orphaned.
SUPERVISOR_ENV = 'HSV_SUPERVISOR_PID'
SUPERVISOR_LOOK = 0.5  #: s between two looks at the parent process (steady clock)


def _watch_supervisor(node: Node, interrupted: list[int]) -> None:
    """Stop the node as SIGTERM would once the supervisor of :data:`SUPERVISOR_ENV` is gone."""

    try:
        supervisor = int(os.environ.get(SUPERVISOR_ENV, ''))
    except ValueError:
        return

    def look() -> None:
        if os.getppid() != supervisor and not interrupted:
            interrupted.append(signal.SIGTERM)
            node.context.try_shutdown()  # what rclpy's signal handler does: the spin ends at a safe point

    node.create_timer(SUPERVISOR_LOOK, look, clock=Clock(clock_type=ClockType.STEADY_TIME))


def run(make_node: Callable[[], Node], args: list[str] | None = None, *, owns_run: bool = False) -> int:
    """Body of every node's ``main``: check the command line, init, build, spin on an EventsExecutor, shut down.

    The node may offer ``finished`` (an ``rclpy.task.Future``): spinning then ends when it
    completes and ``exit_code()`` gives the exit code (the node logs why it ended). No
    wait for acknowledgements before exit: on this machine a published sample is in
    the readers' queues when ``publish`` returns (shared memory, synchronous writes),
    while ``wait_for_all_acked`` waits for the writer's next heartbeat, up to 3 s.
    A bad start-up parameter, a missing or broken parameter file or an unknown key in an
    hsv section of one prints one line to stderr and gives :data:`EXIT_CONFIG`.

    After the spin a :class:`ClosingNode` finishes its own work; the middleware's teardown that
    follows (destroying the node and the DDS participant) has a deadline
    (:func:`hsv_ros.ros.teardown.arm`): past it the process ends with the code it already has.

    SIGINT and SIGTERM end the spin at a safe point: rclpy's handler shuts the context down
    and then calls the Python handler, which here only notes the signal (a KeyboardInterrupt
    could land inside a callback, where the EventsExecutor logs a FATAL). A signal during
    ``rclpy.init``, before rclpy's handler exists, is noted and stops the node before it is
    built. A node that serves (reference, controller, recorder) exits :data:`EXIT_OK`; the
    node that ``owns_run`` (the plant) exits ``128 + signal`` (130, 143) when the run had not
    ended, after its ``interrupt(signum)`` said so.

    :return: the process exit code.
    """
    interrupted: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: interrupted.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    code = EXIT_OK
    try:
        check_command_line(args)
        try:
            init(args)
        except (_rclpy.RCLError, _rclpy.RCLInvalidROSArgsError, _rclpy.UnknownROSArgsError) as exc:
            # rcl's text ends with where in rcl it failed: ", at /project/src/...".
            raise ConfigError(f'invalid ROS arguments: {str(exc).splitlines()[0].split(", at /")[0]}') from None
        if interrupted:  # a signal before rclpy's own handler was in place (rclpy.init takes ~0.1 s)
            raise ExternalShutdownException()
        try:
            node = make_node()
        except ConfigError:
            raise
        except Exception:
            # A signal during construction shuts the context down under the constructor's
            # feet (the node is in the graph before its publishers exist): that is a stop.
            if rclpy.ok():
                raise
            raise ExternalShutdownException() from None
        _watch_supervisor(node, interrupted)
        executor = EventsExecutor()
        executor.add_node(node)
        finished = node.finished if isinstance(node, FinishingNode) else None
        if interrupted or not rclpy.ok():  # a signal since the node was made: its context may have been shut down
            raise ExternalShutdownException()  # before the executor existed, which then never says so
        try:
            spin_until(executor, until=Future() if finished is None else finished, slice_s=SPIN_SLICE)
        except ExternalShutdownException:
            raise
        except Exception:
            # A callback that a signal's shutdown of the context overtook (between its start
            # and its publish) fails with RCLError: that is a stop, not a crash.
            if rclpy.ok() and not interrupted:
                raise
            raise ExternalShutdownException() from None
        if isinstance(node, FinishingNode):
            code = node.exit_code()
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        code = EXIT_CONFIG
    except (KeyboardInterrupt, ExternalShutdownException):
        signum = interrupted[0] if interrupted else signal.SIGINT
        code = EXIT_OK
        if owns_run:
            if isinstance(node, FinishingNode) and node.over:
                code = node.exit_code()
            else:
                code = 128 + signum
                if isinstance(node, FinishingNode):
                    node.interrupt(signum)
    finally:
        if executor is not None:
            executor.shutdown()
            _never_destroyed(executor)
        if node is not None:
            failing = sys.exc_info()[1] is not None  # a crash on its way out: exit 1, as its traceback says
            if isinstance(node, ClosingNode):
                node.close()
            teardown.arm(1 if failing else code, node.get_name())
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code
