"""The simulated plant: vehicle (1)-(2) plus actuators, integrated with RK4.

State ``x = [V, gamma, h, theta, Q, delta_e, beta, beta_dot]``. Commands are
clipped to the actuator limits and held (zero-order hold) over one control
period, which the plant integrates with ``substeps`` classical RK4 steps
(:func:`step`, compiled: :mod:`hsv_ros.jit`). Its parameters are one float64
vector ``p`` (:func:`parameters`): the vehicle's constants and coefficients
(:mod:`hsv_ros.vehicle`), then the actuators, the period and the substeps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from hsv_ros import vehicle
from hsv_ros.actuators import Elevator, Engine, clip, elevator_rate, engine_acceleration
from hsv_ros.environment import (
    F_ELEVATOR_BIAS,
    F_ELEVATOR_BIAS_ONSET,
    F_ELEVATOR_EFFECTIVENESS,
    F_ELEVATOR_EFFECTIVENESS_ONSET,
    F_ELEVATOR_STUCK,
    F_ELEVATOR_STUCK_ONSET,
    F_THRUST,
    F_THRUST_ONSET,
    N_SCHEDULE,
)
from hsv_ros.jit import jit, local_array, ready
from hsv_ros.parameters import PLANT, ParamSpec, table
from hsv_ros.vehicle import Vehicle

STATE_NAMES = ('V', 'gamma', 'h', 'theta', 'Q', 'delta_e', 'beta', 'beta_dot')
#: Index of each state in ``x`` (the rigid-body ones as in :mod:`hsv_ros.vehicle`).
DELTA_E, BETA, BETA_DOT = 5, 6, 7
N_STATE = 8
#: Layout of the parameter vector ``p``: constants, coefficients, then these entries.
COEFFICIENTS = 8  #: start of the coefficients (the constants are ``p[:COEFFICIENTS]``)
(TAU_E, DELTA_E_LIMIT, DELTA_E_RATE_LIMIT, ENGINE_WN, ENGINE_ZETA, BETA_MIN, BETA_MAX, DT,
 SUBSTEPS) = range(22, 31)
#: What acts on the plant from outside during the period being flown (set each period by
#: :func:`hsv_ros.environment.apply`): actuator faults and the vertical wind.
ELEVATOR_EFFECTIVENESS, ELEVATOR_BIAS, ELEVATOR_STUCK, THRUST_FACTOR, WIND_W = range(31, 36)
N_PARAMS = 36
#: Their values with no fault and still air.
HEALTHY = (1.0, 0.0, 0.0, 1.0, 0.0)
#: Index of each signal in the published output ``y`` (the order of :data:`hsv_ros.signals.STATE`).
Y_V, Y_H, Y_GAMMA, Y_THETA, Y_Q, Y_ALPHA, Y_DELTA_E, Y_BETA, Y_BETA_DOT = range(9)
N_OUTPUT = 9  #: entries of the published state ``y``
#: The classical RK4's nodes ``c_1 ... c_4``: stage ``s`` is taken at ``x + c_s h k_(s-1)`` (``1.0 h`` is ``h``).
RK4_NODES = (0.0, 0.5, 0.5, 1.0)
N_RATES = len(RK4_NODES) * N_STATE  #: the four stages' rates ``k_1 ... k_4``, one after the other


class PlantState(NamedTuple):
    """What the plant publishes on ``/hsv/state`` (DESIGN.md signal names).

    A named tuple (immutable, its fields by name or position): building one costs a quarter to a ninth of
    a frozen dataclass's (docs/benchmarks.md), and the nodes build seven of these values a period (issue 33).
    """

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
        return all(math.isfinite(getattr(self, n)) for n in self._fields)

    def array(self) -> np.ndarray:
        """The output vector ``y`` (signal order of ``/hsv/state``)."""
        return np.array([self.V, self.h, self.gamma, self.theta, self.Q, self.alpha, self.delta_e, self.beta,
                         self.beta_dot])


def parameters(v: Vehicle, elevator: Elevator, engine: Engine, dt: float, substeps: int) -> np.ndarray:
    """The parameter vector ``p`` of :func:`step` and :func:`output`."""
    return np.concatenate([v.constants.array(), v.coefficients.array(), [
        elevator.time_constant, elevator.limit, elevator.rate_limit, engine.natural_frequency, engine.damping,
        engine.beta_min, engine.beta_max, dt, float(substeps), *HEALTHY]])


@jit(inline=True)
def rates(x: np.ndarray, p: np.ndarray, delta_e_cmd: float, beta_cmd: float, out: np.ndarray) -> None:
    """``x'`` of the whole plant into ``out``: (1) with the actuators' outputs, then the actuators.

    The vehicle feels ``effectiveness * delta_e + bias`` of the elevator output and ``C_T`` times the
    thrust factor, in the vertical wind ``WIND_W``; a stuck elevator does not move (``p[ELEVATOR_*]``,
    ``p[THRUST_FACTOR]``, :mod:`hsv_ros.environment`).
    """
    de, b, b_dot = x[DELTA_E], x[BETA], x[BETA_DOT]
    felt = p[ELEVATOR_EFFECTIVENESS] * clip(de, -p[DELTA_E_LIMIT], p[DELTA_E_LIMIT]) + p[ELEVATOR_BIAS]
    vehicle.derivatives(x, p[:COEFFICIENTS], p[COEFFICIENTS:TAU_E], felt, clip(b, p[BETA_MIN], p[BETA_MAX]),
                        p[WIND_W], p[THRUST_FACTOR], out)
    out[DELTA_E] = 0.0 if p[ELEVATOR_STUCK] != 0.0 else elevator_rate(de, delta_e_cmd, p[TAU_E],
                                                                       p[DELTA_E_RATE_LIMIT])
    out[BETA] = b_dot
    out[BETA_DOT] = engine_acceleration(b, b_dot, beta_cmd, p[ENGINE_WN], p[ENGINE_ZETA])


@jit()
def _from(onset: float, k: int, size: float, healthy: float) -> float:
    return size if k >= onset else healthy


@jit('void(f8[::1], f8[::1], f8[::1], i8)')
def environment(p: np.ndarray, schedule: np.ndarray, wind: np.ndarray, k: int) -> None:
    """Set in ``p`` what acts on period ``k`` (``t_k`` to ``t_{k+1}``): the faults of the schedule
    (:mod:`hsv_ros.environment`) whose onset is at or before ``k``, and the vertical wind ``wind[k]``
    (still air past its end)."""
    p[ELEVATOR_EFFECTIVENESS] = _from(schedule[F_ELEVATOR_EFFECTIVENESS_ONSET], k,
                                      schedule[F_ELEVATOR_EFFECTIVENESS], HEALTHY[0])
    p[ELEVATOR_BIAS] = _from(schedule[F_ELEVATOR_BIAS_ONSET], k, schedule[F_ELEVATOR_BIAS], HEALTHY[1])
    p[ELEVATOR_STUCK] = _from(schedule[F_ELEVATOR_STUCK_ONSET], k, schedule[F_ELEVATOR_STUCK], HEALTHY[2])
    p[THRUST_FACTOR] = _from(schedule[F_THRUST_ONSET], k, schedule[F_THRUST], HEALTHY[3])
    p[WIND_W] = wind[k] if k < wind.shape[0] else HEALTHY[4]


def healthy_schedule() -> np.ndarray:
    """A fault schedule without faults."""
    f = np.zeros(N_SCHEDULE)
    f[F_ELEVATOR_EFFECTIVENESS] = f[F_THRUST] = 1.0
    return f


@jit('void(f8[::1], f8[::1], f8, f8)')
def step(x: np.ndarray, p: np.ndarray, delta_e_cmd: float, beta_cmd: float) -> None:
    """Integrate ``x`` over one control period in place, the commands clipped and held (classical RK4)."""
    de_cmd = clip(delta_e_cmd, -p[DELTA_E_LIMIT], p[DELTA_E_LIMIT])
    b_cmd = clip(beta_cmd, p[BETA_MIN], p[BETA_MAX])
    n = int(p[SUBSTEPS])
    h = p[DT] / n
    k, xs = local_array(N_RATES), local_array(N_STATE)  # k_1 ... k_4; the state a stage is taken at
    for _ in range(n):
        for i in range(N_STATE):
            xs[i] = x[i]
        for s in range(4):  # k_s at x + c_s h k_(s-1): one call of rates, inlined once
            k_s = k[s * N_STATE:(s + 1) * N_STATE]
            rates(xs, p, de_cmd, b_cmd, k_s)
            if s < 3:
                for i in range(N_STATE):
                    xs[i] = x[i] + RK4_NODES[s + 1] * h * k_s[i]
        for i in range(N_STATE):
            x[i] = x[i] + h / 6.0 * (k[i] + 2.0 * k[N_STATE + i] + 2.0 * k[2 * N_STATE + i] + k[3 * N_STATE + i])


@jit('void(f8[::1], f8[::1], f8[::1])')
def output(x: np.ndarray, p: np.ndarray, y: np.ndarray) -> None:
    """The published state ``y`` (``/hsv/state`` order): the actuators' outputs after their limits."""
    y[Y_V], y[Y_H], y[Y_GAMMA], y[Y_THETA], y[Y_Q] = x[vehicle.V], x[vehicle.H], x[vehicle.GAMMA], \
        x[vehicle.THETA], x[vehicle.Q]
    y[Y_ALPHA] = x[vehicle.THETA] - x[vehicle.GAMMA]
    y[Y_DELTA_E] = clip(x[DELTA_E], -p[DELTA_E_LIMIT], p[DELTA_E_LIMIT])
    y[Y_BETA] = clip(x[BETA], p[BETA_MIN], p[BETA_MAX])
    y[Y_BETA_DOT] = x[BETA_DOT]


_CONFIGURATION = frozenset({'vehicle', 'elevator', 'engine', 'dt', 'substeps'})


@dataclass
class Plant:
    """Vehicle and actuators with explicit state ``x`` and parameters ``p``; :meth:`step` advances one period."""

    vehicle: Vehicle = field(default_factory=Vehicle)
    elevator: Elevator = field(default_factory=Elevator)
    engine: Engine = field(default_factory=Engine)
    dt: float = 0.01  #: control period, s
    substeps: int = 2  #: RK4 steps per control period
    x: np.ndarray = field(default_factory=lambda: np.zeros(N_STATE))
    k: int = 0  #: control periods integrated since reset
    faults: np.ndarray = field(default_factory=healthy_schedule)  #: fault schedule (:mod:`hsv_ros.environment`)
    wind: np.ndarray = field(default_factory=lambda: np.zeros(0))  #: vertical wind per period, m/s

    def __post_init__(self) -> None:
        self._y = np.empty(N_OUTPUT)
        self._configure()
        ready(step), ready(output)  # compiled (or loaded) now, not at the first period of a node

    def _configure(self) -> None:
        if self.substeps < 1:
            raise ValueError(f'plant substeps must be >= 1, got {self.substeps}')
        if not self.dt > 0:
            raise ValueError(f'plant control period must be > 0, got {self.dt}')
        self.p = parameters(self.vehicle, self.elevator, self.engine, self.dt, self.substeps)

    def __setattr__(self, name: str, value: object) -> None:
        super().__setattr__(name, value)
        if name in _CONFIGURATION and hasattr(self, 'p'):  # a new vehicle, actuator or step: new parameters
            self._configure()

    @property
    def t(self) -> float:
        """Simulation time ``k T`` computed from integer nanoseconds, as a ROS stamp gives it."""
        return self.k * round(self.dt * 1e9) * 1e-9

    def reset(self, V: float, h: float, gamma: float = 0.0, theta: float = 0.0, Q: float = 0.0,
              delta_e: float = 0.0, beta: float | None = None) -> None:
        """Set the initial state; the engine starts at rest at ``beta`` (default: its lower limit)."""
        b = self.engine.beta_min if beta is None else beta
        self.x = np.array([V, gamma, h, theta, Q, delta_e, b, 0.0])
        self.k = 0

    def step(self, delta_e_cmd: float, beta_cmd: float) -> None:
        """Integrate one control period with the commands clipped and held (:func:`step`), the faults and the
        wind of this period acting (:func:`environment`)."""
        environment(self.p, self.faults, self.wind, self.k)
        step(self.x, self.p, delta_e_cmd, beta_cmd)
        self.k += 1

    def output(self) -> PlantState:
        """The published state at the current time (:func:`output`)."""
        output(self.x, self.p, self._y)
        return PlantState(self.t, *self._y.tolist())  # Python floats in one call: a node steps it every period


#: The parameters of the plant: the plant's integration and its initial state.
PARAMETERS = table('plant', (
    ParamSpec(name='plant_substeps', default=2, section=PLANT,
              description='RK4 steps per control period.',
              low=1, high=1000),
    ParamSpec(name='V0', default=4590.3, section=PLANT,
              description='Initial velocity (m/s).',
              positive=True),
    ParamSpec(name='h0', default=33528.0, section=PLANT,
              description='Initial altitude (m).',
              low=0.0),
    ParamSpec(name='gamma0', default=0.0, section=PLANT,
              description='Initial flight-path angle (rad).',
              low=-0.5, high=0.5),
    ParamSpec(name='theta0', default=0.0, section=PLANT,
              description='Initial pitch angle (rad).',
              low=-0.5, high=0.5),
    ParamSpec(name='Q0', default=0.0, section=PLANT,
              description='Initial pitch rate (rad/s).',
              low=-0.5, high=0.5),
))
