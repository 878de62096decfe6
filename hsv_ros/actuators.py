"""Actuator models of the paper's Section 4: elevator lag and engine dynamics.

Elevator: first-order lag ``delta_e' = (delta_e_cmd - delta_e) / tau`` with the
command clipped to the deflection limit and the rate clipped to the rate limit.

Engine: ``beta'' = -2 zeta wn beta' - wn^2 beta + wn^2 beta_cmd`` with the command
clipped to ``[beta_min, beta_max]`` and the output (what the vehicle sees) limited
to the same interval.

:class:`ActuatorLimits` is what the reference generator and the controller know of
the actuators (shared parameters): the limits, to tell when an output sits at one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hsv_ros.parameters import Config


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@dataclass(frozen=True)
class Elevator:
    """First-order elevator with position and rate limits (rad, rad/s, s)."""

    time_constant: float = 0.05
    limit: float = math.radians(20.0)
    rate_limit: float = math.radians(50.0)

    def __post_init__(self) -> None:
        if not (self.time_constant > 0 and self.limit > 0 and self.rate_limit > 0):
            raise ValueError(f'elevator parameters must be positive: {self}')

    def clip_command(self, delta_e_cmd: float) -> float:
        return _clip(delta_e_cmd, -self.limit, self.limit)

    def rate(self, delta_e: float, delta_e_cmd: float) -> float:
        """``delta_e'`` for a command already clipped by :meth:`clip_command`."""
        return _clip((delta_e_cmd - delta_e) / self.time_constant, -self.rate_limit, self.rate_limit)

    def output(self, delta_e: float) -> float:
        return _clip(delta_e, -self.limit, self.limit)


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

    def clip_command(self, beta_cmd: float) -> float:
        return _clip(beta_cmd, self.beta_min, self.beta_max)

    def acceleration(self, beta: float, beta_dot: float, beta_cmd: float) -> float:
        """``beta''`` for a command already clipped by :meth:`clip_command`."""
        wn = self.natural_frequency
        return -2.0 * self.damping * wn * beta_dot - wn * wn * (beta - beta_cmd)

    def output(self, beta: float) -> float:
        return _clip(beta, self.beta_min, self.beta_max)


@dataclass(frozen=True)
class ActuatorLimits:
    """Position limits of the elevator (rad) and the engine, as the other nodes know them."""

    elevator: float = math.radians(20.0)
    beta_min: float = 0.05
    beta_max: float = 1.5

    @classmethod
    def from_config(cls, c: Config) -> ActuatorLimits:
        return cls(math.radians(c.elevator_limit_deg), c.beta_min, c.beta_max)

    def saturation(self, delta_e: float, beta: float) -> tuple[int, int]:
        """``(engine, elevator)``: ``+1`` for an output at its upper limit, ``-1`` at the lower one,
        ``0`` inside. "At" means within :data:`AT_LIMIT` of it: an output held at a clipped command
        approaches the limit asymptotically (lag, second-order engine) and may never reach it."""
        return _side(beta, self.beta_min, self.beta_max), _side(delta_e, -self.elevator, self.elevator)


#: How close to a limit an actuator output counts as sitting at it (beta, rad).
AT_LIMIT = 1e-6


def _side(x: float, lo: float, hi: float) -> int:
    return 1 if x >= hi - AT_LIMIT else -1 if x <= lo + AT_LIMIT else 0
