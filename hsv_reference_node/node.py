"""``hsv_reference_node``: prefilters and the altitude-to-FPA law (3) on topics.

Answers every ``/hsv/state`` with ``/hsv/reference`` of the same stamp (every ``/hsv/navigation``, the
navigation node's estimate, with ``use_navigation``). The
generator is built at start-up and started on the first state (at rest at its ``V, h``,
or with ``bumpless_start`` from its rates and flight-path angle too), with the targets
``V + V_step, h + h_step``; a ``/hsv/setpoint`` (``h_cmd, V_cmd``, absolute)
replaces the targets at run time. A state whose stamp was already answered (the
plant asking again) gets the same reference again: the generator steps once per stamp.
Every state is checked (:mod:`hsv_ros.ros.inputs`): a conflicting one stops the node
(exit code 1); a new plant run rebuilds the generator as if the node were new.

Setpoints are taken from any publisher: ``ros2 topic pub`` (VOLATILE, matched by a
VOLATILE subscription only) and one that keeps its last setpoint for late joiners
(TRANSIENT_LOCAL, whose kept sample only a TRANSIENT_LOCAL subscription gets), so the
node subscribes with both; a TRANSIENT_LOCAL publisher's setpoint then arrives twice,
and a message equal to the last one is a repeat, not a new setpoint. In an
authenticated run (:mod:`hsv_ros.ros.auth`) a setpoint with a wrong code is dropped;
one without a code (``ros2 topic pub``) is taken unless ``require_setpoint_auth`` is true.

Once a second it reports on ``/diagnostics`` (:mod:`hsv_ros.ros.diagnostics`): references
per second, refused samples by reason, the plant present or not, foreign publishers.
"""
from __future__ import annotations

from typing import Any

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hsv_ros import components, signals
from hsv_ros.configuration import specs_for
from hsv_ros.parameters import REFERENCE, REQUIRE_SETPOINT_AUTH, USE_NAVIGATION
from hsv_ros.reference import ReferenceGenerator
from hsv_ros.ros import auth, topics
from hsv_ros.ros.diagnostics import Diagnostics, Health
from hsv_ros.ros.inputs import REPEAT, TAKEN, Input, InputChecks
from hsv_ros.ros.messages import JointStateCodec
from hsv_ros.ros.node_params import declare_option, declare_parameters, non_defaults, run, user_overrides
from hsv_ros.ros.parameter_changes import ParameterChanges


class ReferenceNode(InputChecks, Node):
    """:class:`~hsv_ros.reference.ReferenceGenerator` driven by the state topic.

    :ivar generator: built (its filters discretised) at start-up, started on the first state.
    :ivar started: the first state has arrived.
    :ivar rejected: messages refused (malformed, non-finite, stamp going back).
    :ivar targets: the raw ``(V_cmd, h_cmd)`` targets in force, once known.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(REFERENCE, **user_overrides(REFERENCE, [s.name for s in specs_for(REFERENCE)], kwargs))
        self.changes = ParameterChanges(self)  # a change (only use_sim_time may change) acts from the next stamp
        self.config = declare_parameters(self, REFERENCE, changes=self.changes)
        state = topics.NAVIGATION if declare_option(self, USE_NAVIGATION) else topics.STATE  # what it reads
        self._init_checks((state.name,))
        self._state = Input(state.name, 'state', signals.state_from, self.config.control_period_ns)
        self._setpoint: tuple[float, float] | None = None  # targets of the last setpoint received
        self.require_setpoint_auth = bool(declare_option(self, REQUIRE_SETPOINT_AUTH))
        self._reset()
        self._reference_codec = self._codec(topics.REFERENCE.name, topics.REFERENCE.signals)
        self._setpoint_codec = JointStateCodec()
        self._pub = self.create_publisher(JointState, topics.REFERENCE.name, topics.REFERENCE.qos)
        self.create_subscription(JointState, state.name, self._on_state, state.qos, raw=True)
        self._last_setpoint = b''
        # The TRANSIENT_LOCAL one would warn of every VOLATILE publisher ("no messages will be
        # received"), which the VOLATILE one does receive: only the other one may warn.
        quiet = SubscriptionEventCallbacks(use_default_callbacks=False)
        self.create_subscription(JointState, topics.SETPOINT.name, self._on_setpoint, topics.SETPOINT.qos,
                                 event_callbacks=quiet, raw=True)
        self.create_subscription(JointState, topics.SETPOINT.name, self._on_setpoint, topics.SETPOINT_VOLATILE,
                                 raw=True)
        self.answered = 0  #: references published (repeats for a state asked again included)
        self._diagnostics = Diagnostics(self, (state.name,), lambda _dt: Health(self.answered), 'references')
        c = self.config
        changed = non_defaults(c, REFERENCE, exclude=('V_step', 'h_step'))
        self.get_logger().info(f'reference at {c.control_rate_hz:g} Hz: steps of V {c.V_step:+g} m/s and '
                               f'h {c.h_step:+g} m from the first state; '
                               + (f'differs from the defaults: {changed}' if changed else 'default prefilters and (3)'))

    def _reset(self) -> None:
        """A new run: a new generator, started on the next state (setpoint targets kept)."""
        self.generator: ReferenceGenerator = components.make_reference(self.config)
        self.started = False
        self.targets = self._setpoint
        self._state.reset()
        self._reference_bytes = b''

    def _on_state(self, data: bytes) -> None:
        taken = self._take(self._state, data)
        if taken is REPEAT:
            self._pub.publish(self._reference_bytes)  # the plant asking again
            self.answered += 1
        if taken is not TAKEN:
            return
        state = self._state.value
        if not self.started:
            components.start_reference(self.generator, self.config, state, self.targets)
            self.started = True
            self.targets = (self.generator.V_cmd, self.generator.h_cmd)
        self.changes.acts_from(self._state.ns)
        ref = self.generator.step(state)
        self._reference_bytes = self._reference_codec.encode(self._state.ns, signals.reference_values(ref))
        self._pub.publish(self._reference_bytes)
        self.answered += 1

    def _on_setpoint(self, data: bytes) -> None:
        # Setpoints come from an operator or a scenario, not on sim time: their stamp is not checked.
        if data == self._last_setpoint:
            return  # the same sample through the second subscription
        self._last_setpoint = data
        if self.auth is not None:
            reason = self.auth.check(topics.SETPOINT.name, data)
            if reason == auth.BAD_CODE or (reason is not None and self.require_setpoint_auth):
                self._drop(topics.SETPOINT.name, 'setpoint', reason)
                return
        try:
            _ns, names, values = self._setpoint_codec.decode(data)
            self.targets = self._setpoint = signals.setpoint_from(names, values)
        except ValueError as exc:  # SignalError included
            self._reject(f'bad setpoint: {exc}')
            return
        if self.started:
            self.generator.set_targets(*self.targets)
        self.get_logger().info(f'new targets: V_cmd {self.targets[0]:g} m/s, h_cmd {self.targets[1]:g} m')

def main(args: list[str] | None = None) -> int:
    """Run the reference node until SIGINT/SIGTERM; exit code 2 on a bad parameter."""
    return run(ReferenceNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
