"""Signal names of each topic (the DESIGN.md contract) and checked conversions.

Vectors of named signals travel as ``sensor_msgs/JointState`` (``name`` and
``position``); this module is the ROS-free half: names, ordering, and turning
``(names, values)`` into the core's dataclasses with validation.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

from hsv_ros.control.base import ActuatorCommand
from hsv_ros.plant import PlantState
from hsv_ros.reference import Reference

TOPIC_CLOCK = '/clock'
TOPIC_STATE = '/hsv/state'
#: The plant's true state when a sensor model is on (``/hsv/state`` is then the measurement).
TOPIC_STATE_TRUE = '/hsv/state_true'
TOPIC_REFERENCE = '/hsv/reference'
TOPIC_COMMAND = '/hsv/actuator_cmd'
TOPIC_INTERNALS = '/hsv/controller/internals'
TOPIC_SETPOINT = '/hsv/setpoint'
#: The navigation filter's estimate and diagnostics (:mod:`hsv_ros.navigation`), when it is on.
TOPIC_NAVIGATION = '/hsv/navigation'

STATE = ('V', 'h', 'gamma', 'theta', 'Q', 'alpha', 'delta_e', 'beta', 'beta_dot')
#: What the controller tracks; a reference carrying only these is accepted (the governor flags are 0).
TRACKED = ('V_c', 'V_c_dot', 'h_c', 'h_c_dot', 'gamma_c', 'gamma_c_dot')
REFERENCE = (*TRACKED, 'V_governed', 'h_governed')
COMMAND = ('delta_e_cmd', 'beta_cmd')
SETPOINT = ('h_cmd', 'V_cmd')
#: The estimate at the stamp (``/hsv/state``'s names), each measured signal's sensor-error estimate, the
#: model-error accelerations, the innovations and their normalised square (:mod:`hsv_ros.navigation`).
NAVIGATION = (*STATE, 'e_V', 'e_h', 'e_gamma', 'e_theta', 'e_Q', 'a_V', 'a_gamma', 'a_Q',
              'nu_V', 'nu_h', 'nu_gamma', 'nu_theta', 'nu_Q', 'nis')

#: Signal names of the topics whose schema is fixed. The names of ``/hsv/controller/internals``
#: are declared by the controller that publishes them (:attr:`hsv_ros.control.base.Controller.INTERNALS`).
SIGNALS = {TOPIC_STATE: STATE, TOPIC_STATE_TRUE: STATE, TOPIC_REFERENCE: REFERENCE, TOPIC_COMMAND: COMMAND,
           TOPIC_SETPOINT: SETPOINT, TOPIC_NAVIGATION: NAVIGATION}


class SignalError(ValueError):
    """A message whose signals cannot be used; the text says what is wrong."""


def lookup(names: Sequence[str], values: Sequence[float], wanted: Sequence[str]) -> list[float]:
    """Values of ``wanted`` looked up by name, checked for presence, length and finiteness.

    :raises SignalError: on missing names, unequal lengths, duplicates or non-finite values.
    """
    if names == wanted and len(values) == len(wanted):
        # The usual case, the sender's own order: one finiteness test for all (a sum is
        # finite only if every term is, barring overflow, which takes the full check below).
        total = sum(values)
        if total - total == 0.0:
            return [float(v) for v in values]
    if len(names) != len(values):
        raise SignalError(f'{len(names)} names but {len(values)} values')
    index = {n: i for i, n in enumerate(names)}
    if len(index) != len(names):
        raise SignalError('duplicate signal names')
    missing = [n for n in wanted if n not in index]
    if missing:
        raise SignalError(f'missing signal(s) {", ".join(missing)}')
    out = [float(values[index[n]]) for n in wanted]
    bad = [n for n, v in zip(wanted, out) if not math.isfinite(v)]
    if bad:
        raise SignalError(f'non-finite value of {", ".join(bad)}')
    return out


def state_values(s: PlantState) -> list[float]:
    return [s.V, s.h, s.gamma, s.theta, s.Q, s.alpha, s.delta_e, s.beta, s.beta_dot]


def state_from(t: float, names: Sequence[str], values: Sequence[float]) -> PlantState:
    return PlantState(t, *lookup(names, values, STATE))


def reference_values(r: Reference) -> list[float]:
    return [r.V_c, r.V_c_dot, r.h_c, r.h_c_dot, r.gamma_c, r.gamma_c_dot, r.V_governed, r.h_governed]


def reference_from(t: float, names: Sequence[str], values: Sequence[float]) -> Reference:
    """A reference; the governor flags are optional (a reference from the paper's generator has none)."""
    if 'V_governed' in names or 'h_governed' in names:
        return Reference(t, *lookup(names, values, REFERENCE))
    return Reference(t, *lookup(names, values, TRACKED))


def command_values(c: ActuatorCommand) -> list[float]:
    return [c.delta_e_cmd, c.beta_cmd]


def command_from(t: float, names: Sequence[str], values: Sequence[float]) -> ActuatorCommand:
    return ActuatorCommand(t, *lookup(names, values, COMMAND))


def setpoint_from(names: Sequence[str], values: Sequence[float]) -> tuple[float, float]:
    """``(V_cmd, h_cmd)`` of a setpoint message."""
    h_cmd, V_cmd = lookup(names, values, SETPOINT)
    return V_cmd, h_cmd
