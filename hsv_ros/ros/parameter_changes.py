"""Run-time parameter changes as data: refused unless the run allows them, else logged and published with their stamp.

A parameter change of a running node (``ros2 param set``, another node through the
parameter service, a live view) changes the flight from some control period on. So
that the run says so and a verification can repeat it (:mod:`hsv_sil.verify`):

- a node whose ``allow_runtime_changes`` is false (``hsv sil`` without
  ``--allow-runtime-changes``: a SIL run is an experiment) refuses every change, with
  that reason, and logs the refusal (:func:`refusal`);
- otherwise every accepted change is logged at once (old and new value) and, once the
  stamp from which it acts is known, published on
  :data:`~hsv_ros.ros.topics.PARAMETER_CHANGES` as an ``rcl_interfaces/msg/ParameterEvent``
  (``stamp``: the simulation time from which it acts; ``node``: the node;
  ``changed_parameters``: the new values) and logged again with that stamp
  (:class:`ParameterChanges`). The recorder records the topic like any other, and the
  plant reports what it heard in its outcome line.

When a change acts: controller and reference step once per stamp, so their changes act
from the next stamp they step (the node calls :meth:`ParameterChanges.acts_from` before
it steps); the plant's run-time parameters (timeouts, real-time factor, policies) act at
once, from the stamp of the state it is on. A change the node accepted but that never
acted (the run ended first) is logged, not published.

rclpy does not say who asked for a change, and anybody on the domain can publish on the
topic. In an authenticated run (:mod:`hsv_ros.ros.auth`) every change carries its code: the
event's ``node`` is ``<node's name> hmac:<hex>``, the code over the topic and the event's stamp,
node name and parameters (:func:`sign`); the plant and the recorder drop a change without
the run's code (:func:`check`), so only the run's own changes are reported and recorded.
Unauthenticated, a forged record is as credible as a real one (docs/faults.md).
"""
from __future__ import annotations

import hmac
import json
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterEvent
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.serialization import deserialize_message

from hsv_ros.ros.auth import BAD_CODE, PREFIX, UNAUTHENTICATED, Signer
from hsv_ros.ros.topics import PARAMETER_CHANGES

SHOWN = 5  #: changes an outcome line spells out; the others are counted


@dataclass(frozen=True)
class Change:
    """One published change: the stamp from which it acts, the node's name, the new values."""

    stamp_ns: int
    node: str
    values: dict[str, Any]

    def __str__(self) -> str:
        values = ', '.join(f'{k}={v!r}' for k, v in self.values.items())
        return f'{self.node} {values} from t={self.stamp_ns * 1e-9:.3f} s'


def value_of(value: Any) -> Any:
    """The Python value of an ``rcl_interfaces/ParameterValue``.

    :raises ValueError: a type it does not know (rclpy raises ``RuntimeError``: a well-formed message may say any).
    """
    try:
        return parameter_value_to_python(value)
    except RuntimeError as exc:
        raise ValueError(f'not a parameter change: {exc}') from None


def from_message(msg: ParameterEvent) -> Change:
    """The change a ``ParameterEvent`` of the topic says (the node's name without its namespace or code).

    :raises ValueError: a parameter value of a type rclpy does not know.
    """
    return Change(msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec, msg.node.split(' ', 1)[0].rsplit('/', 1)[-1],
                  {p.name: value_of(p.value) for p in msg.changed_parameters})


def _signed_text(event: ParameterEvent, node: str) -> bytes:
    """What the code of ``event`` covers: stamp, node and every parameter's name, type and value, as text (the
    CDR bytes of a message rclpy serializes hold uninitialised padding: not the same twice)."""
    def parameters(msgs: Iterable[Any]) -> list[list[Any]]:
        return [[p.name, p.value.type, repr(value_of(p.value))] for p in msgs]
    return json.dumps([event.stamp.sec, event.stamp.nanosec, node, parameters(event.new_parameters),
                       parameters(event.changed_parameters), parameters(event.deleted_parameters)]).encode()


def sign(event: ParameterEvent, signer: Signer) -> ParameterEvent:
    """``event`` with its code after the node's name: ``<name> hmac:<hex>`` (node names have no spaces)."""
    event.node = f'{event.node} {signer.code(_signed_text(event, event.node)).decode()}'
    return event


def check(event: ParameterEvent, signer: Signer) -> str | None:
    """``None`` if ``event`` carries the right code (:func:`sign`), else why not (``auth``'s reasons).

    :raises ValueError: a parameter value of a type rclpy does not know.
    """
    name, _, code = event.node.partition(' ')
    if not code.startswith(PREFIX.decode()):
        return UNAUTHENTICATED
    return None if hmac.compare_digest(signer.code(_signed_text(event, name)), code.encode()) else BAD_CODE


def event(data: bytes) -> ParameterEvent:
    """The serialized ``ParameterEvent`` ``data``.

    :raises ValueError: bytes that are not one.
    """
    try:
        return deserialize_message(data, ParameterEvent)
    except Exception as exc:  # Fast CDR's exceptions reach Python as several types
        raise ValueError(f'not a ParameterEvent ({type(exc).__name__}: {exc})'.splitlines()[0]) from None


def decode(data: bytes) -> Change:
    """The change in a serialized ``ParameterEvent``.

    :raises ValueError: bytes that are not one, or a parameter value of a type rclpy does not know.
    """
    return from_message(event(data))


def summary(changes: Iterable[Change], count: int) -> str:
    """``N parameter change(s): <the first few>[; and M more]`` (``''`` for none)."""
    shown = [str(c) for c in list(changes)[:SHOWN]]
    if not count:
        return ''
    more = f'; and {count - len(shown)} more' if count > len(shown) else ''
    return f'{count} parameter change{"s" if count != 1 else ""}: {"; ".join(shown)}{more}'


def refusal(node: Node) -> str:
    """Why ``node`` refuses a change, logged (each refusal: nobody else would hear of it)."""
    reason = (f'{node.get_name()}: run-time parameter changes are not allowed in this run '
              '(allow_runtime_changes is false; hsv sil --allow-runtime-changes allows them)')
    node.get_logger().warning(f'refused a parameter change: {reason}')
    return reason


class ParameterChanges:
    """The accepted run-time changes of one node: logged, then published with the stamp from which they act.

    :param node: the node (it publishes on :data:`~hsv_ros.ros.topics.PARAMETER_CHANGES`).
    :param now: for a node whose changes act at once (the plant): the stamp it is on (ns).
        Without it, changes wait for :meth:`acts_from`.
    """

    def __init__(self, node: Node, now: Callable[[], int] | None = None) -> None:
        self._node = node
        self._now = now
        self._pub = node.create_publisher(ParameterEvent, PARAMETER_CHANGES.name, PARAMETER_CHANGES.qos)
        self._pending: dict[str, Parameter] = {}
        self.published = 0  #: changes published so far

    def accepted(self, params: Iterable[Parameter], before: Mapping[str, Any]) -> None:
        """Changes the node accepted (``before``: old values by name, where known): log, and publish if they act now."""
        params = list(params)
        if not params:
            return
        self._pending.update((p.name, p) for p in params)
        text = ', '.join(f'{p.name} {before[p.name]!r} -> {p.value!r}' if p.name in before else f'{p.name}={p.value!r}'
                         for p in params)
        if self._now is None:
            self._node.get_logger().info(f'parameter change: {text}; acts from the next step')
        else:
            self._publish(self._now(), f'parameter change: {text}')

    def acts_from(self, stamp_ns: int) -> None:
        """The node steps ``stamp_ns`` now: every change still pending acts from it (publish and log)."""
        if self._pending:
            self._publish(stamp_ns, 'parameter change acts: ' + ', '.join(
                f'{p.name}={p.value!r}' for p in self._pending.values()))

    def _publish(self, stamp_ns: int, text: str) -> None:
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        event = ParameterEvent(stamp=Time(sec=sec, nanosec=nanosec), node=self._node.get_fully_qualified_name(),
                               changed_parameters=[p.to_parameter_msg() for p in self._pending.values()])
        run_key = getattr(self._node, 'auth', None)  # the node's (hsv_ros.ros.inputs.InputChecks), if keyed
        self._pub.publish(event if run_key is None else sign(event, run_key.signer(PARAMETER_CHANGES.name)))
        self.published += 1
        self._node.get_logger().info(f'{text} from t={stamp_ns * 1e-9:.3f} s (stamp {stamp_ns} ns)')
        self._pending = {}
