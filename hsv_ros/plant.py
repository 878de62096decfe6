"""The simulated plant: vehicle (1)-(2) plus actuators, integrated with RK4.

State ``[V, gamma, h, theta, Q, delta_e, beta, beta_dot]``. Commands are clipped
to the actuator limits and held (zero-order hold) over one control period, which
the plant integrates with ``substeps`` classical RK4 steps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from hsv_ros.actuators import Elevator, Engine
from hsv_ros.vehicle import Vehicle

STATE_NAMES = ('V', 'gamma', 'h', 'theta', 'Q', 'delta_e', 'beta', 'beta_dot')


@dataclass(frozen=True)
class PlantState:
    """What the plant publishes on ``/hsv/state`` (DESIGN.md signal names)."""

    t: float
    V: float
    h: float
    gamma: float
    theta: float
    Q: float
    alpha: float
    delta_e: float  #: elevator output after lag and limits, rad
    beta: float  #: engine output after limits
    beta_dot: float

    def is_finite(self) -> bool:
        return all(math.isfinite(getattr(self, n)) for n in self.__dataclass_fields__)


@dataclass
class Plant:
    """Vehicle and actuators with explicit state; :meth:`step` advances one period."""

    vehicle: Vehicle = field(default_factory=Vehicle)
    elevator: Elevator = field(default_factory=Elevator)
    engine: Engine = field(default_factory=Engine)
    dt: float = 0.01  #: control period, s
    substeps: int = 2  #: RK4 steps per control period
    x: list[float] = field(default_factory=list)
    k: int = 0  #: control periods integrated since reset

    def __post_init__(self) -> None:
        if self.substeps < 1:
            raise ValueError(f'plant substeps must be >= 1, got {self.substeps}')
        if not self.dt > 0:
            raise ValueError(f'plant control period must be > 0, got {self.dt}')

    @property
    def t(self) -> float:
        """Simulation time ``k T`` computed from integer nanoseconds, as a ROS stamp gives it."""
        return self.k * round(self.dt * 1e9) * 1e-9

    def reset(self, V: float, h: float, gamma: float = 0.0, theta: float = 0.0, Q: float = 0.0,
              delta_e: float = 0.0, beta: float | None = None) -> None:
        """Set the initial state; the engine starts at rest at ``beta`` (default: its lower limit)."""
        b = self.engine.beta_min if beta is None else beta
        self.x = [V, gamma, h, theta, Q, delta_e, b, 0.0]
        self.k = 0

    def _f(self, x: list[float], de_cmd: float, b_cmd: float) -> list[float]:
        de, b, b_dot = x[5], x[6], x[7]
        d = self.vehicle.derivatives(x[:5], self.elevator.output(de), self.engine.output(b))
        d.append(self.elevator.rate(de, de_cmd))
        d.append(b_dot)
        d.append(self.engine.acceleration(b, b_dot, b_cmd))
        return d

    def step(self, delta_e_cmd: float, beta_cmd: float) -> None:
        """Integrate one control period with the commands clipped and held."""
        de_cmd = self.elevator.clip_command(delta_e_cmd)
        b_cmd = self.engine.clip_command(beta_cmd)
        h = self.dt / self.substeps
        x = self.x
        f = self._f
        for _ in range(self.substeps):
            k1 = f(x, de_cmd, b_cmd)
            k2 = f([a + 0.5 * h * k for a, k in zip(x, k1)], de_cmd, b_cmd)
            k3 = f([a + 0.5 * h * k for a, k in zip(x, k2)], de_cmd, b_cmd)
            k4 = f([a + h * k for a, k in zip(x, k3)], de_cmd, b_cmd)
            x = [a + h / 6.0 * (p + 2.0 * q + 2.0 * r + s) for a, p, q, r, s in zip(x, k1, k2, k3, k4)]
        self.x = x
        self.k += 1

    def output(self) -> PlantState:
        """The published state at the current time."""
        v, gamma, h, theta, q, de, b, b_dot = self.x
        return PlantState(t=self.t, V=v, h=h, gamma=gamma, theta=theta, Q=q, alpha=theta - gamma,
                          delta_e=self.elevator.output(de), beta=self.engine.output(b), beta_dot=b_dot)
