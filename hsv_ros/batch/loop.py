"""Reference generator (3) and I&I controller for a batch of runs, the additions of issue 10 included.

Column ``i`` of every array is run ``i``. The equations and their operation
order are those of :mod:`hsv_ros.reference`, :mod:`hsv_ros.governor`,
:mod:`hsv_ros.control.ii_module` and :mod:`hsv_ros.control.controller` (see
there for the derivations); dot products over a regressor are written as sums
in index order. Each run's switches are columns (``paper_literal`` already
applied by :mod:`hsv_ros.components`); what only a run at an actuator limit
needs (governor, projection of the update) is computed only in the steps where
one is, and selected per run with ``np.where``.
"""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from hsv_ros.actuators import AT_LIMIT, ActuatorLimits
from hsv_ros.batch.plant import Aero
from hsv_ros.control import IIController
from hsv_ros.control.ii_module import IIModule
from hsv_ros.filters import StateSpaceFilter
from hsv_ros.governor import GovernedPrefilter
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


class BatchLimits:
    """:class:`~hsv_ros.actuators.ActuatorLimits` per run: which actuator output sits at a limit."""

    def __init__(self, limits: list[ActuatorLimits]) -> None:
        # _side's thresholds for the state rows [delta_e, beta], computed as there: hi - AT_LIMIT, lo + AT_LIMIT.
        self.high = np.array([[m.elevator - AT_LIMIT, m.beta_max - AT_LIMIT] for m in limits]).T.copy()
        self.low = np.array([[-m.elevator + AT_LIMIT, m.beta_min + AT_LIMIT] for m in limits]).T.copy()

    def take(self, keep: np.ndarray) -> None:
        self.high, self.low = self.high[:, keep], self.low[:, keep]

    def saturation(self, s: np.ndarray) -> Sides | None:
        """``ActuatorLimits.saturation`` of the state rows ``s``: ``(engine, elevator)`` rows of ``+1``,
        ``-1`` or ``0``; ``None`` when no run's actuator sits at a limit (most steps)."""
        outputs = s[6:8]
        upper, lower = outputs >= self.high, outputs <= self.low
        if not (upper.any() or lower.any()):
            return None
        side = np.where(upper, 1.0, np.where(lower, -1.0, 0.0))
        return side[1], side[0]


#: ``(engine, elevator)`` saturation sides, one entry per run.
Sides = tuple[np.ndarray, np.ndarray]


class BatchPrefilter:
    """:class:`~hsv_ros.governor.GovernedPrefilter` per run: the paper's prefilter plus the gated CRM term."""

    def __init__(self, prefilters: list[GovernedPrefilter]) -> None:
        self.gain = _column(p.gain for p in prefilters)
        self.filter = BatchFilter([p.filter for p in prefilters])
        self.governed_ad = np.array([p.governed[0] for p in prefilters], dtype=float).transpose(1, 2, 0).copy()
        self.governed_bd = np.array([p.governed[1] for p in prefilters], dtype=float).transpose(1, 2, 0).copy()

    def take(self, keep: np.ndarray) -> None:
        self.gain = self.gain[keep]
        self.filter.take(keep)
        self.governed_ad, self.governed_bd = self.governed_ad[..., keep], self.governed_bd[..., keep]

    def output(self, y: np.ndarray, governed: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """``(y_c, y_c')``; ``governed`` ``None`` when no run is."""
        y_c, x_2 = self.filter.x
        if governed is None:
            return y_c, x_2
        return y_c, np.where(governed, x_2 + self.gain * (y - y_c), x_2)

    def advance(self, u: np.ndarray, y: np.ndarray, governed: np.ndarray | None) -> None:
        """The paper's ``Ad x + Bd u``; a governed run's ``Ad_g x + Bd_g [u, y]``."""
        x = self.filter.x
        self.filter.advance(u)
        if governed is not None:
            ad, bd = self.governed_ad, self.governed_bd
            waiting = (ad * x).sum(axis=1) + (bd[:, 0] * u + bd[:, 1] * y)
            self.filter.x = np.where(governed, waiting, self.filter.x)


class BatchReference:
    """:class:`~hsv_ros.reference.ReferenceGenerator` per run, each started as the direct engine starts it."""

    def __init__(self, generators: list[ReferenceGenerator]) -> None:
        self.dt = generators[0].dt
        self.k_h = _column(g.params.k_h for g in generators)
        self.k_i = _column(g.params.k_i for g in generators)
        self.governor = np.array([g.options.governor for g in generators])
        self.any_governor = bool(self.governor.any())
        self.V_filter = BatchPrefilter([g.V_filter for g in generators])
        self.h_filter = BatchPrefilter([g.h_filter for g in generators])
        self.engagement = BatchFilter([g.engagement for g in generators])
        self.V_cmd = _column(g.V_cmd for g in generators)
        self.h_cmd = _column(g.h_cmd for g in generators)
        self.integral = _column(g.integral for g in generators)

    def take(self, keep: np.ndarray) -> None:
        for name in ('k_h', 'k_i', 'governor', 'V_cmd', 'h_cmd', 'integral'):
            setattr(self, name, getattr(self, name)[keep])
        self.any_governor = bool(self.governor.any())
        self.V_filter.take(keep)
        self.h_filter.take(keep)
        self.engagement.take(keep)

    def _governed(self, s: np.ndarray, sides: Sides | None) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``ReferenceGenerator._governed`` per run; ``None`` for a prefilter no run governs now."""
        if sides is None or not self.any_governor:
            return None, None
        engine, elevator = sides
        V_lag = self.V_filter.filter.x[0] - s[0]
        h_lag = self.h_filter.filter.x[0] + self.engagement.x[0] - s[1]
        V_gov = self.governor & (engine * V_lag > 0.0)
        h_gov = self.governor & (elevator * h_lag > 0.0)
        return (V_gov if V_gov.any() else None), (h_gov if h_gov.any() else None)

    def step(self, s: np.ndarray, a: Aero, sides: Sides | None) -> np.ndarray:
        """``ReferenceGenerator.step``: rows in :data:`hsv_ros.signals.REFERENCE` order.

        :param sides: :meth:`BatchLimits.saturation` of the state ``s``.
        """
        V, h = s[0], s[1]
        V_gov, h_gov = self._governed(s, sides)
        V_c, V_c_dot = self.V_filter.output(V, V_gov)
        e, e_dot = self.engagement.x
        h_f, h_f_dot = self.h_filter.output(h - e, h_gov)
        h_c, h_c_dot = h_f + e, h_f_dot + e_dot
        e_h = h - h_c
        e_h_dot = V * a.sin_g - h_c_dot
        sigma = self.k_h * e_h + self.k_i * self.integral
        gamma_c = -np.arctan(sigma)
        integrated = e_h if h_gov is None else np.where(h_gov, 0.0, e_h)
        gamma_c_dot = -(self.k_h * e_h_dot + self.k_i * integrated) / (1.0 + sigma * sigma)
        zeros = np.zeros_like(V)
        ref = np.array([V_c, V_c_dot, h_c, h_c_dot, gamma_c, gamma_c_dot,
                        zeros if V_gov is None else V_gov.astype(float),
                        zeros if h_gov is None else h_gov.astype(float)])
        advanced = self.integral + self.dt * e_h
        self.integral = advanced if h_gov is None else np.where(h_gov, self.integral, advanced)
        self.V_filter.advance(self.V_cmd, V, V_gov)
        self.h_filter.advance(self.h_cmd, h - e, h_gov)
        self.engagement.advance(np.zeros_like(V))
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

    def step(self, e: np.ndarray, phi: np.ndarray, c: np.ndarray | float = 0.0,
             saturation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``IIModule.step``; ``saturation`` rows of ``+1``/``-1``/``0`` (``None``: no run's actuator
        sits at a limit, or the paper's law)."""
        k, r, lam = self.k, self.r, self.lam
        e_f, phi_f = self.e_f, self.phi_f
        estimate = self.P_hat + r * e_f * phi_f
        e_f_dot = -lam * e_f + e
        phi_f_sq = _dot(phi_f, phi_f)
        u = -_dot(phi, estimate) - r * phi_f_sq * (k * e_f + c + e_f_dot)
        u_f = -_dot(phi_f, estimate)
        P_hat_dot = r * ((k * e_f + c + lam * e_f) * phi_f - e_f * phi)
        if saturation is not None:
            toward = -_dot(phi, P_hat_dot)
            windup = saturation * toward > 0.0
            if windup.any():
                removed = (toward / _dot(phi, phi)) * phi
                P_hat_dot = np.where(windup, P_hat_dot + removed, P_hat_dot)
                u = np.where(windup, u - _dot(phi_f, removed), u)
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
        self.saturation_aware = np.array([c.options.saturation_aware for c in controllers])
        # Normalised adaptation (q_ref > 0): r_V, r_gamma, k_gamma and r_Q scheduled on qbar, as there.
        self.normalised = np.array([c.options.q_ref != 0.0 for c in controllers])
        self.q_ref = _column(c.options.q_ref for c in controllers)
        self.r_gamma = _column(c.params.r_gamma for c in controllers)
        self.r_Q = _column(c.params.r_Q for c in controllers)
        self.r_V = _column(c.params.r_V for c in controllers)
        self.r_Q_factor = _column(c.options.r_Q_factor for c in controllers)
        self.velocity = BatchModule([c.velocity for c in controllers])
        self.fpa = BatchModule([c.fpa for c in controllers])
        self.pitch_rate = BatchModule([c.pitch_rate for c in controllers])
        self.lag_a = _column(c.theta_err_lag.a for c in controllers)
        self.lag_b = _column(c.theta_err_lag.b for c in controllers)
        self.theta_err_f = _column(c.theta_err_f for c in controllers)
        self.command_filter = BatchFilter([c.command_filter for c in controllers])
        self.started = controllers[0].started
        self._flags()

    _PER_RUN = ('k_V', 'k_gamma', 'k_theta', 'k_Q', 'saturation_aware', 'normalised', 'q_ref', 'r_gamma', 'r_Q',
                'r_V', 'r_Q_factor', 'lag_a', 'lag_b', 'theta_err_f')

    def take(self, keep: np.ndarray) -> None:
        for name in self._PER_RUN:
            setattr(self, name, getattr(self, name)[keep])
        for part in (self.velocity, self.fpa, self.pitch_rate, self.command_filter):
            part.take(keep)
        self._flags()

    def _flags(self) -> None:
        self.any_aware, self.all_aware = bool(self.saturation_aware.any()), bool(self.saturation_aware.all())
        self.any_normalised, self.all_normalised = bool(self.normalised.any()), bool(self.normalised.all())

    def _scheduled(self, scheduled: np.ndarray, constant: np.ndarray) -> np.ndarray:
        """A normalised run's gain ``scheduled``, the others' ``constant``."""
        return scheduled if self.all_normalised else np.where(self.normalised, scheduled, constant)

    def _schedule(self, ratio: np.ndarray) -> np.ndarray:
        """``IIController._schedule`` per normalised run (``qbar = ratio q_ref``); returns ``k_gamma``."""
        self.velocity.r = self._scheduled(self.r_V * np.minimum(1.0, 1.0 / ratio**2), self.r_V)
        self.fpa.r = self._scheduled(self.r_gamma * ratio, self.r_gamma)
        self.fpa.k = self._scheduled(self.k_gamma * ratio, self.k_gamma)
        self.pitch_rate.r = self._scheduled(self.r_Q * self.r_Q_factor / ratio**2, self.r_Q)
        return self.fpa.k

    def _gated(self, side: np.ndarray) -> np.ndarray | None:
        """A saturation-aware run's ``side``, 0 for the others; ``None`` when no such run is at a limit."""
        gated = side if self.all_aware else np.where(self.saturation_aware, side, 0.0)
        return gated if gated.any() else None

    def step(self, s: np.ndarray, a: Aero, ref: np.ndarray, sides: Sides | None,
             internals: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """``IIController.step`` from the state rows ``s`` (whose plant :meth:`~BatchPlant.aero` is ``a``).

        :param sides: :meth:`BatchLimits.saturation` of the state ``s``.
        :return: the command rows ``[delta_e_cmd, beta_cmd]`` and, if asked, the internals rows in
            :attr:`IIController.INTERNALS` order.
        """
        c = self.constants
        V, gamma, theta, Q, alpha = s[0], s[2], s[3], s[4], s[5]
        V_c, V_c_dot, gamma_c, gamma_c_dot = ref[0], ref[1], ref[4], ref[5]
        cos_a, qbar_s, r = a.cos_a, a.qbar_s, a.r
        qs_m = qbar_s / c.mass
        engine_side = elevator_side = None
        if sides is not None and self.any_aware:
            engine_side, elevator_side = self._gated(sides[0]), self._gated(sides[1])

        k_gamma = self._schedule(qbar_s / (self.q_ref * c.S)) if self.any_normalised else self.k_gamma
        V_err = V - V_c
        phi_V = np.array([qs_m * cos_a, -qs_m * alpha * alpha, -qs_m * alpha, -qs_m,
                          -(c.mu * a.sin_g / (r * r) + V_c_dot - self.k_V * (V - V_c))])
        u_V, u_Vf, V_err_f, P_V = self.velocity.step(V_err, phi_V, saturation=engine_side)
        beta_cmd = u_V / (qs_m * cos_a)

        gamma_err = gamma - gamma_c
        phi_gamma = (-(c.mu - V * V * r) * a.cos_g / (V * r * r) - gamma_c_dot
                     + k_gamma * (gamma - gamma_c))[None]
        u_g, u_gf, gamma_err_f, P_gamma = self.fpa.step(gamma_err, phi_gamma, saturation=elevator_side)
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
        u_Q, u_Qf, Q_err_f, P_Q = self.pitch_rate.step(Q_err, phi_Q, theta_err_f, saturation=elevator_side)
        delta_e_cmd = u_Q * c.Iyy / (qbar_s * c.cbar)

        command = np.array([delta_e_cmd, beta_cmd])
        if not internals:
            return command, None
        return command, np.concatenate([
            np.array([u_V, u_Vf, V_err_f, u_g, u_gf, gamma_err_f, theta_c, theta_c_f, theta_c_dot,
                      theta_err_f, Q_c, Q_c_dot, u_Q, u_Qf, Q_err_f]), P_V, P_gamma, P_Q])

