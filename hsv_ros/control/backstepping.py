"""Command-filtered adaptive backstepping on the I&I controller's structure: the CE baseline and the oracle.

The same plant model, regressors, error gains and command filter as the I&I
controller (:mod:`hsv_ros.control.controller`, whose equations and compiled
regressors this module imports), with the textbook certainty-equivalence (CE)
law instead of the I&I estimator: the estimate ``P_hat`` is used in the control
as if it were the truth, and it moves along the gradient of a Lyapunov function
(Farrell, Polycarpou, Sharma and Dong, "Command filtered backstepping", IEEE TAC
54(6), 2009; Krstic, Kanellakopoulos and Kokotovic, *Nonlinear and Adaptive
Control Design*, 1995). docs/design.md derives it next to the I&I equations.

Each adaptive loop has the error dynamics of the paper's (4), (20), (43),
``e' = b (u + Phi^T P) - k e (+ coupling)``, ``b > 0`` unknown. With
``u = -Phi^T P_hat`` and ``P~ = P_hat - P`` it becomes ``e' = -k e - b Phi^T P~``,
and ``W = e^2 / 2 + b P~^T (Gamma D)^-1 P~ / 2`` gives ``W' = -k e^2`` for

    P_hat' = Proj(Gamma D Phi e_bar),                   (the update law)

``e_bar = e`` for the velocity loop (``e = V - V_c``) and step 3 (``e = Q - Q_c``);
``Gamma`` is the loop's gain and ``D = diag(w_i^2)`` the squared widths of the
estimates' boxes (the gradient of the parameters in units of their box, so one
gain a loop acts on all of them alike; docs/design.md).

FPA step 1 drives a command filter (the I&I's third-order filter on ``theta_c``):
steps 2 and 3 track its output ``theta_c^f``, so the FPA error sees the filter
error ``theta_c^f - theta_c`` through the unknown gain ``b g = C_La qbar S / (m V)``:

    g~' = -k_g g~ - b Phi_g P~_g + b g (theta_c^f - theta_c) + b g (theta - theta_c^f).

The compensated error ``g_bar = g~ - xi`` with
``xi' = -k_g xi + C_La_hat g (theta_c^f - theta_c)`` removes the filter error from
what the estimator learns (Farrell et al.'s compensated tracking error). Farrell
et al. know the input gain; here ``C_La`` is unknown, so ``xi`` runs on an
estimate ``C_La_hat`` with its own gradient law
``C_La_hat' = Proj(Gamma_C_La w^2 g (theta_c^f - theta_c) g_bar)``, which makes the
Lyapunov derivative exact again: ``W' = -k_g g_bar^2 + b g g_bar theta~`` (the
cross term the paper's analysis, (57), dominates with its weight eta).
Steps 2 and 3 are the I&I controller's: ``Q_c = theta_c^f' - k_theta theta~``,
``Q_c' = theta_c^f'' - k_theta (Q - theta_c^f')`` (no further filter: ``Q_c'`` is
exact), and ``Phi_Q`` carries the ``+ theta~`` that cancels step 2's cross term.

Projection (:mod:`hsv_ros.control.projection`) keeps each estimate in a box that
holds zero (the estimates start there) and every value the ±40 % cases give
(:func:`estimate_box`); the box's lower face at zero for ``1/C_Tb``, ``1/C_La``,
``1/c_e`` and ``C_La`` is the sign knowledge: no estimate of a control gain
changes sign. No law divides by an estimate, so zero is admissible.

The additions act as on the I&I law: saturation-aware adaptation removes, while
the loop's actuator sits at a limit, the part of the update that pushes
``u = -Phi^T P_hat`` further into it (:func:`remove_windup`), and normalised
adaptation schedules ``Gamma_V``, ``Gamma_gamma``, ``k_gamma`` and ``Gamma_Q`` on
``qbar`` with the I&I's exponents (:func:`hsv_ros.control.controller.scheduled_gains`;
the I&I's extra ``r_Q`` factor is an I&I tuning and is 1 here).

The **oracle** is the same step with the run's true ``P_V``, ``P_gamma``, ``P_Q``
and ``C_La`` (:mod:`hsv_ros.control.truth`) in place of the estimates and no
adaptation: what both adaptive laws try to recover.

Discretisation as the I&I controller's: the control at ``t_k`` uses the estimates
at ``t_k``; then ``P_hat`` and ``xi`` take one explicit-Euler step (the estimates
projected: :func:`~hsv_ros.control.projection.project_step`) and the command
filter advances exactly under the hold.

The parameter vector begins with the I&I controller's layout
(:func:`hsv_ros.control.controller.parameters`: the ``r`` entries hold the
``Gamma``, the filter pole is unused) and goes on with the switch ``P_ADAPT``,
``Gamma_C_La``, the box, the squared widths ``D`` and the truth; the state vector holds the 14 estimates
(``P_V``, ``P_gamma``, ``P_Q``, ``C_La``), ``xi``, the command filter and a started flag.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from hsv_ros.actuators import ActuatorLimits, saturation_elevator, saturation_engine
from hsv_ros.control import controller as ii
from hsv_ros.control.base import CompiledController
from hsv_ros.control.controller import (
    ControllerOptions,
    ControllerParams,
    fpa_regressor,
    pitch_rate_regressor,
    scheduled_gains,
    velocity_regressor,
)
from hsv_ros.control.ii_module import dot
from hsv_ros.control.layout import (
    N_PARAMS as II_N_PARAMS,
)
from hsv_ros.control.layout import (
    P_COMMAND_FILTER,
    P_CONSTANTS,
    P_DT,
    P_K_GAMMA,
    P_K_Q,
    P_K_THETA,
    P_K_V,
    P_LIMITS,
    P_R_GAMMA,
    P_R_Q,
    P_R_V,
    P_SATURATION_AWARE,
)
from hsv_ros.control.projection import project_step
from hsv_ros.control.truth import SIZES, parameter_box, true_parameters
from hsv_ros.filters import advance
from hsv_ros.jit import jit, local_array
from hsv_ros.plant import Y_ALPHA, Y_BETA, Y_DELTA_E, Y_GAMMA, Y_H, Y_Q, Y_THETA, Y_V
from hsv_ros.reference import R_GAMMA_C, R_V_C
from hsv_ros.uncertainty import MAX_DEVIATION
from hsv_ros.vehicle import CBAR, IYY, MASS, NOMINAL, Coefficients, S, VehicleConstants, dynamic_pressure

if TYPE_CHECKING:
    from hsv_ros.parameters import Values

#: The estimates in the state vector (and the truth in the oracle's parameters), in this order.
E_P_V, E_P_GAMMA, E_P_Q, E_C_LA = 0, 5, 6, 13
N_ESTIMATES = 14
X_XI = N_ESTIMATES
X_COMMAND_FILTER = X_XI + 1
X_STARTED = X_COMMAND_FILTER + 3
N_STATE = X_STARTED + 1
#: After the I&I layout: adapt (1) or fly the truth (0), Gamma_C_La, the box's low and high faces, the truth.
P_ADAPT = II_N_PARAMS
P_GAMMA_C_LA = P_ADAPT + 1
P_LOW = P_GAMMA_C_LA + 1
P_HIGH = P_LOW + N_ESTIMATES
P_WEIGHT = P_HIGH + N_ESTIMATES
P_TRUTH = P_WEIGHT + N_ESTIMATES
N_PARAMS = P_TRUTH + N_ESTIMATES
#: Estimates of control gains (``1/C_Tb``, ``1/C_La``, ``1/c_e``, ``C_La``): the box keeps them >= 0.
SIGN_KNOWN = (E_P_V + 4, E_P_GAMMA, E_P_Q + 6, E_C_LA)
#: Each side of every interval of the box moves out by this share of its width (room for a transient).
BOX_MARGIN = 0.1
#: Offsets of the estimates among the internals (:attr:`BacksteppingController.INTERNALS`).
I_ESTIMATES = 15


@jit()
def gradient(tau: np.ndarray, gain: float, weight: np.ndarray, phi: np.ndarray, e: float) -> None:
    """The unprojected update law ``tau = Gamma W Phi e`` (``W = diag(weight)``) into ``tau``."""
    for i in range(tau.shape[0]):
        tau[i] = gain * weight[i] * phi[i] * e


@jit()
def remove_windup(tau: np.ndarray, phi: np.ndarray, side: int) -> None:
    """Saturation-aware adaptation of ``u = -Phi^T P_hat`` (docs/design.md, addition 3), in place.

    While the actuator sits at the limit ``side`` (``+1`` upper, ``-1`` lower) and the update
    ``tau`` moves ``u`` into it (``side (-Phi^T tau) > 0``), its component along ``Phi`` is removed.
    """
    if side == 0:
        return
    toward = -dot(phi, tau)
    if side * toward > 0.0:
        scale = toward / dot(phi, phi)
        for i in range(tau.shape[0]):
            tau[i] = tau[i] + scale * phi[i]


@jit('void(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])')
def step(x: np.ndarray, p: np.ndarray, y: np.ndarray, ref: np.ndarray, cmd: np.ndarray,
         internals: np.ndarray) -> None:
    """Commands at ``t_k`` from the state ``y`` and reference ``ref`` at ``t_k`` into ``cmd``
    (``[delta_e_cmd, beta_cmd]``) and ``internals``; then advance ``x``."""
    c, limits = p[P_CONSTANTS:P_COMMAND_FILTER], p[P_LIMITS:P_CONSTANTS]
    dt, k_V, k_theta, k_Q = p[P_DT], p[P_K_V], p[P_K_THETA], p[P_K_Q]
    adapt = p[P_ADAPT] != 0.0
    estimates = x[:N_ESTIMATES] if adapt else p[P_TRUTH:N_PARAMS]
    P_V, P_gamma, P_Q = estimates[E_P_V:E_P_GAMMA], estimates[E_P_GAMMA:E_P_Q], estimates[E_P_Q:E_C_LA]
    cos_a = math.cos(y[Y_ALPHA])
    qbar_s = dynamic_pressure(y[Y_V], y[Y_H], c) * c[S]
    qs_m = qbar_s / c[MASS]
    Gamma_V, Gamma_gamma, k_gamma, Gamma_Q = scheduled_gains(p, qbar_s)

    phi_V = local_array(5)
    velocity_regressor(y, ref, k_V, qbar_s, c, phi_V)
    V_err = y[Y_V] - ref[R_V_C]
    u_V = -dot(phi_V, P_V)
    beta_cmd = u_V / (qs_m * cos_a)

    phi_gamma = local_array(1)
    fpa_regressor(y, ref, k_gamma, c, phi_gamma)
    u_gamma = -phi_gamma[0] * P_gamma[0]
    theta_c = y[Y_GAMMA] + u_gamma * y[Y_V] / qs_m

    command_filter = x[X_COMMAND_FILTER:X_STARTED]
    if x[X_STARTED] == 0.0:
        command_filter[0], command_filter[1], command_filter[2] = theta_c, 0.0, 0.0
        x[X_STARTED] = 1.0
    theta_c_f, theta_c_dot, theta_c_ddot = command_filter[0], command_filter[1], command_filter[2]
    advance(command_filter, p[P_COMMAND_FILTER:P_COMMAND_FILTER + 9], p[P_COMMAND_FILTER + 9:P_COMMAND_FILTER + 12],
            theta_c)
    theta_err = y[Y_THETA] - theta_c_f
    Q_c = theta_c_dot - k_theta * theta_err
    Q_c_dot = theta_c_ddot - k_theta * (y[Y_Q] - theta_c_dot)

    Q_err = y[Y_Q] - Q_c
    phi_Q = local_array(7)
    pitch_rate_regressor(y, Q_err, Q_c_dot, theta_err, k_Q, qbar_s, c, phi_Q)
    u_Q = -dot(phi_Q, P_Q)
    delta_e_cmd = u_Q * c[IYY] / (qbar_s * c[CBAR])

    # The compensated FPA error: xi carries the command filter's error through the estimated gain.
    g = qs_m / y[Y_V]
    filter_error = theta_c_f - theta_c
    gamma_err = y[Y_GAMMA] - ref[R_GAMMA_C]
    xi = x[X_XI]
    gamma_err_bar = gamma_err - xi
    C_La_hat = estimates[E_C_LA]
    x[X_XI] = xi + dt * (-k_gamma * xi + C_La_hat * g * filter_error)
    if adapt:
        engine, elevator = 0, 0
        if p[P_SATURATION_AWARE] != 0.0:
            engine, elevator = saturation_engine(y[Y_BETA], limits), saturation_elevator(y[Y_DELTA_E], limits)
        tau = local_array(N_ESTIMATES)
        w = p[P_WEIGHT:P_TRUTH]
        gradient(tau[E_P_V:E_P_GAMMA], Gamma_V, w[E_P_V:E_P_GAMMA], phi_V, V_err)
        gradient(tau[E_P_GAMMA:E_P_Q], Gamma_gamma, w[E_P_GAMMA:E_P_Q], phi_gamma, gamma_err_bar)
        gradient(tau[E_P_Q:E_C_LA], Gamma_Q, w[E_P_Q:E_C_LA], phi_Q, Q_err)
        tau[E_C_LA] = p[P_GAMMA_C_LA] * w[E_C_LA] * g * filter_error * gamma_err_bar
        remove_windup(tau[E_P_V:E_P_GAMMA], phi_V, engine)
        remove_windup(tau[E_P_GAMMA:E_P_Q], phi_gamma, elevator)
        remove_windup(tau[E_P_Q:E_C_LA], phi_Q, elevator)
        project_step(x[:N_ESTIMATES], tau, dt, p[P_LOW:P_HIGH], p[P_HIGH:P_WEIGHT])

    cmd[0], cmd[1] = delta_e_cmd, beta_cmd
    internals[0], internals[1], internals[2], internals[3] = u_V, V_err, u_gamma, gamma_err
    internals[4], internals[5], internals[6], internals[7] = gamma_err_bar, xi, theta_c, theta_c_f
    internals[8], internals[9], internals[10], internals[11] = theta_c_dot, theta_err, Q_c, Q_c_dot
    internals[12], internals[13], internals[14] = u_Q, Q_err, C_La_hat
    for i in range(E_C_LA):
        internals[I_ESTIMATES + i] = estimates[i]


def true_estimates(k: Coefficients) -> np.ndarray:
    """The 14 values the estimates converge to for the coefficients ``k``: ``P_V``, ``P_gamma``, ``P_Q``, ``C_La``."""
    t = true_parameters(k)
    return np.concatenate([*(t[name] for name in SIZES), [k.C_La]])


def estimate_box(limits: ActuatorLimits, deviation: float = MAX_DEVIATION,
                 margin: float = BOX_MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` of the 14 estimates: every value over the cases within ``deviation``, zero, and
    ``margin`` of each interval's width beyond both ends (:func:`hsv_ros.control.truth.parameter_box`),
    except at zero for the estimates of control gains (:data:`SIGN_KNOWN`): their sign is known.

    ``P_V[0] = C_T0 / C_Tb`` is 0 in every case of the control-oriented model, whose thrust is the
    linear piece ``C_Tb beta``; a box ``[0, 0]`` would tell the estimator what the I&I law must learn.
    Its interval is instead the offset that linear model misses on ``[beta_min, beta_max]``, where the
    plant's thrust is piecewise: ``(C_T(beta) - C_Tb beta) / C_Tb`` (-0.43 at ``beta = 1.5``; the same
    in every case, as the C_T group scales both pieces).
    """
    box = parameter_box(deviation, margin)
    c_la = (1.0 + deviation) * NOMINAL.C_La  # C_La's interval, holding zero: [0, c_la]
    low = np.concatenate([box[name][0] for name in SIZES] + [[0.0]])
    high = np.concatenate([box[name][1] for name in SIZES] + [[c_la + margin * c_la]])
    low[list(SIGN_KNOWN)] = 0.0
    offsets = [(NOMINAL.C_T0_hi + NOMINAL.C_Tb_hi * b) / NOMINAL.C_Tb - b
               for b in (limits.beta_min, 1.0, limits.beta_max) if b >= 1.0]
    low[E_P_V], high[E_P_V] = min(0.0, *offsets), max(0.0, *offsets)
    width = high[E_P_V] - low[E_P_V]
    low[E_P_V], high[E_P_V] = low[E_P_V] - margin * width, high[E_P_V] + margin * width
    return low, high


def parameters(config: Values, gammas: tuple[float, float, float, float], truth: np.ndarray | None) -> np.ndarray:
    """The parameter vector of :func:`step`.

    :param gammas: ``(Gamma_V, Gamma_gamma, Gamma_Q, Gamma_C_La)`` (ignored by the oracle).
    :param truth: the oracle's 14 true values (:func:`true_estimates`), or ``None``: adapt from zero.
    """
    limits = ActuatorLimits.from_config(config)
    normalised = config.addition('normalised_adaptation')
    gains = ControllerParams(lam=config.lam, k_V=config.k_V, r_V=gammas[0], k_gamma=config.k_gamma,
                             r_gamma=gammas[1], k_theta=config.k_theta, k_Q=config.k_Q, r_Q=gammas[2],
                             command_filter_wn=config.command_filter_wn)
    options = ControllerOptions(saturation_aware=config.addition('saturation_aware_adaptation'),
                                q_ref=config.adaptation_q_ref if normalised else 0.0, r_Q_factor=1.0, limits=limits)
    low, high = estimate_box(limits)
    return np.concatenate([ii.parameters(gains, config.control_period, VehicleConstants(), options),
                           [0.0 if truth is not None else 1.0, gammas[3]], low, high, (high - low)**2,
                           truth if truth is not None else np.zeros(N_ESTIMATES)])


class BacksteppingController(CompiledController):
    """The command-filtered backstepping step (:func:`step`); :mod:`~hsv_ros.control.ce` and
    :mod:`~hsv_ros.control.oracle` build it with estimates or with the truth."""

    #: ``/hsv/controller/internals``: the loops' signals (``gamma_err_bar = gamma_err - xi_gamma``: the
    #: compensated FPA error), then the estimates (the oracle's: the truth) under the I&I controller's names.
    INTERNALS: ClassVar[tuple[str, ...]] = (
        'u_V', 'V_err', 'u_gamma', 'gamma_err', 'gamma_err_bar', 'xi_gamma',
        'theta_c', 'theta_c_f', 'theta_c_dot', 'theta_err', 'Q_c', 'Q_c_dot', 'u_Q', 'Q_err', 'C_La_hat',
        *(f'P_V_{i}' for i in range(5)), 'P_gamma_0', *(f'P_Q_{i}' for i in range(7)),
    )
    GAINS: ClassVar[dict[str, int]] = {'k_V': P_K_V, 'k_gamma': P_K_GAMMA, 'k_theta': P_K_THETA, 'k_Q': P_K_Q}
    RUNTIME_GAINS: ClassVar[tuple[str, ...]] = tuple(GAINS)
    N_STATE: ClassVar[int] = N_STATE
    STEP = step


#: Indices of the CE's adaptation gains in the parameter vector.
GAMMA_INDEX = {'Gamma_V': P_R_V, 'Gamma_gamma': P_R_GAMMA, 'Gamma_Q': P_R_Q, 'Gamma_C_La': P_GAMMA_C_LA}
