"""``hsv_controller_node``: the configured controller on topics (the I&I controller by default).

Holds the latest ``/hsv/state`` and ``/hsv/reference``; when both carry the same
stamp it steps the controller (:class:`hsv_ros.control.base.Controller`, chosen by
the parameter ``controller``) once and publishes ``/hsv/actuator_cmd`` and
``/hsv/controller/internals`` (the controller's ``INTERNALS``) with that stamp. A
state whose stamp was already answered (the plant asking again) gets the same
command again: the controller steps once per stamp. Gains in the controller's
``RUNTIME_GAINS`` may be changed while it runs.
"""
from __future__ import annotations

from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import JointState

from hsv_ros import components, signals
from hsv_ros.parameters import CONTROLLER, Config, specs_for
from hsv_ros.plant import PlantState
from hsv_ros.reference import Reference
from hsv_ros.ros import topics
from hsv_ros.ros.inputs import InputChecks
from hsv_ros.ros.messages import JointStateCodec
from hsv_ros.ros.node_params import declare_parameters, non_defaults, run, user_overrides


class ControllerNode(InputChecks, Node):
    """The configured controller between the state/reference and command topics.

    :ivar rejected: messages refused (malformed, non-finite, stamp going back).
    :ivar steps: controller steps taken (one per stamp).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(CONTROLLER, **user_overrides(CONTROLLER, [s.name for s in specs_for(CONTROLLER)], kwargs))
        self.config = declare_parameters(self, CONTROLLER, self._apply)
        self.controller = components.make_controller(self.config)
        self.rejected = 0
        self.steps = 0
        self._state: PlantState | None = None
        self._state_ns = -1
        self._ref: Reference | None = None
        self._ref_ns = -1
        self._stepped_ns = -1
        self._state_codec = JointStateCodec()
        self._reference_codec = JointStateCodec()
        self._command_codec = JointStateCodec(topics.COMMAND.signals)
        self._internals_codec = JointStateCodec(self.controller.INTERNALS)
        self._command_bytes = self._internals_bytes = b''
        self._cmd_pub = self.create_publisher(JointState, topics.COMMAND.name, topics.COMMAND.qos)
        self._int_pub = self.create_publisher(JointState, topics.INTERNALS.name, topics.INTERNALS.qos)
        self.create_subscription(JointState, topics.STATE.name, self._on_state, topics.STATE.qos, raw=True)
        self.create_subscription(JointState, topics.REFERENCE.name, self._on_reference, topics.REFERENCE.qos,
                                 raw=True)
        changed = non_defaults(self.config, CONTROLLER)
        self.get_logger().info(f'I&I controller at {self.config.control_rate_hz:g} Hz: '
                               + (f'differs from the defaults: {changed}' if changed else 'default gains'))

    def _apply(self, config: Config, changed: dict[str, Any]) -> None:
        self.config = config
        gains = {k: v for k, v in changed.items() if k in self.controller.RUNTIME_GAINS}
        if gains:
            self.controller.set_gains(**gains)
            self.get_logger().info('gains changed: ' + ', '.join(f'{k}={v:g}' for k, v in gains.items()))

    def _on_state(self, data: bytes) -> None:
        checked = self._checked(self._state_codec, data, signals.state_from, 'state')
        if checked is None:
            return
        ns, state = checked
        if ns <= self._state_ns:
            if ns == self._stepped_ns:
                self._publish()
            elif ns < self._state_ns:
                self._reject(f'state stamp {ns} ns goes back (last {self._state_ns} ns)')
            return
        self._state, self._state_ns = state, ns
        self._step()

    def _on_reference(self, data: bytes) -> None:
        checked = self._checked(self._reference_codec, data, signals.reference_from, 'reference')
        if checked is None:
            return
        ns, ref = checked
        if ns <= self._ref_ns:
            if ns < self._ref_ns:
                self._reject(f'reference stamp {ns} ns goes back (last {self._ref_ns} ns)')
            return
        self._ref, self._ref_ns = ref, ns
        self._step()

    def _step(self) -> None:
        """Step once when state and reference of a new stamp are both held."""
        ns, state, ref = self._state_ns, self._state, self._ref
        if ns != self._ref_ns or ns <= self._stepped_ns or state is None or ref is None:
            return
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
