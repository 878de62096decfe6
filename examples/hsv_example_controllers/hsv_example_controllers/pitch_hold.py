"""``example_pitch_hold``: a Python-only controller (no compiled step): it flies interpreted.

Holds the pitch angle at its trim value with a PD elevator law and the trim throttle.
It implements the :class:`~hsv_ros.control.base.Controller` protocol with plain Python:
the engines call its :meth:`PitchHold.step` once a period and say once, on one line,
that it flies interpreted. Its gains are its own parameters, ``hold_k_theta`` and ``hold_k_Q``
(:attr:`PitchHold.PARAMETERS`); both may change mid-run.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from hsv_ros.configuration import Config
from hsv_ros.control.base import ActuatorCommand
from hsv_ros.parameters import ParamSpec
from hsv_ros.plant import PlantState
from hsv_ros.reference import Reference
from hsv_ros.trim import trim
from hsv_ros.vehicle import Vehicle


@dataclass(frozen=True)
class HoldOutput:
    """One step's command and internals (the ControlOutput protocol)."""

    command: ActuatorCommand
    values: tuple[float, ...]

    def internal_values(self) -> tuple[float, ...]:
        return self.values


class PitchHold:
    """Pitch held at trim, throttle at trim; counts its steps."""

    INTERNALS: ClassVar[tuple[str, ...]] = ('theta_c', 'theta_err', 'steps')
    PARAMETERS: ClassVar[tuple[ParamSpec, ...]] = (
        ParamSpec(name='hold_k_theta', default=4.0, description='Pitch hold: elevator rad per rad of pitch error.',
                  positive=True, high=100.0, read_only=False),
        ParamSpec(name='hold_k_Q', default=2.0, description='Pitch hold: elevator rad per rad/s of pitch rate.',
                  positive=True, high=100.0, read_only=False),
    )
    RUNTIME_GAINS: ClassVar[tuple[str, ...]] = ('hold_k_theta', 'hold_k_Q')
    TITLE: ClassVar[str] = 'example pitch hold (Python)'

    def __init__(self, k_theta: float, k_Q: float, theta_trim: float, delta_e_trim: float,
                 beta_trim: float) -> None:
        self.gains = {'hold_k_theta': k_theta, 'hold_k_Q': k_Q}
        self.theta_trim, self.delta_e_trim, self.beta_trim = theta_trim, delta_e_trim, beta_trim
        self.steps = 0

    @classmethod
    def from_config(cls, config: Config) -> PitchHold:
        point = trim(Vehicle(), config.V0, config.h0)
        return cls(config.hold_k_theta, config.hold_k_Q, point.alpha, point.delta_e, point.beta)

    def step(self, s: PlantState, ref: Reference) -> HoldOutput:
        theta_err = s.theta - self.theta_trim
        delta_e = self.delta_e_trim - self.gains['hold_k_theta'] * theta_err - self.gains['hold_k_Q'] * s.Q
        self.steps += 1
        return HoldOutput(ActuatorCommand(s.t, delta_e, self.beta_trim),
                          (self.theta_trim, theta_err, float(self.steps)))

    def set_gains(self, **gains: float) -> None:
        bad = set(gains) - set(self.RUNTIME_GAINS)
        if bad:
            raise ValueError(f'not a runtime gain: {sorted(bad)}')
        self.gains.update(gains)

    def reset(self) -> None:
        self.steps = 0
