"""What acts on the plant from outside the loop, period by period: actuator faults and the vertical wind.

A fault schedule is one float64 vector (``F_*``): for each fault its size and the control
period from which it acts (its onset stamp ``k``; a fault never set has the healthy size).
Before period ``k`` is flown, :func:`hsv_ros.plant.environment` sets the plant parameters that
period sees (:data:`hsv_ros.plant.ELEVATOR_EFFECTIVENESS` ... :data:`~hsv_ros.plant.WIND_W`): every
engine calls it, so a scheduled fault and the wind act at the same stamp everywhere. The faults
(as PX4 SITL's ``failure`` command, in the plant's terms):

- elevator loss of effectiveness: the vehicle feels ``eta delta_e`` (0 < eta <= 1);
- elevator stuck: the actuator stays at its deflection of the onset stamp;
- elevator bias: the vehicle feels ``delta_e + b`` (a rigging or sensor-zero error);
- thrust loss: ``C_T`` times ``eta_T`` (a loss of ``beta``'s effect at every ``beta``).

The vertical wind (:mod:`hsv_ros.atmosphere`) is one value per period, held over it as the
commands are (zero-order hold).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from hsv_ros.parameters import PLANT, ParamSpec, table

if TYPE_CHECKING:
    from hsv_ros.parameters import Values

#: Layout of a fault schedule: (size, onset period) of each fault.
F_ELEVATOR_EFFECTIVENESS, F_ELEVATOR_EFFECTIVENESS_ONSET, F_ELEVATOR_STUCK, F_ELEVATOR_STUCK_ONSET, \
    F_ELEVATOR_BIAS, F_ELEVATOR_BIAS_ONSET, F_THRUST, F_THRUST_ONSET = range(8)
N_SCHEDULE = 8
#: The faults: parameter name of the size, of the onset (s), and the schedule entries.
FAULTS = (('fault_elevator_effectiveness', 'fault_elevator_effectiveness_onset', F_ELEVATOR_EFFECTIVENESS),
          ('fault_elevator_stuck', 'fault_elevator_stuck_onset', F_ELEVATOR_STUCK),
          ('fault_elevator_bias_deg', 'fault_elevator_bias_onset', F_ELEVATOR_BIAS),
          ('fault_thrust_effectiveness', 'fault_thrust_onset', F_THRUST))
#: Every fault parameter (sizes and onsets).
FAULT_PARAMETERS = tuple(name for size, onset, _ in FAULTS for name in (size, onset))


def onset_period(onset_s: float, rate_hz: float) -> int:
    """The control period of an onset time (the nearest stamp)."""
    return round(onset_s * rate_hz)


def schedule(c: Values) -> np.ndarray:
    """The fault schedule of a configuration."""
    f = np.zeros(N_SCHEDULE)
    for size, onset, at in FAULTS:
        value = getattr(c, size)
        f[at] = math.radians(value) if size == 'fault_elevator_bias_deg' else float(value)
        f[at + 1] = onset_period(getattr(c, onset), c.control_rate_hz)
    return f


def active(c: Values) -> list[str]:
    """``name=size from t s`` of each fault the configuration sets (empty: healthy)."""
    healthy = {'fault_elevator_effectiveness': 1.0, 'fault_elevator_stuck': False, 'fault_elevator_bias_deg': 0.0,
               'fault_thrust_effectiveness': 1.0}
    return [f'{size}={getattr(c, size)} from t={getattr(c, onset):g} s' for size, onset, _ in FAULTS
            if getattr(c, size) != healthy[size]]


def event(size: str, value: object, onset: str, onset_ns: int) -> str:
    """The line of a fault set at run time: the parameter values that fly it again from its stamp."""
    text = ('true' if value else 'false') if isinstance(value, bool) else repr(value)
    return f'{size}:={text} {onset}:={onset_ns * 1e-9!r}'


def from_events(lines: list[str]) -> dict[str, object]:
    """The parameter values of the fault lines of :func:`event` (the later wins), for a re-flight.

    :raises ValueError: a line that is not one.
    """
    out: dict[str, object] = {}
    for line in lines:
        for pair in line.split():
            name, sep, text = pair.partition(':=')
            if not sep or name not in FAULT_PARAMETERS:
                raise ValueError(f'not a fault event: {line!r}')
            out[name] = text == 'true' if name == 'fault_elevator_stuck' else float(text)
    return out


#: The parameters of the faults: the actuator faults and their onsets.
PARAMETERS = table('faults', (
    ParamSpec(name='fault_elevator_effectiveness', default=1.0, section=PLANT,
              description='Fault: the elevator deflection the vehicle feels is this times the actuator output (1: '
                          'healthy).',
              low=0.0, high=2.0, read_only=False),
    ParamSpec(name='fault_elevator_effectiveness_onset', default=0.0, section=PLANT,
              description='Fault: when the elevator effectiveness applies (s).',
              low=0.0, read_only=False),
    ParamSpec(name='fault_elevator_stuck', default=False, section=PLANT,
              description='Fault: the elevator stays at its deflection of the onset.',
              read_only=False),
    ParamSpec(name='fault_elevator_stuck_onset', default=0.0, section=PLANT,
              description='Fault: when the elevator sticks (s).',
              low=0.0, read_only=False),
    ParamSpec(name='fault_elevator_bias_deg', default=0.0, section=PLANT,
              description='Fault: a deflection added to the elevator output (deg).',
              low=-20.0, high=20.0, read_only=False),
    ParamSpec(name='fault_elevator_bias_onset', default=0.0, section=PLANT,
              description='Fault: when the elevator bias applies (s).',
              low=0.0, read_only=False),
    ParamSpec(name='fault_thrust_effectiveness', default=1.0, section=PLANT,
              description='Fault: the thrust coefficient C_T times this (1: healthy).',
              low=0.0, high=2.0, read_only=False),
    ParamSpec(name='fault_thrust_onset', default=0.0, section=PLANT,
              description='Fault: when the thrust effectiveness applies (s).',
              low=0.0, read_only=False),
))
