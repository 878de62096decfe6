"""I&I adaptive tracking controller of Section 3: velocity loop and FPA backstepping.

The controller knows the vehicle's mass, geometry and atmosphere
(:class:`~hsv_ros.vehicle.VehicleConstants`) and only the signs of ``C_Tb``,
``C_La`` and ``c_e``; every aerodynamic coefficient is estimated from zero.

Velocity (4)-(19): ``V~ = V - V_c``, ``u_V = qbar S beta cos(alpha) / m``,

    Phi_V = [qS/m cos a, -qS/m a^2, -qS/m a, -qS/m, -(mu sin g / r^2 + V_c' - k_V V~)].

FPA step 1 (20)-(34): ``g~ = gamma - gamma_c``, ``u_g = qbar S (theta_c - gamma) / (m V)``,

    Phi_g = -(mu - V^2 r) cos g / (V r^2) - gamma_c' + k_g g~.

FPA step 2 (35)-(42): ``theta~ = theta - theta_c``, ``Q_c = theta_c' - k_theta theta~``.

FPA step 3 (43)-(55): ``Q~ = Q - Q_c``, ``u_Q = qbar S cbar delta_e / Iyy``,

    Phi_Q = [qSc/I a^2, qSc/I a, qSc/I, qSc^2 Q/(2VI) [a^2, a, 1], k_Q Q~ - Q_c' + theta~].

Inputs from the stabilising signals: ``beta_c = m u_V / (qbar S cos a)``,
``theta_c = gamma + m V u_g / (qbar S)``, ``delta_e_c = Iyy u_Q / (qbar S cbar)``.

Derivatives of the virtual control: the paper does not say how ``theta_c'`` and
``Q_c'`` are obtained. Here ``theta_c`` passes through a third-order binomial
command filter ``wn^3 / (s + wn)^3`` whose state is ``[theta_c^f, theta_c^f',
theta_c^f'']``; steps 2 and 3 track the filter output ``theta_c^f``, so the
derivatives they need are exact and noise-free:
``Q_c = theta_c^f' - k_theta (theta - theta_c^f)`` and
``Q_c' = theta_c^f'' - k_theta (Q - theta_c^f')``. Differencing ``theta_c`` instead
would amplify the step-to-step jitter of the adaptive law by ``1/T``; a
third-order filter is the lowest order that gives a bounded second derivative
from a step in ``theta_c``. At ``wn = 25`` rad/s it adds a lag of ``3/wn = 0.12 s``,
fast against the FPA loop.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import ClassVar

import numpy as np

from hsv_ros.actuators import ActuatorLimits
from hsv_ros.control.base import ActuatorCommand
from hsv_ros.control.ii_module import IIModule, ModuleOutput
from hsv_ros.filters import FirstOrderLag, binomial_third_order
from hsv_ros.parameters import Config, require_positive
from hsv_ros.plant import PlantState
from hsv_ros.reference import Reference
from hsv_ros.vehicle import VehicleConstants


def velocity_regressor(s: PlantState, ref: Reference, k_V: float, c: VehicleConstants) -> np.ndarray:
    """``Phi_V`` of (4)."""
    qs_m = c.dynamic_pressure(s.V, s.h) * c.S / c.mass
    r = c.R_E + s.h
    a = s.alpha
    return np.array([qs_m * math.cos(a), -qs_m * a * a, -qs_m * a, -qs_m,
                     -(c.mu * math.sin(s.gamma) / (r * r) + ref.V_c_dot - k_V * (s.V - ref.V_c))])


def fpa_regressor(s: PlantState, ref: Reference, k_gamma: float, c: VehicleConstants) -> np.ndarray:
    """``Phi_gamma`` of (20)."""
    r = c.R_E + s.h
    return np.array([-(c.mu - s.V * s.V * r) * math.cos(s.gamma) / (s.V * r * r)
                     - ref.gamma_c_dot + k_gamma * (s.gamma - ref.gamma_c)])


def pitch_rate_regressor(s: PlantState, Q_err: float, Q_c_dot: float, theta_err: float, k_Q: float,
                         c: VehicleConstants) -> np.ndarray:
    """``Phi_Q`` of (43)."""
    qbar_s = c.dynamic_pressure(s.V, s.h) * c.S
    m_a = qbar_s * c.cbar / c.Iyy
    m_q = qbar_s * s.Q * c.cbar * c.cbar / (2.0 * s.V * c.Iyy)
    a = s.alpha
    return np.array([m_a * a * a, m_a * a, m_a, m_q * a * a, m_q * a, m_q, k_Q * Q_err - Q_c_dot + theta_err])


@dataclass(frozen=True)
class ControllerParams:
    """Gains of the I&I controller (see ``config/hsv_params.yaml`` for the reasoning)."""

    lam: float = 20.0  #: regressor-filter pole lambda, rad/s
    k_V: float = 0.08
    r_V: float = 0.5205
    k_gamma: float = 0.3
    r_gamma: float = 1.538e8
    k_theta: float = 0.25
    k_Q: float = 3.0
    r_Q: float = 10.62
    command_filter_wn: float = 25.0  #: theta_c command filter, rad/s

    def __post_init__(self) -> None:
        require_positive(self, 'controller')


@dataclass(frozen=True)
class ControllerOptions:
    """The additions to the paper's law; the defaults are the paper's (off)."""

    saturation_aware: bool = False  #: see :mod:`hsv_ros.control.ii_module`
    #: dynamic pressure (Pa) at which the gains hold; elsewhere ``r_Q f (q_ref / qbar)^2``,
    #: ``r_gamma qbar / q_ref``, ``k_gamma qbar / q_ref`` and ``r_V min(1, (q_ref / qbar)^2)``
    #: (docs/design.md, "Normalised adaptation"). 0: the paper (constant gains)
    q_ref: float = 0.0
    r_Q_factor: float = 1.0  #: with ``q_ref``: ``r_Q`` times this at ``q_ref`` (the additions' tuning)
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)

    @classmethod
    def from_config(cls, c: Config) -> ControllerOptions:
        return cls(saturation_aware=c.addition('saturation_aware_adaptation'),
                   q_ref=c.adaptation_q_ref if c.addition('normalised_adaptation') else 0.0,
                   r_Q_factor=c.adaptation_r_Q_factor if c.addition('normalised_adaptation') else 1.0,
                   limits=ActuatorLimits.from_config(c))


@dataclass(frozen=True)
class ControllerOutput:
    """Command plus the internals published on ``/hsv/controller/internals``."""

    command: ActuatorCommand
    velocity: ModuleOutput
    fpa: ModuleOutput
    pitch_rate: ModuleOutput
    theta_c: float
    theta_c_f: float
    theta_c_dot: float
    Q_c: float
    Q_c_dot: float
    theta_err_f: float

    def internal_values(self) -> list[float]:
        """The internals in the order of :attr:`IIController.INTERNALS`."""
        v, g, q = self.velocity, self.fpa, self.pitch_rate
        return [v.u, v.u_f, v.e_f, g.u, g.u_f, g.e_f, self.theta_c, self.theta_c_f, self.theta_c_dot,
                self.theta_err_f, self.Q_c, self.Q_c_dot, q.u, q.u_f, q.e_f,
                *v.estimate.tolist(), *g.estimate.tolist(), *q.estimate.tolist()]

    def internals(self) -> dict[str, float]:
        """Named internals (names documented in the README)."""
        return dict(zip(IIController.INTERNALS, self.internal_values()))


class IIController:
    """The three adaptive modules and the backstepping step, stepped at the control rate.

    Implements :class:`hsv_ros.control.base.Controller` (registered as ``ii``).
    """

    #: Names of ``/hsv/controller/internals`` in publication order (documented in the README).
    INTERNALS: ClassVar[tuple[str, ...]] = (
        'u_V', 'u_Vf', 'V_err_f',
        'u_gamma', 'u_gamma_f', 'gamma_err_f',
        'theta_c', 'theta_c_f', 'theta_c_dot', 'theta_err_f', 'Q_c', 'Q_c_dot',
        'u_Q', 'u_Qf', 'Q_err_f',
        *(f'P_V_{i}' for i in range(5)), 'P_gamma_0', *(f'P_Q_{i}' for i in range(7)),
    )
    #: Gains that may change mid-run (applied from the next step on); the rest set filter poles.
    RUNTIME_GAINS: ClassVar[tuple[str, ...]] = ('k_V', 'r_V', 'k_gamma', 'r_gamma', 'k_theta', 'k_Q', 'r_Q')

    def __init__(self, params: ControllerParams, dt: float, constants: VehicleConstants | None = None,
                 options: ControllerOptions = ControllerOptions()) -> None:
        self.params = params
        self.options = options
        self.dt = dt
        self.constants = constants or VehicleConstants()
        self.reset()

    @classmethod
    def from_config(cls, config: Config) -> IIController:
        """The controller with the configured gains, every estimate at zero."""
        params = ControllerParams(**{f.name: getattr(config, f.name) for f in fields(ControllerParams)})
        return cls(params, config.control_period, options=ControllerOptions.from_config(config))

    def reset(self) -> None:
        """Every estimate, regressor filter and command filter back to zero (the gains stay)."""
        p, dt = self.params, self.dt
        self.velocity = IIModule(5, p.k_V, p.r_V, p.lam, dt)
        self.fpa = IIModule(1, p.k_gamma, p.r_gamma, p.lam, dt)
        self.pitch_rate = IIModule(7, p.k_Q, p.r_Q, p.lam, dt)
        self.theta_err_lag = FirstOrderLag(p.lam, dt)
        self.theta_err_f = 0.0
        self.command_filter = binomial_third_order(p.command_filter_wn, dt)
        self.started = False

    def set_gains(self, **gains: float) -> None:
        """Change error and adaptation gains mid-run; estimates and filter states are kept.

        :raises ValueError: for a name outside :attr:`RUNTIME_GAINS` or a non-positive value.
        """
        bad = set(gains) - set(self.RUNTIME_GAINS)
        if bad:
            raise ValueError(f'not a runtime gain: {sorted(bad)}')
        self.params = replace(self.params, **gains)
        p = self.params
        for module, k, r in ((self.velocity, p.k_V, p.r_V), (self.fpa, p.k_gamma, p.r_gamma),
                             (self.pitch_rate, p.k_Q, p.r_Q)):
            module.k, module.r = k, r

    def _schedule(self, ratio: float) -> float:
        """Normalised adaptation at ``qbar = ratio q_ref``: set the scheduled gains, return ``k_gamma``."""
        p = self.params
        self.velocity.r = p.r_V * min(1.0, 1.0 / ratio**2)
        self.fpa.r = p.r_gamma * ratio
        self.fpa.k = p.k_gamma * ratio
        self.pitch_rate.r = p.r_Q * self.options.r_Q_factor / ratio**2
        return self.fpa.k

    def step(self, s: PlantState, ref: Reference) -> ControllerOutput:
        """Commands at ``t_k`` from the state and reference at ``t_k``; then advance."""
        c, p = self.constants, self.params
        cos_a = math.cos(s.alpha)
        qbar_s = c.dynamic_pressure(s.V, s.h) * c.S
        qs_m = qbar_s / c.mass

        engine, elevator = (self.options.limits.saturation(s.delta_e, s.beta) if self.options.saturation_aware
                            else (0, 0))
        k_gamma = self._schedule(qbar_s / (self.options.q_ref * c.S)) if self.options.q_ref else p.k_gamma
        V_err = s.V - ref.V_c
        out_V = self.velocity.step(V_err, velocity_regressor(s, ref, p.k_V, c), saturation=engine)
        beta_cmd = out_V.u / (qs_m * cos_a)

        gamma_err = s.gamma - ref.gamma_c
        out_gamma = self.fpa.step(gamma_err, fpa_regressor(s, ref, k_gamma, c), saturation=elevator)
        theta_c = s.gamma + out_gamma.u * s.V / qs_m

        if not self.started:
            self.command_filter.reset(theta_c)
            self.started = True
        theta_c_f, theta_c_dot, theta_c_ddot = (float(v) for v in self.command_filter.x)
        self.command_filter.advance(theta_c)
        theta_err = s.theta - theta_c_f
        Q_c = theta_c_dot - p.k_theta * theta_err
        Q_c_dot = theta_c_ddot - p.k_theta * (s.Q - theta_c_dot)
        theta_err_f = self.theta_err_f
        self.theta_err_f = self.theta_err_lag.a * theta_err_f + self.theta_err_lag.b * theta_err

        Q_err = s.Q - Q_c
        phi_Q = pitch_rate_regressor(s, Q_err, Q_c_dot, theta_err, p.k_Q, c)
        out_Q = self.pitch_rate.step(Q_err, phi_Q, theta_err_f, saturation=elevator)
        delta_e_cmd = out_Q.u * c.Iyy / (qbar_s * c.cbar)

        return ControllerOutput(
            command=ActuatorCommand(s.t, delta_e_cmd, beta_cmd), velocity=out_V, fpa=out_gamma,
            pitch_rate=out_Q, theta_c=theta_c, theta_c_f=theta_c_f, theta_c_dot=theta_c_dot,
            Q_c=Q_c, Q_c_dot=Q_c_dot, theta_err_f=theta_err_f)
