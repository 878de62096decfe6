"""Actuator models of the paper's Section 4: elevator lag and engine dynamics.

Elevator: first-order lag ``delta_e' = (delta_e_cmd - delta_e) / tau`` with the
command clipped to the deflection limit and the rate clipped to the rate limit.

Engine: ``beta'' = -2 zeta wn beta' - wn^2 beta + wn^2 beta_cmd`` with the command
clipped to ``[beta_min, beta_max]`` and the output (what the vehicle sees) limited
to the same interval.

:class:`ActuatorLimits` is what the reference generator and the controller know of
the actuators (shared parameters): the limits, to tell when an output sits at one
(:func:`saturation_side`). The dataclasses hold and check the parameters; the
equations are the compiled functions below (:mod:`hsv_ros.jit`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hsv_ros.jit import jit
from hsv_ros.parameters import COMMON, PLANT, ParamSpec, table

if TYPE_CHECKING:
    from hsv_ros.parameters import Values

#: How close to a limit an actuator output counts as sitting at it (beta, rad).
AT_LIMIT = 1e-6


@jit()
def clip(x: float, lo: float, hi: float) -> float:
    """``lo if x < lo else hi if x > hi else x`` (a NaN passes)."""
    return lo if x < lo else hi if x > hi else x


@jit()
def elevator_rate(delta_e: float, delta_e_cmd: float, time_constant: float, rate_limit: float) -> float:
    """``delta_e'`` for a command already clipped to the deflection limit."""
    return clip((delta_e_cmd - delta_e) / time_constant, -rate_limit, rate_limit)


@jit()
def engine_acceleration(beta: float, beta_dot: float, beta_cmd: float, wn: float, zeta: float) -> float:
    """``beta''`` for a command already clipped to ``[beta_min, beta_max]``."""
    return -2.0 * zeta * wn * beta_dot - wn * wn * (beta - beta_cmd)


@jit()
def side(x: float, lo: float, hi: float) -> int:
    """``+1`` at the upper limit, ``-1`` at the lower one, ``0`` inside ("at": within :data:`AT_LIMIT`)."""
    return 1 if x >= hi - AT_LIMIT else -1 if x <= lo + AT_LIMIT else 0


@dataclass(frozen=True)
class Elevator:
    """First-order elevator with position and rate limits (rad, rad/s, s)."""

    time_constant: float = 0.05
    limit: float = math.radians(20.0)
    rate_limit: float = math.radians(50.0)

    def __post_init__(self) -> None:
        if not (self.time_constant > 0 and self.limit > 0 and self.rate_limit > 0):
            raise ValueError(f'elevator parameters must be positive: {self}')


@dataclass(frozen=True)
class Engine:
    """Second-order engine with output interval ``[beta_min, beta_max]``."""

    natural_frequency: float = 20.0
    damping: float = 0.7
    beta_min: float = 0.05
    beta_max: float = 1.5

    def __post_init__(self) -> None:
        if not (self.natural_frequency > 0 and self.damping > 0 and 0 <= self.beta_min < self.beta_max):
            raise ValueError(f'engine parameters out of range: {self}')


#: Index of each limit in the limits vector of the compiled functions (:meth:`ActuatorLimits.array`).
ELEVATOR_LIMIT, BETA_MIN, BETA_MAX = range(3)


@dataclass(frozen=True)
class ActuatorLimits:
    """Position limits of the elevator (rad) and the engine, as the other nodes know them."""

    elevator: float = math.radians(20.0)
    beta_min: float = 0.05
    beta_max: float = 1.5

    @classmethod
    def from_config(cls, c: Values) -> ActuatorLimits:
        return cls(math.radians(c.elevator_limit_deg), c.beta_min, c.beta_max)

    def array(self) -> np.ndarray:
        return np.array([self.elevator, self.beta_min, self.beta_max])

    def saturation(self, delta_e: float, beta: float) -> tuple[int, int]:
        """``(engine, elevator)`` of :func:`saturation_engine` and :func:`saturation_elevator`."""
        m = self.array()
        return int(saturation_engine(beta, m)), int(saturation_elevator(delta_e, m))


@jit('i8(f8, f8[::1])')
def saturation_engine(beta: float, limits: np.ndarray) -> int:
    """``+1`` for beta at its upper limit, ``-1`` at the lower one, ``0`` inside. "At" means within
    :data:`AT_LIMIT` of it: an output held at a clipped command approaches the limit asymptotically
    (second-order engine) and may never reach it."""
    return side(beta, limits[BETA_MIN], limits[BETA_MAX])


@jit('i8(f8, f8[::1])')
def saturation_elevator(delta_e: float, limits: np.ndarray) -> int:
    """As :func:`saturation_engine` for the elevator (a lag: it too only approaches its limit)."""
    return side(delta_e, -limits[ELEVATOR_LIMIT], limits[ELEVATOR_LIMIT])


#: The parameters of the actuators: the elevator's lag and limits, the engine's second-order dynamics.
PARAMETERS = table('actuators', (
    ParamSpec(name='elevator_limit_deg', default=20.0, section=COMMON,
              description='Elevator deflection limit (deg).',
              high=90.0, positive=True),
    ParamSpec(name='beta_min', default=0.05, section=COMMON,
              description='Lower limit of the fuel equivalence ratio.',
              low=0.0),
    ParamSpec(name='beta_max', default=1.5, section=COMMON,
              description='Upper limit of the fuel equivalence ratio.',
              positive=True),
    ParamSpec(name='elevator_time_constant', default=0.05, section=COMMON,
              description='Elevator first-order lag time constant (s).',
              positive=True),
    ParamSpec(name='elevator_rate_limit_deg_s', default=50.0, section=COMMON,
              description='Elevator rate limit (deg/s).',
              positive=True),
    ParamSpec(name='engine_wn', default=20.0, section=PLANT,
              description='Engine natural frequency (rad/s).',
              positive=True),
    ParamSpec(name='engine_zeta', default=0.7, section=PLANT,
              description='Engine damping ratio.',
              positive=True),
))
#: Pairs of these parameters whose first must be below the second.
ORDERED = (('beta_min', 'beta_max'),)
