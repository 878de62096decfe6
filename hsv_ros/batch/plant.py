"""Vehicle (1)-(2) and actuators for a batch of runs, integrated with RK4 (:mod:`hsv_ros.plant`).

State rows ``[V, gamma, h, theta, Q, delta_e, beta, beta_dot]``, one column per
run. Every run has its own coefficients, actuator settings and initial state;
all runs share the control period and the number of substeps.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np

from hsv_ros.plant import Plant
from hsv_ros.vehicle import Coefficients, VehicleConstants


def clip(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``lo if x < lo else hi if x > hi else x`` elementwise: the same bits (NaN passes, as there)."""
    out: np.ndarray = np.minimum(np.maximum(x, lo), hi)
    return out


def dynamic_pressure_area(c: VehicleConstants, V: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``qbar S`` as ``VehicleConstants.dynamic_pressure(V, h) * S``, ``0.5 rho0 exp(-h / h_scale) V^2 S``.

    The same bits in two operations fewer: halving is exact, so ``0.5 * (rho0 * e)``
    equals ``(0.5 * rho0) * e``, and ``(-h) / s`` equals ``h / (-s)``.
    """
    qbar_s: np.ndarray = (0.5 * c.rho0) * np.exp(h / -c.h_scale) * V * V * c.S
    return qbar_s


@dataclass(frozen=True)
class Aero:
    """Functions of a state that several equations use, computed once per state."""

    alpha: np.ndarray
    r: np.ndarray  #: ``R_E + h``
    qbar_s: np.ndarray  #: ``qbar S``
    sin_g: np.ndarray
    cos_g: np.ndarray
    sin_a: np.ndarray
    cos_a: np.ndarray


class BatchPlant:
    """The plants of a batch, built from each run's scalar :class:`~hsv_ros.plant.Plant`."""

    def __init__(self, plants: list[Plant]) -> None:
        first = plants[0]
        self.dt, self.substeps = first.dt, first.substeps
        self.period_ns = round(first.dt * 1e9)
        self.constants = first.vehicle.constants
        if any(p.dt != self.dt or p.substeps != self.substeps or p.vehicle.constants != self.constants
               for p in plants):
            raise ValueError('a batch shares the control period, the substeps and the vehicle constants')

        def column(get: Callable[[Plant], float]) -> np.ndarray:
            return np.array([get(p) for p in plants], dtype=float)

        self.coef = {f.name: np.array([getattr(p.vehicle.coefficients, f.name) for p in plants], dtype=float)
                     for f in fields(Coefficients)}
        k = self.coef
        # The three quadratics in alpha of (2), C_D, C_M(alpha) and C_M(Q)'s factor, evaluated at once.
        self.quad2 = np.array([k['C_Da2'], k['C_Ma2'], k['C_MQa2']])
        self.quad1 = np.array([k['C_Da'], k['C_Ma'], k['C_MQa']])
        self.quad0 = np.array([k['C_D0'], k['C_M0'], k['C_MQ0']])
        self.tau = column(lambda p: p.elevator.time_constant)
        self.de_limit = column(lambda p: p.elevator.limit)
        self.de_rate_limit = column(lambda p: p.elevator.rate_limit)
        self.de_rate_low = -self.de_rate_limit
        self.beta_min = column(lambda p: p.engine.beta_min)
        self.beta_max = column(lambda p: p.engine.beta_max)
        #: Limits of the actuator states ``[delta_e, beta]`` (rows 5 and 6 of the state).
        self.out_low = np.array([-self.de_limit, self.beta_min])
        self.out_high = np.array([self.de_limit, self.beta_max])
        # Engine.acceleration: -2.0 * zeta * wn * beta_dot - wn * wn * (beta - beta_cmd).
        self.damping_term = column(lambda p: -2.0 * p.engine.damping * p.engine.natural_frequency)
        self.wn2 = column(lambda p: p.engine.natural_frequency * p.engine.natural_frequency)
        self.x = np.array([p.x for p in plants], dtype=float).T.copy()
        self.k = first.k

    def take(self, keep: np.ndarray) -> None:
        """Keep only the runs (columns) selected by ``keep``."""
        self.coef = {n: v[keep] for n, v in self.coef.items()}
        for name, value in list(vars(self).items()):
            if isinstance(value, np.ndarray):
                setattr(self, name, value[..., keep])

    @property
    def t(self) -> float:
        return self.k * self.period_ns * 1e-9

    def aero(self, x: np.ndarray) -> Aero:
        """The state functions the vehicle equations, the reference and the controller share."""
        c = self.constants
        gamma, h = x[1], x[2]
        alpha = x[3] - gamma
        return Aero(alpha, c.R_E + h, dynamic_pressure_area(c, x[0], h), np.sin(gamma), np.cos(gamma),
                    np.sin(alpha), np.cos(alpha))

    def derivatives(self, x: np.ndarray, de_cmd: np.ndarray, b_cmd: np.ndarray, a: Aero) -> np.ndarray:
        """``Plant._f`` at ``x`` (whose :meth:`aero` is ``a``): (1) plus the actuator dynamics."""
        c, k = self.constants, self.coef
        v, q, de, b, b_dot = x[0], x[4], x[5], x[6], x[7]
        alpha, r, qbar_s = a.alpha, a.r, a.qbar_s
        delta_e, beta = clip(x[5:7], self.out_low, self.out_high)
        lift = qbar_s * (k['C_La'] * alpha)
        c_D, cm_alpha, cm_q_factor = (self.quad2 * alpha + self.quad1) * alpha + self.quad0
        drag = qbar_s * c_D
        c_T = k['C_Tb'] * beta
        upper = beta >= 1.0  # Coefficients.C_T's upper piece (rare: no np.where unless needed)
        if upper.any():
            c_T = np.where(upper, k['C_T0_hi'] + k['C_Tb_hi'] * beta, c_T)
        thrust = qbar_s * c_T
        cm_q = c.cbar / (2.0 * v) * q * cm_q_factor
        moment = qbar_s * c.cbar * (cm_alpha + cm_q + k['c_e'] * (delta_e - alpha))
        rr = r * r
        d = np.empty_like(x)
        np.subtract((thrust * a.cos_a - drag) / c.mass, c.mu * a.sin_g / rr, out=d[0])
        np.subtract((lift + thrust * a.sin_a) / (c.mass * v), (c.mu - v * v * r) * a.cos_g / (v * r * r), out=d[1])
        np.multiply(v, a.sin_g, out=d[2])
        d[3] = q
        np.divide(moment, c.Iyy, out=d[4])
        np.minimum(np.maximum((de_cmd - de) / self.tau, self.de_rate_low), self.de_rate_limit, out=d[5])
        d[6] = b_dot
        np.subtract(self.damping_term * b_dot, self.wn2 * (b - b_cmd), out=d[7])
        return d

    def step(self, delta_e_cmd: np.ndarray, beta_cmd: np.ndarray, at_sample: Aero) -> None:
        """``Plant.step``: one control period with the commands clipped and held.

        :param at_sample: :meth:`aero` of the current state (the first stage starts from it).
        """
        de_cmd, b_cmd = clip(np.array([delta_e_cmd, beta_cmd]), self.out_low, self.out_high)
        h = self.dt / self.substeps
        half = 0.5 * h
        sixth = h / 6.0
        x, f, aero = self.x, self.derivatives, self.aero
        a = at_sample
        for i in range(self.substeps):
            if i:
                a = aero(x)
            k1 = f(x, de_cmd, b_cmd, a)
            x2 = x + half * k1
            k2 = f(x2, de_cmd, b_cmd, aero(x2))
            x3 = x + half * k2
            k3 = f(x3, de_cmd, b_cmd, aero(x3))
            x4 = x + h * k3
            k4 = f(x4, de_cmd, b_cmd, aero(x4))
            x = x + sixth * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.x = x
        self.k += 1

    def output(self) -> np.ndarray:
        """``Plant.output`` as rows in :data:`hsv_ros.signals.STATE` order."""
        v, gamma, h, theta, q, _, _, b_dot = self.x
        delta_e, beta = clip(self.x[5:7], self.out_low, self.out_high)
        return np.array([v, h, gamma, theta, q, theta - gamma, delta_e, beta, b_dot])
