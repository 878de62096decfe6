"""Envelope protection: the region of state space a run may fly in.

A run whose state leaves the envelope is stopped: every result after that point
would be the simulation of a vehicle that has already been lost (tumbling,
falling, or numerically blown up), and reporting it as a finished run would call
a wrong result right. The limits are parameters (``envelope_*`` in
:mod:`hsv_ros.parameters`); the defaults are loose against the paper's flight
(its worst case stays below 6 deg of alpha and 7 deg/s of pitch rate).

The reason names the signal, its value and the time, e.g.
``left the envelope: alpha = 31.2 deg at t = 3.22 s``. Every state variable must
be finite; the other checks are ``|alpha| <= alpha_max``, ``|Q| <= Q_max``,
``V_min <= V <= V_max`` and ``h_min <= h <= h_max``, in that order
(:func:`departure`, compiled, over the output vector of :mod:`hsv_ros.plant`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hsv_ros.jit import jit, ready
from hsv_ros.parameters import PLANT, ParamSpec, table
from hsv_ros.plant import Y_ALPHA, Y_H, Y_Q, Y_V, PlantState

if TYPE_CHECKING:
    from hsv_ros.parameters import Values

#: Every departure reason starts with this.
PREFIX = 'left the envelope'
#: :func:`departure`'s codes past the non-finite ones (``1 + i`` for output ``i``).
INSIDE, ALPHA, PITCH_RATE, SPEED, ALTITUDE = 0, 10, 11, 12, 13
_OUTPUT_NAMES = ('V', 'h', 'gamma', 'theta', 'Q', 'alpha', 'delta_e', 'beta', 'beta_dot')
#: Index of each limit in the limits vector (:meth:`Envelope.array`).
L_ALPHA, L_Q, L_V_MIN, L_V_MAX, L_H_MIN, L_H_MAX = range(6)


@jit('i8(f8[::1], f8[::1])')
def departure(y: np.ndarray, limits: np.ndarray) -> int:
    """Why the output ``y`` is outside the envelope: a code (``0`` inside, ``1 + i`` a non-finite output ``i``)."""
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            return 1 + i
    if abs(math.degrees(y[Y_ALPHA])) > limits[L_ALPHA]:
        return ALPHA
    if abs(math.degrees(y[Y_Q])) > limits[L_Q]:
        return PITCH_RATE
    if not limits[L_V_MIN] <= y[Y_V] <= limits[L_V_MAX]:
        return SPEED
    if not limits[L_H_MIN] <= y[Y_H] <= limits[L_H_MAX]:
        return ALTITUDE
    return INSIDE


def reason(code: int, y: np.ndarray, t: float) -> str | None:
    """The reason of :func:`departure`'s ``code`` for the output ``y`` at ``t``, or ``None`` inside."""
    if code == INSIDE:
        return None
    if code <= len(_OUTPUT_NAMES):
        return _reason(_OUTPUT_NAMES[code - 1], f'{y[code - 1]}', '', t)
    if code == ALPHA:
        return _reason('alpha', f'{math.degrees(y[Y_ALPHA]):.1f}', ' deg', t)
    if code == PITCH_RATE:
        return _reason('Q', f'{math.degrees(y[Y_Q]):.1f}', ' deg/s', t)
    if code == SPEED:
        return _reason('V', f'{y[Y_V]:.1f}', ' m/s', t)
    return _reason('h', f'{y[Y_H]:.0f}', ' m', t)


@dataclass(frozen=True)
class Envelope:
    """Limits of the protected envelope (angles in degrees, SI otherwise)."""

    alpha_max_deg: float = 20.0
    Q_max_deg_s: float = 30.0
    V_min: float = 1000.0
    V_max: float = 8000.0
    h_min: float = 10000.0
    h_max: float = 60000.0
    _limits: np.ndarray = field(init=False, repr=False, compare=False)  #: :meth:`array`, made once

    @classmethod
    def from_config(cls, c: Values) -> Envelope:
        """The envelope of the parameters ``envelope_*``."""
        return cls(c.envelope_alpha_deg, c.envelope_Q_deg_s, c.envelope_V_min, c.envelope_V_max,
                   c.envelope_h_min, c.envelope_h_max)

    def __post_init__(self) -> None:
        ready(departure)  # compiled (or loaded) now, not at the first period of a node
        limits = [self.alpha_max_deg, self.Q_max_deg_s, self.V_min, self.V_max, self.h_min, self.h_max]
        object.__setattr__(self, '_limits', np.array(limits, dtype=float))  # a node checks every state

    def array(self) -> np.ndarray:
        """The limits vector of :func:`departure`."""
        return self._limits.copy()

    def departure(self, s: PlantState) -> str | None:
        """Why ``s`` is outside the envelope, or ``None`` when it is inside."""
        y = s.array()
        return reason(int(departure(y, self._limits)), y, s.t)


def _reason(name: str, value: str, unit: str, t: float) -> str:
    return f'{PREFIX}: {name} = {value}{unit} at t = {t:.2f} s'


def is_departure(reason: str | None) -> bool:
    """``reason`` says the run left the envelope (as opposed to an abort)."""
    return reason is not None and reason.startswith(PREFIX)


#: The parameters of the envelope: the limits beyond which a run stops.
PARAMETERS = table('envelope', (
    ParamSpec(name='envelope_alpha_deg', default=20.0, section=PLANT,
              description='Envelope: the run stops when |alpha| exceeds this (deg).',
              positive=True),
    ParamSpec(name='envelope_Q_deg_s', default=30.0, section=PLANT,
              description='Envelope: the run stops when |Q| exceeds this (deg/s).',
              positive=True),
    ParamSpec(name='envelope_V_min', default=1000.0, section=PLANT,
              description='Envelope: the run stops when V falls below this (m/s).',
              low=0.0),
    ParamSpec(name='envelope_V_max', default=8000.0, section=PLANT,
              description='Envelope: the run stops when V exceeds this (m/s).',
              positive=True),
    ParamSpec(name='envelope_h_min', default=10000.0, section=PLANT,
              description='Envelope: the run stops when h falls below this (m).',
              low=0.0),
    ParamSpec(name='envelope_h_max', default=60000.0, section=PLANT,
              description='Envelope: the run stops when h exceeds this (m).',
              positive=True),
))
#: Pairs of these parameters whose first must be below the second.
ORDERED = (('envelope_V_min', 'envelope_V_max'), ('envelope_h_min', 'envelope_h_max'))
