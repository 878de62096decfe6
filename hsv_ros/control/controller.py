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

Estimation (the FPA and altitude observers of docs/design.md section 5, with the observer on) is one call
before the law's equations, :func:`~hsv_ros.control.observers.observe`, which hands the law what it sees.

The step is one compiled function (:func:`step`, the signature of
:data:`hsv_ros.jit.CONTROL_STEP`) over a state vector (the three modules of
:mod:`~hsv_ros.control.ii_module`, the filtered pitch error, the command filter
and a started flag: ``X_*``) and a parameter vector (gains, the additions'
switches, limits, constants and discretised filters: ``P_*``);
:class:`IIController` is its shell (:class:`~hsv_ros.control.base.CompiledController`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from hsv_ros.actuators import ELEVATOR_LIMIT, ActuatorLimits, clip, saturation_elevator, saturation_engine
from hsv_ros.control import gains
from hsv_ros.control.base import CompiledController
from hsv_ros.control.ii_module import module_size, module_step
from hsv_ros.control.layout import (
    BOX_GAMMA,
    BOX_Q,
    BOX_SIZE,
    BOX_V,
    P_ALPHA_C_A,
    P_ALPHA_C_B,
    P_BOX_HIGH,
    P_BOX_LOW,
    P_COMMAND_FILTER,
    P_CONSTANTS,
    P_DEAD_ZONE,
    P_DT,
    P_GAMMA_OBSERVER,
    P_K_GAMMA,
    P_K_Q,
    P_K_THETA,
    P_K_V,
    P_LAG_A,
    P_LAG_B,
    P_LAM,
    P_LIMITS,
    P_MEAS_A,
    P_MEAS_B,
    P_PROJECTION,
    P_Q_REF,
    P_R_GAMMA,
    P_R_Q,
    P_R_Q_FACTOR,
    P_R_V,
    P_RATE_AWARE,
    P_REF_A,
    P_REF_B,
    P_ROBUST,
    P_SATURATION_AWARE,
    P_SIGMA,
)
from hsv_ros.control.observers import observe
from hsv_ros.control.robust import robust_module_step
from hsv_ros.control.truth import SIZES, parameter_box
from hsv_ros.filters import advance, binomial_third_order, first_order_lag
from hsv_ros.jit import jit, local_array
from hsv_ros.parameters import ParamSpec, require_positive, table
from hsv_ros.plant import N_OUTPUT, Y_ALPHA, Y_BETA, Y_DELTA_E, Y_GAMMA, Y_H, Y_Q, Y_THETA, Y_V
from hsv_ros.reference import R_GAMMA_C, R_GAMMA_C_DOT, R_V_C, R_V_C_DOT
from hsv_ros.vehicle import CBAR, IYY, MASS, MU, NOMINAL, R_E, S, VehicleConstants, dynamic_pressure

if TYPE_CHECKING:
    from hsv_ros.parameters import Values

#: State vector: the velocity (5 parameters), FPA (1) and pitch-rate (7) modules, the filtered
#: pitch error, the command filter ``[theta_c^f, theta_c^f', theta_c^f'']`` and the started flag.
X_VELOCITY = 0
X_FPA = X_VELOCITY + module_size(5)
X_PITCH_RATE = X_FPA + module_size(1)
X_THETA_ERR_F = X_PITCH_RATE + module_size(7)
X_COMMAND_FILTER = X_THETA_ERR_F + 1
X_STARTED = X_COMMAND_FILTER + 3
#: The FPA loop's input filter (robust adaptation): filtered ``gamma``, ``gamma_c``, ``gamma_c'``.
X_FPA_INPUT_F = X_STARTED + 1
X_ALPHA_C_F = X_FPA_INPUT_F + 3  #: the low-passed angle of attack asked (robust adaptation)
#: The observers' state, ``X_GAMMA_HAT:X_LAST_COMMAND`` (the ``O_*`` vector of :mod:`~hsv_ros.control.observers`):
#: the FPA observer's ``gamma_hat`` and the bias ``b`` of its model (robust adaptation, docs/design.md).
X_GAMMA_HAT = X_ALPHA_C_F + 1
X_H_HAT = X_GAMMA_HAT + 2  #: the altitude observer's ``h_hat`` (with the FPA observer)
X_INNOVATION_F = X_H_HAT + 1  #: the FPA observer's filtered innovation ``e_f`` (with its innovation filter)
X_LAST_COMMAND = X_INNOVATION_F + 1  #: the last elevator command (rate-aware adaptation)
N_STATE = X_LAST_COMMAND + 1
#: Offsets of the internals (:attr:`IIController.INTERNALS` order).
I_P_V, I_P_GAMMA, I_P_Q = 15, 20, 21


@jit()
def velocity_regressor(y: np.ndarray, ref: np.ndarray, k_V: float, qbar_s: float, c: np.ndarray,
                       out: np.ndarray) -> None:
    """``Phi_V`` of (4); ``qbar_s`` is ``qbar S`` at ``y`` (the step has it already: one exp a period, not three)."""
    qs_m = qbar_s / c[MASS]
    r = c[R_E] + y[Y_H]
    a = y[Y_ALPHA]
    out[0] = qs_m * math.cos(a)
    out[1] = -qs_m * a * a
    out[2] = -qs_m * a
    out[3] = -qs_m
    out[4] = -(c[MU] * math.sin(y[Y_GAMMA]) / (r * r) + ref[R_V_C_DOT] - k_V * (y[Y_V] - ref[R_V_C]))


@jit()
def fpa_regressor(y: np.ndarray, ref: np.ndarray, k_gamma: float, c: np.ndarray, out: np.ndarray) -> None:
    """``Phi_gamma`` of (20)."""
    fpa_regressor_of(y[Y_V], y[Y_H], y[Y_GAMMA], ref[R_GAMMA_C], ref[R_GAMMA_C_DOT], k_gamma, c, out)


@jit()
def fpa_regressor_of(V: float, h: float, gamma: float, gamma_c: float, gamma_c_dot: float, k_gamma: float,
                     c: np.ndarray, out: np.ndarray) -> None:
    """``Phi_gamma`` of (20) from its signals (:func:`fpa_regressor` takes them from ``y`` and ``ref``)."""
    r = c[R_E] + h
    out[0] = -(c[MU] - V * V * r) * math.cos(gamma) / (V * r * r) - gamma_c_dot + k_gamma * (gamma - gamma_c)


@jit()
def pitch_rate_regressor(y: np.ndarray, Q_err: float, Q_c_dot: float, theta_err: float, k_Q: float,
                         qbar_s: float, c: np.ndarray, out: np.ndarray) -> None:
    """``Phi_Q`` of (43); ``qbar_s`` is ``qbar S`` at ``y``."""
    m_a = qbar_s * c[CBAR] / c[IYY]
    m_q = qbar_s * y[Y_Q] * c[CBAR] * c[CBAR] / (2.0 * y[Y_V] * c[IYY])
    a = y[Y_ALPHA]
    out[0], out[1], out[2] = m_a * a * a, m_a * a, m_a
    out[3], out[4], out[5] = m_q * a * a, m_q * a, m_q
    out[6] = k_Q * Q_err - Q_c_dot + theta_err


@jit('UniTuple(f8, 4)(f8[::1], f8)')
def scheduled_gains(p: np.ndarray, qbar_s: float) -> tuple[float, float, float, float]:
    """``(r_V, r_gamma, k_gamma, r_Q)`` at ``qbar S = qbar_s``: the parameters' values, or with normalised
    adaptation (``q_ref > 0``, docs/design.md) at ``qbar = ratio q_ref``: ``r_V min(1, ratio^-2)``,
    ``r_gamma ratio``, ``k_gamma ratio`` and ``r_Q f ratio^-2``."""
    r_V, r_gamma, k_gamma, r_Q = p[P_R_V], p[P_R_GAMMA], p[P_K_GAMMA], p[P_R_Q]
    if p[P_Q_REF] != 0.0:
        ratio = qbar_s / (p[P_Q_REF] * p[P_CONSTANTS + S])
        r_V = r_V * min(1.0, 1.0 / ratio**2)
        r_gamma = r_gamma * ratio
        k_gamma = k_gamma * ratio
        r_Q = r_Q * p[P_R_Q_FACTOR] / ratio**2
    return r_V, r_gamma, k_gamma, r_Q


#: Offsets of each module's dead zone.
LOOP_V, LOOP_GAMMA, LOOP_Q = 0, 1, 2


@jit('i8(f8, f8, f8[::1], f8)')
def rate_side(delta_e: float, last_command: float, limits: np.ndarray, threshold: float) -> int:
    """Rate-aware adaptation (docs/design.md section 5): ``+1``/``-1`` while the elevator, a first-order lag
    ``delta_e' = clip((clip(delta_e_cmd) - delta_e) / tau, -R, R)``, moves up/down at its rate limit ``R`` under the
    last command, i.e. ``|clip(delta_e_cmd) - delta_e| > threshold = R tau``; else ``0``."""
    lag = clip(last_command, -limits[ELEVATOR_LIMIT], limits[ELEVATOR_LIMIT]) - delta_e
    return 1 if lag > threshold else -1 if lag < -threshold else 0


@jit(inline=True)
def robust_step(m: np.ndarray, p: np.ndarray, width: float, low: np.ndarray, high: np.ndarray, k: float, r: float,
                e: float, phi: np.ndarray, c: float, saturation: int,
                estimate: np.ndarray) -> tuple[float, float, float]:
    """One module's step with robust adaptation (:func:`~hsv_ros.control.robust.robust_module_step`) with this
    loop's dead zone ``width`` and box ``[low, high]``; :func:`step` calls it instead of :func:`module_step` when
    ``p[P_ROBUST]`` is set."""
    return robust_module_step(m, k, r, p[P_LAM], p[P_LAG_A], p[P_LAG_B], p[P_DT], e, phi, c, saturation, estimate,
                              width, low, high, p[P_PROJECTION] != 0.0, p[P_SIGMA])


@jit('void(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])')
def step(x: np.ndarray, p: np.ndarray, y: np.ndarray, ref: np.ndarray, cmd: np.ndarray,
         internals: np.ndarray) -> None:
    """Commands at ``t_k`` from the state ``y`` and reference ``ref`` at ``t_k`` into ``cmd``
    (``[delta_e_cmd, beta_cmd]``) and ``internals``; then advance ``x``."""
    c, limits = p[P_CONSTANTS:P_COMMAND_FILTER], p[P_LIMITS:P_CONSTANTS]
    lam, a, b, dt = p[P_LAM], p[P_LAG_A], p[P_LAG_B], p[P_DT]
    k_V, k_theta, k_Q = p[P_K_V], p[P_K_THETA], p[P_K_Q]
    gamma_c, gamma_c_dot = ref[R_GAMMA_C], ref[R_GAMMA_C_DOT]
    if p[P_GAMMA_OBSERVER] > 0.0:  # estimation first: the law sees the observers' gamma, alpha, gamma_c, gamma_c'
        seen = local_array(N_OUTPUT)
        gamma_c, gamma_c_dot = observe(x[X_GAMMA_HAT:X_LAST_COMMAND], p[P_GAMMA_OBSERVER:P_RATE_AWARE], y, ref, c, dt,
                                       x[X_STARTED] != 0.0, seen)
        y = seen
    cos_a = math.cos(y[Y_ALPHA])
    qbar_s = dynamic_pressure(y[Y_V], y[Y_H], c) * c[S]
    qs_m = qbar_s / c[MASS]
    engine, elevator = 0, 0
    if p[P_SATURATION_AWARE] != 0.0:
        engine, elevator = saturation_engine(y[Y_BETA], limits), saturation_elevator(y[Y_DELTA_E], limits)
        if elevator == 0 and p[P_RATE_AWARE] > 0.0 and x[X_STARTED] != 0.0:
            elevator = rate_side(y[Y_DELTA_E], x[X_LAST_COMMAND], limits, p[P_RATE_AWARE])
    r_V, r_gamma, k_gamma, r_Q = scheduled_gains(p, qbar_s)

    phi_V = local_array(5)
    velocity_regressor(y, ref, k_V, qbar_s, c, phi_V)
    robust = p[P_ROBUST] != 0.0
    low, high = p[P_BOX_LOW:P_BOX_HIGH], p[P_BOX_HIGH:P_BOX_HIGH + BOX_SIZE]  # the robust modules' boxes
    if robust:
        u_V, u_Vf, V_err_f = robust_step(x[X_VELOCITY:X_FPA], p, p[P_DEAD_ZONE + LOOP_V], low[BOX_V:BOX_GAMMA],
                                         high[BOX_V:BOX_GAMMA], k_V, r_V, y[Y_V] - ref[R_V_C], phi_V, 0.0, engine,
                                         internals[I_P_V:I_P_GAMMA])
    else:
        u_V, u_Vf, V_err_f = module_step(x[X_VELOCITY:X_FPA], k_V, r_V, lam, a, b, dt, y[Y_V] - ref[R_V_C], phi_V, 0.0,
                                         engine, internals[I_P_V:I_P_GAMMA])
    beta_cmd = u_V / (qs_m * cos_a)

    # The FPA loop's signals: gamma, gamma_c, gamma_c' as measured, or (robust adaptation) each through the
    # same first-order filter F (unit gain), so F(gamma_c)' = F(gamma_c') still holds (docs/design.md).
    gamma = y[Y_GAMMA]
    if p[P_REF_A] > 0.0:
        meas = x[X_FPA_INPUT_F:X_FPA_INPUT_F + 3]
        if x[X_STARTED] == 0.0:
            meas[0], meas[1], meas[2] = gamma, gamma_c, gamma_c_dot
        gamma, gamma_c, gamma_c_dot = meas[0], meas[1], meas[2]
        if p[P_MEAS_A] > 0.0:
            meas[0] = p[P_MEAS_A] * meas[0] + p[P_MEAS_B] * y[Y_GAMMA]
        else:
            gamma = y[Y_GAMMA]
        meas[1] = p[P_REF_A] * meas[1] + p[P_REF_B] * ref[R_GAMMA_C]
        meas[2] = p[P_REF_A] * meas[2] + p[P_REF_B] * ref[R_GAMMA_C_DOT]
    phi_gamma = local_array(1)
    fpa_regressor_of(y[Y_V], y[Y_H], gamma, gamma_c, gamma_c_dot, k_gamma, c, phi_gamma)
    if robust:
        u_gamma, u_gamma_f, gamma_err_f = robust_step(x[X_FPA:X_PITCH_RATE], p, p[P_DEAD_ZONE + LOOP_GAMMA],
                                                      low[BOX_GAMMA:BOX_Q], high[BOX_GAMMA:BOX_Q], k_gamma, r_gamma,
                                                      gamma - gamma_c, phi_gamma, 0.0, elevator,
                                                      internals[I_P_GAMMA:I_P_Q])
    else:
        u_gamma, u_gamma_f, gamma_err_f = module_step(x[X_FPA:X_PITCH_RATE], k_gamma, r_gamma, lam, a, b, dt,
                                                      gamma - gamma_c, phi_gamma, 0.0, elevator,
                                                      internals[I_P_GAMMA:I_P_Q])
    alpha_c = u_gamma * y[Y_V] / qs_m
    if p[P_ALPHA_C_A] > 0.0:  # robust adaptation: the angle of attack asked, low-passed (docs/design.md)
        if x[X_STARTED] == 0.0:
            x[X_ALPHA_C_F] = alpha_c
        alpha_c, x[X_ALPHA_C_F] = x[X_ALPHA_C_F], p[P_ALPHA_C_A] * x[X_ALPHA_C_F] + p[P_ALPHA_C_B] * alpha_c
    theta_c = gamma + alpha_c

    command_filter = x[X_COMMAND_FILTER:X_STARTED]
    if x[X_STARTED] == 0.0:
        command_filter[0], command_filter[1], command_filter[2] = theta_c, 0.0, 0.0
        x[X_STARTED] = 1.0
    theta_c_f, theta_c_dot, theta_c_ddot = command_filter[0], command_filter[1], command_filter[2]
    advance(command_filter, p[P_COMMAND_FILTER:P_COMMAND_FILTER + 9], p[P_COMMAND_FILTER + 9:P_ROBUST], theta_c)
    theta_err = y[Y_THETA] - theta_c_f
    Q_c = theta_c_dot - k_theta * theta_err
    Q_c_dot = theta_c_ddot - k_theta * (y[Y_Q] - theta_c_dot)
    theta_err_f = x[X_THETA_ERR_F]
    x[X_THETA_ERR_F] = a * theta_err_f + b * theta_err

    Q_err = y[Y_Q] - Q_c
    phi_Q = local_array(7)
    pitch_rate_regressor(y, Q_err, Q_c_dot, theta_err, k_Q, qbar_s, c, phi_Q)
    if robust:
        u_Q, u_Qf, Q_err_f = robust_step(x[X_PITCH_RATE:X_THETA_ERR_F], p, p[P_DEAD_ZONE + LOOP_Q], low[BOX_Q:],
                                         high[BOX_Q:], k_Q, r_Q, Q_err, phi_Q, theta_err_f, elevator,
                                         internals[I_P_Q:])
    else:
        u_Q, u_Qf, Q_err_f = module_step(x[X_PITCH_RATE:X_THETA_ERR_F], k_Q, r_Q, lam, a, b, dt, Q_err, phi_Q,
                                         theta_err_f, elevator, internals[I_P_Q:])
    cmd[0] = u_Q * c[IYY] / (qbar_s * c[CBAR])
    if p[P_RATE_AWARE] > 0.0:
        x[X_LAST_COMMAND] = cmd[0]
    cmd[1] = beta_cmd
    internals[0], internals[1], internals[2] = u_V, u_Vf, V_err_f
    internals[3], internals[4], internals[5] = u_gamma, u_gamma_f, gamma_err_f
    internals[6], internals[7], internals[8], internals[9] = theta_c, theta_c_f, theta_c_dot, theta_err_f
    internals[10], internals[11] = Q_c, Q_c_dot
    internals[12], internals[13], internals[14] = u_Q, u_Qf, Q_err_f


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
    #: Robust adaptation (:mod:`~hsv_ros.control.robust`): dead-zone widths of the filtered errors of the
    #: velocity (m s), FPA (rad s) and pitch-rate (rad) modules; projection of the estimates on the box
    #: (widened by ``box_margin`` of its width each side); sigma-modification toward the box (1/s);
    #: first-order filter of the measured gamma the FPA loop uses (rad/s). Zero / False: the paper's.
    dead_zone: tuple[float, float, float] = (0.0, 0.0, 0.0)
    projection: bool = False
    box_margin: float = 0.0
    sigma: float = 0.0
    gamma_filter_wn: float = 0.0
    reference_filter_wn: float = 0.0
    alpha_c_filter_wn: float = 0.0
    #: FPA observer on the lift model (docs/design.md): its bandwidth ``w`` (rad/s; 0: none), whose ``gamma_hat``
    #: and ``alpha = theta - gamma_hat`` the controller uses; its model's lift slope over the nominal ``C_La``
    gamma_observer_wn: float = 0.0
    gamma_observer_lift: float = 0.7
    #: with it: gain (1/s) of the altitude observer ``h_hat' = V sin(gamma_hat) + l (h - h_hat)``; ``gamma_c``,
    #: ``gamma_c'`` of (3) are then taken at ``h_hat`` and ``V sin(gamma_hat)`` (the reference's ``k_h``,
    #: ``k_i``); 0: none
    h_observer_gain: float = 0.0
    #: with it: bandwidth (rad/s) of the filter on its innovation, ``e_f' = w_f (gamma - gamma_hat - e_f)``; 0: none
    gamma_observer_innovation_wn: float = 0.0
    #: rate-aware adaptation: ``rate limit x time constant`` of the elevator (rad) above which the elevator counts
    #: as moving at its rate limit (with ``saturation_aware``); 0: off
    rate_threshold: float = 0.0
    k_h: float = 0.0
    k_i: float = 0.0

    def __post_init__(self) -> None:
        if self.gamma_filter_wn > 0.0 and self.reference_filter_wn == 0.0:
            raise ValueError('the measured-gamma filter needs the reference filter (reference_filter_wn > 0)')
        if self.gamma_observer_wn > 0.0 and not self.gamma_observer_lift > 0.0:
            raise ValueError('the FPA observer needs a lift slope (gamma_observer_lift > 0)')
        if self.gamma_observer_wn > 0.0 and (self.gamma_filter_wn > 0.0 or self.reference_filter_wn > 0.0):
            raise ValueError('the FPA observer replaces the FPA input filters (gamma_filter_wn, '
                             'fpa_reference_filter_wn must be 0 with gamma_observer_wn > 0)')

    @property
    def robust(self) -> bool:
        """Whether any robust modification is on (else the paper's estimator, bit for bit)."""
        return (any(w > 0.0 for w in self.dead_zone) or self.projection or self.sigma > 0.0
                or self.reference_filter_wn > 0.0 or self.alpha_c_filter_wn > 0.0 or self.gamma_observer_wn > 0.0
                or self.rate_threshold > 0.0)

    @classmethod
    def from_config(cls, c: Values) -> ControllerOptions:
        on = c.addition('robust_adaptation')
        return cls(saturation_aware=c.addition('saturation_aware_adaptation'),
                   q_ref=c.adaptation_q_ref if c.addition('normalised_adaptation') else 0.0,
                   r_Q_factor=c.adaptation_r_Q_factor if c.addition('normalised_adaptation') else 1.0,
                   limits=ActuatorLimits.from_config(c),
                   dead_zone=((c.dead_zone_V, c.dead_zone_gamma, c.dead_zone_Q) if on else (0.0, 0.0, 0.0)),
                   projection=on and c.estimate_projection, box_margin=c.estimate_box_margin,
                   sigma=c.sigma_modification if on else 0.0,
                   gamma_filter_wn=c.gamma_filter_wn if on else 0.0,
                   reference_filter_wn=c.fpa_reference_filter_wn if on else 0.0,
                   alpha_c_filter_wn=c.alpha_c_filter_wn if on else 0.0,
                   gamma_observer_wn=c.gamma_observer_wn if on else 0.0, gamma_observer_lift=c.gamma_observer_lift,
                   h_observer_gain=c.h_observer_gain if on and c.gamma_observer_wn > 0.0 else 0.0,
                   gamma_observer_innovation_wn=(c.gamma_observer_innovation_wn if on and c.gamma_observer_wn > 0.0
                                                 else 0.0),
                   rate_threshold=(math.radians(c.elevator_rate_limit_deg_s) * c.elevator_time_constant
                                   if on and c.rate_aware_adaptation and c.addition('saturation_aware_adaptation')
                                   else 0.0),
                   k_h=c.k_h, k_i=c.k_i)


def projection_box(margin: float) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` over ``P_V, P_gamma, P_Q`` (13 entries): the ±40 % box of
    :func:`~hsv_ros.control.truth.parameter_box`, each side of a vector's components moved out by ``margin``
    times the largest width in that vector. The estimates absorb what the regressors do not model (the
    piecewise thrust above beta = 1, ``T sin(alpha)``): ``P_V_0`` settles near -0.09 where the box is
    ``[0, 0]``, ``P_Q_2`` near 7e-3 against ``[0, 4.3e-4]`` (paper scenario, nominal), so a face placed on
    the true coefficients' box would hold them off their working values (docs/design.md)."""
    box = parameter_box()
    lows, highs = [], []
    for name in SIZES:
        lo, hi = box[name]
        pad = margin * float(np.max(hi - lo))
        lows.append(lo - pad)
        highs.append(hi + pad)
    return np.concatenate(lows), np.concatenate(highs)


def unit_lag(wn: float, dt: float) -> tuple[float, float]:
    """``x' = wn (u - x)`` under the hold as ``x <- a x + b u`` (``b = 1 - a``); ``(-1, 0)`` for ``wn = 0`` (none)."""
    if wn == 0.0:
        return -1.0, 0.0
    a, b = first_order_lag(wn, dt)
    return a, b * wn


def parameters(params: ControllerParams, dt: float, constants: VehicleConstants,
               options: ControllerOptions) -> np.ndarray:
    """The parameter vector of :func:`step`."""
    p = params
    lag_a, lag_b = first_order_lag(p.lam, dt)
    ad, bd = binomial_third_order(p.command_filter_wn, dt)
    low, high = projection_box(options.box_margin)
    robust = [1.0 if options.robust else 0.0, *options.dead_zone, 1.0 if options.projection else 0.0,
              options.sigma, *unit_lag(options.gamma_filter_wn, dt), *unit_lag(options.reference_filter_wn, dt),
              *unit_lag(options.alpha_c_filter_wn, dt)]
    w = options.gamma_observer_wn
    observer = [2.0 * w, w * w, options.gamma_observer_lift * NOMINAL.C_La] if w > 0.0 else [0.0, 0.0, 0.0]
    altitude = [options.h_observer_gain if w > 0.0 else 0.0, options.k_h, options.k_i]
    innovation = unit_lag(options.gamma_observer_innovation_wn if w > 0.0 else 0.0, dt)
    rate = options.rate_threshold if options.saturation_aware else 0.0
    return np.concatenate([[p.lam, p.k_V, p.r_V, p.k_gamma, p.r_gamma, p.k_theta, p.k_Q, p.r_Q, lag_a, lag_b,
                            float(options.saturation_aware), options.q_ref, options.r_Q_factor, dt],
                           options.limits.array(), constants.array(), ad.ravel(), bd, robust, low, high, observer,
                           altitude, innovation, [rate]])


class IIController(CompiledController):
    """The three adaptive modules and the backstepping step (:func:`step`), registered as ``ii``."""

    #: Its parameters: the shared backstepping gains, the I&I adaptation gains and the additions' switches.
    PARAMETERS: ClassVar[tuple[ParamSpec, ...]] = gains.PARAMETERS + table('controller ii', (
        ParamSpec(name='r_V', default=0.5205,
                  description='Velocity adaptation gain r_V of (17).',
                  positive=True, read_only=False),
        ParamSpec(name='r_gamma', default=153800000.0,
                  description='FPA adaptation gain r_gamma of (32).',
                  positive=True, read_only=False),
        ParamSpec(name='r_Q', default=10.62,
                  description='Pitch-rate adaptation gain r_Q of (53).',
                  positive=True, read_only=False),
        ParamSpec(name='adaptation_r_Q_factor', default=2.0,
                  description='With normalised_adaptation: r_Q times this at adaptation_q_ref, the pitch-rate '
                              'adaptation the off-trim starts need (docs/envelope.md).',
                  positive=True),
        ParamSpec(name='robust_adaptation', default=True,
                  description='Robust I&I estimators under measurement noise: dead zones, projection of the estimates '
                              'on the +-40 % box, sigma-modification, measured-gamma filter (the robust_* parameters '
                              'below; docs/design.md).'),
        ParamSpec(name='dead_zone_V', default=0.0,
                  description='Robust adaptation: dead-zone width on the filtered velocity error V~_f of (5) (m s); 0: '
                              'none.',
                  low=0.0),
        ParamSpec(name='dead_zone_gamma', default=0.0,
                  description='Robust adaptation: dead-zone width on the filtered FPA error gamma~_f of (21) (rad s); '
                              '0: none.',
                  low=0.0),
        ParamSpec(name='dead_zone_Q', default=0.0,
                  description='Robust adaptation: dead-zone width on the filtered pitch-rate error Q~_f of (38) (rad); '
                              '0: none.',
                  low=0.0),
        ParamSpec(name='estimate_projection', default=False,
                  description='Robust adaptation: project the estimates P_hat + delta on the +-40 % box of P_V, '
                              'P_gamma, P_Q (control/truth.py).'),
        ParamSpec(name='estimate_box_margin', default=0.1,
                  description='Robust adaptation: the projection box widened by this fraction of its width on each '
                              'side.',
                  low=0.0, high=10.0),
        ParamSpec(name='sigma_modification', default=0.0,
                  description='Robust adaptation: switching sigma-modification, leakage of an estimate outside the box '
                              'back to it (1/s); 0: none.',
                  low=0.0),
        ParamSpec(name='fpa_reference_filter_wn', default=0.0,
                  description="Robust adaptation: one first-order filter (unit gain) on the gamma_c and gamma_c' the "
                              'FPA loop tracks (rad/s); 0: none.',
                  low=0.0),
        ParamSpec(name='gamma_filter_wn', default=0.0,
                  description='Robust adaptation: first-order filter (unit gain) on the measured gamma the FPA loop '
                              'uses (rad/s; needs fpa_reference_filter_wn); 0: none.',
                  low=0.0),
        ParamSpec(name='alpha_c_filter_wn', default=0.0,
                  description='Robust adaptation: first-order filter (unit gain) on the angle of attack the FPA loop '
                              'asks, theta_c - gamma (rad/s); 0: none.',
                  low=0.0),
        ParamSpec(name='gamma_observer_wn', default=0.4,
                  description="Robust adaptation: bandwidth w (rad/s) of the FPA observer gamma_hat' = qS/(mV) C_La_hat"
                              " (theta - gamma_hat) - (mu - V^2 r) cos(gamma_hat)/(V r^2) + b + 2 w e, b' = w^2 e, e = "
                              'gamma - gamma_hat, whose gamma_hat and alpha = theta - gamma_hat the controller uses '
                              '(docs/design.md section 5); 0: none.',
                  low=0.0),
        ParamSpec(name='gamma_observer_lift', default=0.7,
                  description="Robust adaptation: the FPA observer's lift slope C_La_hat as a fraction of the nominal "
                              'C_La (within the +-40 % box: 0.6-1.4).',
                  low=0.6, high=1.4),
        ParamSpec(name='h_observer_gain', default=1.0,
                  description="Robust adaptation: with the FPA observer, gain l (1/s) of the altitude observer h_hat' ="
                              " V sin(gamma_hat) + l (h - h_hat); gamma_c and gamma_c' of (3) are then taken at h_hat "
                              'and V sin(gamma_hat); 0: none.',
                  low=0.0),
        ParamSpec(name='gamma_observer_innovation_wn', default=3.0,
                  description='Robust adaptation: with the FPA observer, bandwidth w_f (rad/s) of a first-order filter '
                              "on its innovation: e_f' = w_f (gamma - gamma_hat - e_f) takes the place of e in its "
                              'correction (docs/design.md section 5); 0: none (e itself).',
                  low=0.0),
        ParamSpec(name='rate_aware_adaptation', default=True,
                  description='Robust adaptation: saturation-aware adaptation also while the elevator moves at its rate'
                              ' limit, |clip(delta_e_cmd) - delta_e| > elevator_rate_limit x elevator_time_constant at '
                              'the last command (needs saturation_aware_adaptation; docs/design.md section 5).'),
    ))

    #: Names of ``/hsv/controller/internals`` in publication order (documented in docs/architecture.md).
    INTERNALS: ClassVar[tuple[str, ...]] = (
        'u_V', 'u_Vf', 'V_err_f',
        'u_gamma', 'u_gamma_f', 'gamma_err_f',
        'theta_c', 'theta_c_f', 'theta_c_dot', 'theta_err_f', 'Q_c', 'Q_c_dot',
        'u_Q', 'u_Qf', 'Q_err_f',
        *(f'P_V_{i}' for i in range(5)), 'P_gamma_0', *(f'P_Q_{i}' for i in range(7)),
    )
    #: Gains that may change mid-run (applied from the next step on), by their index in the parameters.
    GAINS: ClassVar[dict[str, int]] = {'k_V': P_K_V, 'r_V': P_R_V, 'k_gamma': P_K_GAMMA, 'r_gamma': P_R_GAMMA,
                                       'k_theta': P_K_THETA, 'k_Q': P_K_Q, 'r_Q': P_R_Q}
    RUNTIME_GAINS: ClassVar[tuple[str, ...]] = tuple(GAINS)
    TITLE: ClassVar[str] = 'I&I controller'  #: what the controller node's start line calls it
    #: The parameters ``adaptation_gain_factor`` multiplies (:func:`hsv_ros.components.make_controller`).
    ADAPTATION_GAINS: ClassVar[tuple[str, ...]] = ('r_V', 'r_gamma', 'r_Q')
    N_STATE: ClassVar[int] = N_STATE
    STEP = step

    def __init__(self, params: ControllerParams, dt: float, constants: VehicleConstants | None = None,
                 options: ControllerOptions = ControllerOptions()) -> None:
        self.params = params
        self.options = options
        super().__init__(parameters(params, dt, constants or VehicleConstants(), options))

    def set_gains(self, **gains: float) -> None:
        """:meth:`CompiledController.set_gains`, and :attr:`params` says the gains now in force."""
        super().set_gains(**gains)
        self.params = replace(self.params, **gains)

    @classmethod
    def from_config(cls, config: Values) -> IIController:
        """The controller with the configured gains, every estimate at zero."""
        params = ControllerParams(**{f.name: getattr(config, f.name) for f in fields(ControllerParams)})
        return cls(params, config.control_period, options=ControllerOptions.from_config(config))
