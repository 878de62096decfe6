"""Reference generator (3) and I&I controller for a batch of runs.

Column ``i`` of every array is run ``i``. The equations and their operation
order are those of :mod:`hsv_ros.reference`, :mod:`hsv_ros.control.ii_module`
and :mod:`hsv_ros.control.controller` (see there for the derivations); dot
products over a regressor are written as sums in index order.
"""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from hsv_ros.batch.plant import Aero
from hsv_ros.control import IIController
from hsv_ros.control.ii_module import IIModule
from hsv_ros.filters import StateSpaceFilter
from hsv_ros.reference import ReferenceGenerator
from hsv_ros.vehicle import VehicleConstants


def _column(values: Iterable[float]) -> np.ndarray:
    return np.array(list(values), dtype=float)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sum_i a[i] b[i]`` per column, added in index order.

    numpy reduces over an axis that is not the innermost one row by row, in order
    (pairwise summation applies only along the contiguous axis); ``tests/test_batch.py``
    checks that this is still so.
    """
    out: np.ndarray = (a * b).sum(axis=0)
    return out


class BatchFilter:
    """:class:`~hsv_ros.filters.StateSpaceFilter` per run: ``x <- Ad x + Bd u``."""

    def __init__(self, filters: list[StateSpaceFilter]) -> None:
        self.ad = np.array([f.ad for f in filters], dtype=float).transpose(1, 2, 0).copy()
        self.bd = np.array([f.bd for f in filters], dtype=float).T.copy()
        self.x = np.array([f.x for f in filters], dtype=float).T.copy()

    def take(self, keep: np.ndarray) -> None:
        self.ad, self.bd, self.x = self.ad[..., keep], self.bd[:, keep], self.x[:, keep]

    def advance(self, u: np.ndarray) -> None:
        self.x = (self.ad * self.x).sum(axis=1) + self.bd * u


class BatchReference:
    """:class:`~hsv_ros.reference.ReferenceGenerator` per run."""

    def __init__(self, generators: list[ReferenceGenerator]) -> None:
        self.dt = generators[0].dt
        self.k_h = _column(g.params.k_h for g in generators)
        self.k_i = _column(g.params.k_i for g in generators)
        self.V_filter = BatchFilter([g.V_filter for g in generators])
        self.h_filter = BatchFilter([g.h_filter for g in generators])
        self.V_cmd = _column(g.V_cmd for g in generators)
        self.h_cmd = _column(g.h_cmd for g in generators)
        self.integral = _column(g.integral for g in generators)

    def take(self, keep: np.ndarray) -> None:
        for name in ('k_h', 'k_i', 'V_cmd', 'h_cmd', 'integral'):
            setattr(self, name, getattr(self, name)[keep])
        self.V_filter.take(keep)
        self.h_filter.take(keep)

    def step(self, s: np.ndarray, a: Aero) -> np.ndarray:
        """``ReferenceGenerator.step``: rows ``[V_c, V_c_dot, h_c, h_c_dot, gamma_c, gamma_c_dot]``."""
        V, h = s[0], s[1]
        V_c, V_c_dot = self.V_filter.x
        h_c, h_c_dot = self.h_filter.x
        e_h = h - h_c
        e_h_dot = V * a.sin_g - h_c_dot
        sigma = self.k_h * e_h + self.k_i * self.integral
        gamma_c = -np.arctan(sigma)
        gamma_c_dot = -(self.k_h * e_h_dot + self.k_i * e_h) / (1.0 + sigma * sigma)
        ref = np.array([V_c, V_c_dot, h_c, h_c_dot, gamma_c, gamma_c_dot])
        self.integral = self.integral + self.dt * e_h
        self.V_filter.advance(self.V_cmd)
        self.h_filter.advance(self.h_cmd)
        return ref


class BatchModule:
    """:class:`~hsv_ros.control.ii_module.IIModule` per run; returns ``(u, u_f, e_f, estimate)``."""

    def __init__(self, modules: list[IIModule]) -> None:
        self.dt = modules[0].dt
        self.k = _column(m.k for m in modules)
        self.r = _column(m.r for m in modules)
        self.lam = _column(m.lam for m in modules)
        self.a = _column(m.lag.a for m in modules)
        self.b = _column(m.lag.b for m in modules)
        self.e_f = _column(m.e_f for m in modules)
        self.phi_f = np.array([m.phi_f for m in modules], dtype=float).T.copy()
        self.P_hat = np.array([m.P_hat for m in modules], dtype=float).T.copy()

    def take(self, keep: np.ndarray) -> None:
        for name in ('k', 'r', 'lam', 'a', 'b', 'e_f'):
            setattr(self, name, getattr(self, name)[keep])
        self.phi_f, self.P_hat = self.phi_f[:, keep], self.P_hat[:, keep]

    def step(self, e: np.ndarray, phi: np.ndarray,
             c: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        k, r, lam = self.k, self.r, self.lam
        e_f, phi_f = self.e_f, self.phi_f
        estimate = self.P_hat + r * e_f * phi_f
        e_f_dot = -lam * e_f + e
        phi_f_sq = _dot(phi_f, phi_f)
        u = -_dot(phi, estimate) - r * phi_f_sq * (k * e_f + c + e_f_dot)
        u_f = -_dot(phi_f, estimate)
        P_hat_dot = r * ((k * e_f + c + lam * e_f) * phi_f - e_f * phi)
        self.P_hat = self.P_hat + self.dt * P_hat_dot
        self.e_f = self.a * e_f + self.b * e
        self.phi_f = self.a * phi_f + self.b * phi
        return u, u_f, e_f, estimate


class BatchController:
    """:class:`~hsv_ros.control.IIController` per run (all started or none)."""

    def __init__(self, controllers: list[IIController]) -> None:
        self.constants: VehicleConstants = controllers[0].constants
        if any(c.constants != self.constants for c in controllers):
            raise ValueError('a batch shares the vehicle constants')
        self.k_V = _column(c.params.k_V for c in controllers)
        self.k_gamma = _column(c.params.k_gamma for c in controllers)
        self.k_theta = _column(c.params.k_theta for c in controllers)
        self.k_Q = _column(c.params.k_Q for c in controllers)
        self.velocity = BatchModule([c.velocity for c in controllers])
        self.fpa = BatchModule([c.fpa for c in controllers])
        self.pitch_rate = BatchModule([c.pitch_rate for c in controllers])
        self.lag_a = _column(c.theta_err_lag.a for c in controllers)
        self.lag_b = _column(c.theta_err_lag.b for c in controllers)
        self.theta_err_f = _column(c.theta_err_f for c in controllers)
        self.command_filter = BatchFilter([c.command_filter for c in controllers])
        self.started = controllers[0].started

    def take(self, keep: np.ndarray) -> None:
        for name in ('k_V', 'k_gamma', 'k_theta', 'k_Q', 'lag_a', 'lag_b', 'theta_err_f'):
            setattr(self, name, getattr(self, name)[keep])
        for part in (self.velocity, self.fpa, self.pitch_rate, self.command_filter):
            part.take(keep)

    def step(self, s: np.ndarray, a: Aero, ref: np.ndarray,
             internals: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """``IIController.step`` from the state rows ``s`` (whose plant :meth:`~BatchPlant.aero` is ``a``).

        :return: the command rows ``[delta_e_cmd, beta_cmd]`` and, if asked, the internals rows in
            :attr:`IIController.INTERNALS` order.
        """
        c = self.constants
        V, gamma, theta, Q, alpha = s[0], s[2], s[3], s[4], s[5]
        V_c, V_c_dot, gamma_c, gamma_c_dot = ref[0], ref[1], ref[4], ref[5]
        cos_a, qbar_s, r = a.cos_a, a.qbar_s, a.r
        qs_m = qbar_s / c.mass

        V_err = V - V_c
        phi_V = np.array([qs_m * cos_a, -qs_m * alpha * alpha, -qs_m * alpha, -qs_m,
                          -(c.mu * a.sin_g / (r * r) + V_c_dot - self.k_V * (V - V_c))])
        u_V, u_Vf, V_err_f, P_V = self.velocity.step(V_err, phi_V)
        beta_cmd = u_V / (qs_m * cos_a)

        gamma_err = gamma - gamma_c
        phi_gamma = (-(c.mu - V * V * r) * a.cos_g / (V * r * r) - gamma_c_dot
                     + self.k_gamma * (gamma - gamma_c))[None]
        u_g, u_gf, gamma_err_f, P_gamma = self.fpa.step(gamma_err, phi_gamma)
        theta_c = gamma + u_g * V / qs_m

        if not self.started:
            self.command_filter.x = np.array([theta_c, np.zeros_like(theta_c), np.zeros_like(theta_c)])
            self.started = True
        theta_c_f, theta_c_dot, theta_c_ddot = self.command_filter.x
        self.command_filter.advance(theta_c)
        theta_err = theta - theta_c_f
        Q_c = theta_c_dot - self.k_theta * theta_err
        Q_c_dot = theta_c_ddot - self.k_theta * (Q - theta_c_dot)
        theta_err_f = self.theta_err_f
        self.theta_err_f = self.lag_a * theta_err_f + self.lag_b * theta_err

        Q_err = Q - Q_c
        m_a = qbar_s * c.cbar / c.Iyy
        m_q = qbar_s * Q * c.cbar * c.cbar / (2.0 * V * c.Iyy)
        phi_Q = np.array([m_a * alpha * alpha, m_a * alpha, m_a, m_q * alpha * alpha, m_q * alpha, m_q,
                          self.k_Q * Q_err - Q_c_dot + theta_err])
        u_Q, u_Qf, Q_err_f, P_Q = self.pitch_rate.step(Q_err, phi_Q, theta_err_f)
        delta_e_cmd = u_Q * c.Iyy / (qbar_s * c.cbar)

        command = np.array([delta_e_cmd, beta_cmd])
        if not internals:
            return command, None
        return command, np.concatenate([
            np.array([u_V, u_Vf, V_err_f, u_g, u_gf, gamma_err_f, theta_c, theta_c_f, theta_c_dot,
                      theta_err_f, Q_c, Q_c_dot, u_Q, u_Qf, Q_err_f]), P_V, P_gamma, P_Q])
