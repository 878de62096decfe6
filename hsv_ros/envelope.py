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
``V_min <= V <= V_max`` and ``h_min <= h <= h_max``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from hsv_ros.plant import PlantState

if TYPE_CHECKING:
    from hsv_ros.parameters import Config

#: Every departure reason starts with this.
PREFIX = 'left the envelope'


@dataclass(frozen=True)
class Envelope:
    """Limits of the protected envelope (angles in degrees, SI otherwise)."""

    alpha_max_deg: float = 20.0
    Q_max_deg_s: float = 30.0
    V_min: float = 1000.0
    V_max: float = 8000.0
    h_min: float = 10000.0
    h_max: float = 60000.0

    @classmethod
    def from_config(cls, c: Config) -> Envelope:
        """The envelope of the parameters ``envelope_*``."""
        return cls(c.envelope_alpha_deg, c.envelope_Q_deg_s, c.envelope_V_min, c.envelope_V_max,
                   c.envelope_h_min, c.envelope_h_max)

    def departure(self, s: PlantState) -> str | None:
        """Why ``s`` is outside the envelope, or ``None`` when it is inside."""
        for name in s.__dataclass_fields__:
            value = getattr(s, name)
            if not math.isfinite(value):
                return _reason(name, f'{value}', '', s.t)
        alpha, q = math.degrees(s.alpha), math.degrees(s.Q)
        if abs(alpha) > self.alpha_max_deg:
            return _reason('alpha', f'{alpha:.1f}', ' deg', s.t)
        if abs(q) > self.Q_max_deg_s:
            return _reason('Q', f'{q:.1f}', ' deg/s', s.t)
        if not self.V_min <= s.V <= self.V_max:
            return _reason('V', f'{s.V:.1f}', ' m/s', s.t)
        if not self.h_min <= s.h <= self.h_max:
            return _reason('h', f'{s.h:.0f}', ' m', s.t)
        return None


def _reason(name: str, value: str, unit: str, t: float) -> str:
    return f'{PREFIX}: {name} = {value}{unit} at t = {t:.2f} s'


def is_departure(reason: str | None) -> bool:
    """``reason`` says the run left the envelope (as opposed to an abort)."""
    return reason is not None and reason.startswith(PREFIX)
