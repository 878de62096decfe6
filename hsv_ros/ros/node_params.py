"""What every hsv node shares: parameters from the one table, checked twice, and ``main``.

Parameters are declared from :func:`hsv_ros.parameters.specs_for` with a
``ParameterDescriptor`` (description, read-only, range), so ``ros2 param describe``
shows what the table says. Values are checked with :meth:`ParamSpec.validate` at
start-up (a bad value is a :class:`~hsv_ros.parameters.ConfigError` naming it) and
at run time (an on-set callback rejects it with the reason); accepted run-time
changes reach the node through an ``apply`` callback.
"""
from __future__ import annotations

import math
import signal
import sys
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

from hsv_ros import parameters
from hsv_ros.parameters import SPEC_BY_NAME, Config, ConfigError, ParamSpec
from hsv_ros.ros.spin import spin_until

#: Exit codes of the node executables.
EXIT_OK, EXIT_ABORTED, EXIT_CONFIG = 0, 1, 2
SPIN_SLICE = 1.0  #: s a node's executor waits for its end at a time


def _constraints(spec: ParamSpec) -> str:
    parts = []
    if spec.positive:
        parts.append('> 0')
    if spec.low is not None:
        parts.append(f'>= {spec.low}')
    if spec.high is not None:
        parts.append(f'<= {spec.high}')
    if spec.choices:
        parts.append('one of ' + ', '.join(spec.choices))
    return ', '.join(parts)


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of one table entry (range only where the table has bounds)."""
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only,
                            additional_constraints=_constraints(spec))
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
                       apply: Callable[[Config, dict[str, Any]], None] | None = None) -> Config:
    """Declare the parameters of ``section`` (plus the common ones) and return the node's configuration.

    After declaration an on-set callback validates every change with the table and a
    post-set callback passes accepted changes of our parameters to ``apply``.

    :param node: the node declaring them.
    :param section: a node name of :mod:`hsv_ros.parameters` (``hsv_plant_node`` ...).
    :param apply: called with the new configuration and ``{name: value}`` of the
        accepted run-time changes.
    :return: the declared parameters' values over the defaults, validated.
    :raises ConfigError: naming the node, the parameter and why its start-up value is unusable.
    """
    where = node.get_name()
    values: dict[str, Any] = {}
    for spec in parameters.specs_for(section):
        try:
            value = node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
        except ParameterException as exc:
            reason = str(exc).split('Reason: ', 1)[-1].rsplit(': ', 1)[0]
            raise ConfigError(f'{where}: {spec.name}: {reason}') from None
        try:
            values[spec.name] = spec.validate(value)
        except ValueError as exc:
            raise ConfigError(f'{where}: {spec.name} {exc}') from None
    current = [Config.of(values, where)]

    def check(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            spec = SPEC_BY_NAME.get(p.name)
            if spec is None or p.name not in values:
                continue
            try:
                spec.validate(p.value)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=f'{p.name} {exc}')
        return SetParametersResult(successful=True)

    def changed(params: list[Parameter]) -> None:
        ours = {p.name: SPEC_BY_NAME[p.name].validate(p.value) for p in params if p.name in values}
        if ours:
            current[0] = current[0].replace(**ours)
            if apply is not None:
                apply(current[0], ours)

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(changed)
    return current[0]


@runtime_checkable
class FinishingNode(Protocol):
    """A node that ends its process itself (the plant): when ``finished`` completes, with ``exit_code()``."""

    finished: Future
    abort_reason: str | None

    def exit_code(self) -> int: ...


def run(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Body of every node's ``main``: init, build, spin on an EventsExecutor, shut down.

    The node may offer ``finished`` (an ``rclpy.task.Future``): spinning then ends when it
    completes and ``exit_code()`` gives the exit code (an ``abort_reason`` is printed). No
    wait for acknowledgements before exit: on this machine a published sample is in
    the readers' queues when ``publish`` returns (shared memory, synchronous writes),
    while ``wait_for_all_acked`` waits for the writer's next heartbeat, up to 3 s.
    A bad start-up parameter prints one line to stderr and gives :data:`EXIT_CONFIG`.

    SIGINT and SIGTERM give :data:`EXIT_OK`: rclpy's handler shuts the context down and
    then calls Python's SIGINT handler, whose KeyboardInterrupt would land wherever Python
    is, possibly inside a callback (the EventsExecutor then logs a FATAL); with a Python
    handler that only notes it SIGINT ends the spin at a safe point, as SIGTERM does. A
    SIGINT during ``rclpy.init``, before rclpy's handler exists, is noted and stops the
    node before it is built (it used to be lost, and the node ran on).

    :return: the process exit code.
    """
    interrupted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: interrupted.append(signum))
    rclpy.init(args=args)
    node = None
    executor = None
    code = EXIT_OK
    try:
        if interrupted:  # a Ctrl-C before rclpy's own handler was in place (rclpy.init takes ~0.1 s)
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
        executor = EventsExecutor()
        executor.add_node(node)
        finished = node.finished if isinstance(node, FinishingNode) else None
        try:
            spin_until(executor, until=Future() if finished is None else finished, slice_s=SPIN_SLICE)
        except Exception:
            # A callback that a signal's shutdown of the context overtook (between its start
            # and its publish) fails with RCLError: that is a stop, not a crash.
            if rclpy.ok():
                raise
            raise ExternalShutdownException() from None
        if isinstance(node, FinishingNode):
            code = node.exit_code()
            if node.abort_reason:
                print(f'{node.get_name()}: aborted: {node.abort_reason}', file=sys.stderr)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        code = EXIT_CONFIG
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_OK
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGINT, previous)
    return code
