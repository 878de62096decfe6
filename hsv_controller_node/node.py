"""``hsv_controller_node``: the configured controller on topics (the I&I controller by default).

Holds the ``/hsv/state`` (with ``use_navigation``: ``/hsv/navigation``, the navigation node's estimate) and
``/hsv/reference`` samples not answered yet, by stamp;
when both of the next stamp are in it steps the controller
(:class:`hsv_ros.control.base.Controller`, chosen by the parameter ``controller``)
once and publishes ``/hsv/actuator_cmd`` and ``/hsv/controller/internals`` (the
controller's ``INTERNALS``) with that stamp. A state whose stamp was already
answered (the plant asking again) gets the same command again: the controller steps
once per stamp. Every input is checked (:mod:`hsv_ros.ros.inputs`): a conflicting
sample stops the node with exit code 1. Gains in the controller's ``RUNTIME_GAINS``
may be changed while it runs (unless ``allow_runtime_changes`` is false); a change acts
from the next stamp the controller steps, and is published with that stamp on
``/hsv/parameter_changes`` (:mod:`hsv_ros.ros.parameter_changes`).

Once a second it reports on ``/diagnostics`` (:mod:`hsv_ros.ros.diagnostics`): steps per
second, refused samples by reason, plant and reference present or not, foreign publishers.
"""
from __future__ import annotations

from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import JointState

from hsv_ros import components, signals
from hsv_ros.configuration import Config, specs_for
from hsv_ros.control.registry import controller_class
from hsv_ros.parameters import CONTROLLER, USE_NAVIGATION, ConfigError
from hsv_ros.ros import topics
from hsv_ros.ros.diagnostics import Diagnostics, Health
from hsv_ros.ros.inputs import REPEAT, TAKEN, Input, InputChecks
from hsv_ros.ros.node_params import declare_option, declare_parameters, non_defaults, run, user_overrides
from hsv_ros.ros.parameter_changes import ParameterChanges

MAX_PENDING = 100  #: samples waiting for their other half, per topic; the oldest goes first


class ControllerNode(InputChecks, Node):
    """The configured controller between the state/reference and command topics.

    Inputs are checked by :class:`~hsv_ros.ros.inputs.InputChecks`: a conflicting second
    state or reference for a stamp stops the node (exit 1); a new plant run resets the
    controller (estimates to zero, filters) as if it were new.

    :ivar rejected: messages refused (too big, malformed, non-finite, stamp going back or too far ahead).
    :ivar steps: controller steps taken (one per stamp).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(CONTROLLER, **user_overrides(CONTROLLER, [s.name for s in specs_for(CONTROLLER)], kwargs))
        self.changes = ParameterChanges(self)  # a change acts from the next stamp stepped
        self.config = declare_parameters(self, CONTROLLER, self._apply, self.changes)
        if getattr(controller_class(self.config.controller), 'NEEDS_UNCERTAINTY_CASE', False) \
                and not self.config.oracle_case:
            raise ConfigError(f'controller {self.config.controller} needs oracle_case: the uncertainty case the '
                              'plant flies (this node cannot see the plant\'s uncertainty_case)')
        state = topics.NAVIGATION if declare_option(self, USE_NAVIGATION) else topics.STATE  # what it reads
        self._init_checks((state.name, signals.TOPIC_REFERENCE))
        period = self.config.control_period_ns
        self._state = Input(state.name, 'state', signals.state_from, period)
        self._ref = Input(signals.TOPIC_REFERENCE, 'reference', signals.reference_from, period)
        self._reset()
        self._command_codec = self._codec(topics.COMMAND.name, topics.COMMAND.signals)
        self._internals_codec = self._codec(topics.INTERNALS.name, self.controller.INTERNALS)
        self._cmd_pub = self.create_publisher(JointState, topics.COMMAND.name, topics.COMMAND.qos)
        self._int_pub = self.create_publisher(JointState, topics.INTERNALS.name, topics.INTERNALS.qos)
        self.create_subscription(JointState, state.name, self._on_state, state.qos, raw=True)
        self.create_subscription(JointState, topics.REFERENCE.name, self._on_reference, topics.REFERENCE.qos,
                                 raw=True)
        self._diagnostics = Diagnostics(self, (state.name, signals.TOPIC_REFERENCE),
                                        lambda _dt: Health(self.steps), 'steps')
        changed = non_defaults(self.config, CONTROLLER)
        title = getattr(type(self.controller), 'TITLE', f'controller {self.config.controller!r}')
        self.get_logger().info(f'{title} at {self.config.control_rate_hz:g} Hz: '
                               + (f'differs from the defaults: {changed}' if changed else 'default gains'))

    def _reset(self) -> None:
        """A new run: a fresh controller (run-time gains kept), no input, nothing answered."""
        self.controller = components.make_controller(self.config)
        self.steps = 0
        self._state.reset()
        self._ref.reset()
        self._stepped_ns = -1
        self._pending: dict[str, dict[int, Any]] = {self._state.topic: {}, signals.TOPIC_REFERENCE: {}}
        self._command_bytes = self._internals_bytes = b''

    def _apply(self, config: Config, changed: dict[str, Any]) -> None:
        self.config = config
        gains = {k: v for k, v in changed.items() if k in self.controller.RUNTIME_GAINS}
        if gains:
            self.controller.set_gains(**components.scaled_gains(type(self.controller), config, gains))

    def _on_state(self, data: bytes) -> None:
        taken = self._take(self._state, data)
        if taken is TAKEN:
            self._hold(self._state)
        elif taken is REPEAT and self._state.ns == self._stepped_ns:
            self._publish()  # the plant asking again

    def _on_reference(self, data: bytes) -> None:
        if self._take(self._ref, data) is TAKEN:
            self._hold(self._ref)

    def _hold(self, inp: Input) -> None:
        """Keep a new sample until its stamp is stepped; step every stamp whose state and reference are in.

        In lock-step the plant publishes a state only once the previous one is answered,
        so at most one stamp waits; in free-run a late reference leaves states waiting.
        """
        states, refs = self._pending[self._state.topic], self._pending[signals.TOPIC_REFERENCE]
        mine, other = (states, refs) if inp is self._state else (refs, states)
        mine[inp.ns] = inp.value
        # Lock-step's two cases, without the general bookkeeping below (a sample taken is newer than every one
        # stepped, so nothing pending needs deleting): the first half of a stamp waits; the second steps it.
        if not other and len(mine) <= MAX_PENDING:
            return
        if len(other) == len(mine) == 1 and inp.ns in other:
            self._step(inp.ns, states.pop(inp.ns), refs.pop(inp.ns))
            return
        for ns in sorted(ns for ns in states if ns in refs):
            self._step(ns, states[ns], refs[ns])
        for pending in (states, refs):
            for ns in [ns for ns in pending if ns <= self._stepped_ns]:
                del pending[ns]
            while len(pending) > MAX_PENDING:  # the other half never came (no reference node, say)
                del pending[min(pending)]

    def _step(self, ns: int, state: Any, ref: Any) -> None:
        """Step once for stamp ``ns`` and publish the command and internals."""
        self.changes.acts_from(ns)
        out = self.controller.step(state, ref)
        self._stepped_ns = ns
        self.steps += 1
        self._command_bytes = self._command_codec.encode(ns, signals.command_values(out.command))
        self._internals_bytes = self._internals_codec.encode(ns, out.internal_values())
        self._publish()

    def _publish(self) -> None:
        self._cmd_pub.publish(self._command_bytes)
        self._int_pub.publish(self._internals_bytes)


def main(args: list[str] | None = None) -> int:
    """Run the controller node until SIGINT/SIGTERM; exit code 2 on a bad parameter."""
    return run(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
