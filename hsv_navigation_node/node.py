"""``hsv_navigation_node``: the navigation filter (:mod:`hsv_ros.navigation`) between the measurement and the
reference and controller.

Answers every ``/hsv/state`` (the measurement) with ``/hsv/navigation`` of the same stamp: the filter's
estimate in ``/hsv/state``'s layout, the sensor-error and model-error estimates, the innovations and their
normalised square (:data:`hsv_ros.signals.NAVIGATION`); reference and controller read it instead of the
measurement (their option ``use_navigation``). The filter of stamp ``t_k`` takes the command the plant flew
from ``t_{k-1}`` to ``t_k``, so the node steps ``t_k`` once it holds both ``state(t_k)`` and
``actuator_cmd(t_{k-1})`` (the first state of a run needs no command): in lock-step the plant publishes
``state(t_k)`` only after that command, whatever order the two reach this node in, and the filter steps
exactly as in the direct engine (:func:`hsv_ros.simulation.fly`: plant, then navigation, then reference and
controller). When ``state(t_{k+1})`` comes first (a plant that held its last command after a timeout, or a
free run), ``t_k`` is filtered with the last command it has. A state whose stamp was already answered (the
plant asking again) gets the same estimate again: the filter steps once per stamp.

Its parameters are the plant's of the filter's model (:data:`MODEL`: the sensor model, actuators, plant
integration and ``navigation_*``): it reads them from the ``hsv_plant_node`` section of a parameter file and
from ``-p hsv_plant_node:name:=value`` rules, as well as from its own (the filter is built from what the plant
flies). Every input is checked (:mod:`hsv_ros.ros.inputs`, signed in an authenticated run): a conflicting one
ends the node (exit code 1), as does the filter's divergence (:func:`hsv_ros.navigation.diverged`), which
ends the run as it ends a direct one (in one process the run's record is then the direct engine's; as
processes ``hsv sil`` says the navigation node ended it, and why); a new plant run starts a new filter,
aligned as in the direct engine. Once a second it reports on ``/diagnostics`` (:mod:`hsv_ros.ros.diagnostics`):
estimates per second, refused samples, the NIS.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hsv_ros import components, navigation, sensors, signals
from hsv_ros.configuration import specs_for
from hsv_ros.control import ActuatorCommand
from hsv_ros.parameters import COMMON, NAVIGATION, PLANT, ConfigError
from hsv_ros.ros import topics
from hsv_ros.ros.diagnostics import Diagnostics, Health
from hsv_ros.ros.inputs import REPEAT, TAKEN, Input, InputChecks
from hsv_ros.ros.node_params import declare_parameters, non_defaults, run, user_overrides
from hsv_ros.ros.parameter_changes import ParameterChanges

#: The components of the plant's table whose parameters the filter is built from
#: (:func:`hsv_ros.navigation.parameters`).
MODEL = ('actuators', 'plant', 'sensors', 'navigation')
MAX_PENDING = 100  #: commands kept for states still to come; the oldest goes first


def _measured(_t: float, names: Sequence[str], values: Sequence[float]) -> tuple[float, ...]:
    """The measured signals of a state, in ``/hsv/state``'s order (checked)."""
    return tuple(signals.lookup(names, values, signals.STATE))


class NavigationNode(InputChecks, Node):
    """:class:`~hsv_ros.navigation.Navigation` between ``/hsv/state`` and ``/hsv/navigation``.

    :ivar filter: the filter of the node's configuration, new for every run of the plant.
    :ivar steps: estimates published (one per stamp).
    """

    def __init__(self, **kwargs: Any) -> None:
        names = [s.name for s in specs_for(PLANT) if s.section == COMMON or s.owner in MODEL]
        super().__init__(NAVIGATION, **user_overrides(NAVIGATION, names, kwargs, reads=PLANT))
        self.changes = ParameterChanges(self)  # a change (only use_sim_time may change) acts from the next stamp
        self.config = declare_parameters(self, PLANT, changes=self.changes, owners=MODEL)
        if not navigation.is_on(self.config):
            raise ConfigError(f'{NAVIGATION}: navigation is none here (navigation {self.config.navigation}, '
                              f'sensor_profile {self.config.sensor_profile}): there is no filter to fly '
                              '(navigation:=ekf)')
        self._init_checks((signals.TOPIC_STATE, signals.TOPIC_COMMAND))
        period = self.period_ns = self.config.control_period_ns
        self._state = Input(signals.TOPIC_STATE, 'state', _measured, period)
        self._command = Input(signals.TOPIC_COMMAND, 'command', signals.command_from, period)
        self._reset()
        self._estimate_codec = self._codec(topics.NAVIGATION.name, topics.NAVIGATION.signals)
        self._pub = self.create_publisher(JointState, topics.NAVIGATION.name, topics.NAVIGATION.qos)
        self.create_subscription(JointState, topics.STATE.name, self._on_state, topics.STATE.qos, raw=True)
        self.create_subscription(JointState, topics.COMMAND.name, self._on_command, topics.COMMAND.qos, raw=True)
        self._diagnostics = Diagnostics(self, (signals.TOPIC_STATE, signals.TOPIC_COMMAND), self._health,
                                        'estimates')
        changed = non_defaults(self.config, PLANT, exclude=[s.name for s in specs_for(PLANT) if s.owner not in MODEL])
        self.get_logger().info(f'navigation {self.config.navigation} at {self.config.control_rate_hz:g} Hz, '
                               f'{int(self.filter.p[navigation.N_DELAY])} periods behind the samples; '
                               + (f'differs from the defaults: {changed}' if changed else 'default filter'))

    def _reset(self) -> None:
        """A new run: a new filter, no input, nothing answered."""
        self.filter = navigation.Navigation(self.config)
        # The alignment before t_0 (navigation.align) on the sensor model of the vehicle held at its initial
        # state: the draws and that state are the plant's parameters (the plant publishes nothing before t_0).
        # The initial output depends on the initial state and the actuators only, which the node reads.
        held = self.filter.align(self.config, sensors.Sensor(self.config),
                                 components.make_plant(self.config).output().array())[1]
        self.steps = 0
        self._state.reset()
        self._command.reset()
        self._states: dict[int, tuple[float, ...]] = {}
        self._commands: dict[int, ActuatorCommand] = {}
        self._cmd = held  # the command the filter flew last: before t_0, the actuators held
        self._stepped_ns = -1
        self._estimate_bytes = b''

    def _on_state(self, data: bytes) -> None:
        taken = self._take(self._state, data)
        if taken is REPEAT and self._state.ns == self._stepped_ns:
            self._pub.publish(self._estimate_bytes)  # the plant asking again
        elif taken is TAKEN:
            self._states[self._state.ns] = self._state.value
            self._filter()

    def _on_command(self, data: bytes) -> None:
        if self._take(self._command, data) is TAKEN:
            self._commands[self._command.ns] = self._command.value
            self._filter()

    def _filter(self) -> None:
        """Step every waiting state whose command is in (see the module), in stamp order."""
        states, commands = self._states, self._commands
        while states and not self.over:
            ns = min(states)
            before = [c for c in commands if c < ns]
            if self._stepped_ns >= 0 and ns - self.period_ns not in commands and len(states) == 1:
                break  # its command is still to come
            if before:
                cmd = commands[max(before)]
                self._cmd[0], self._cmd[1] = cmd.delta_e_cmd, cmd.beta_cmd
            self._step(ns, states.pop(ns))
            for c in before:
                del commands[c]
        while len(commands) > MAX_PENDING:
            del commands[min(commands)]

    def _step(self, ns: int, measured: tuple[float, ...]) -> None:
        """Filter the state of stamp ``ns`` and publish the estimate, or stop: the filter diverged."""
        self.changes.acts_from(ns)
        out = self.filter.step(np.array(measured), self._cmd)
        self._stepped_ns = ns
        if navigation.diverged(self.filter.x, self.filter.p):
            self._abort(navigation.reason(self.filter.x, self.filter.p, ns * 1e-9))
            return
        self._estimate_bytes = self._estimate_codec.encode(ns, out.tolist())
        self._pub.publish(self._estimate_bytes)
        self.steps += 1

    def _health(self, _dt: float) -> Health:
        return Health(self.steps, {'nis': f'{self.filter.out[navigation.O_NIS]:.3g}'})

    def interrupt(self, signum: int) -> None:
        """A signal stopped the node: nothing to say (it serves the plant's run, which says how it ended)."""


def main(args: list[str] | None = None) -> int:
    """Run the navigation node until SIGINT/SIGTERM; exit code 2 on a bad parameter, 1 when its filter diverged."""
    return run(NavigationNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
