"""Navigation filter: an extended Kalman filter between the sensors and the control law.

The filter fuses the measured ``z = [V, h, gamma, theta, Q]`` of ``/hsv/state`` (:mod:`hsv_ros.sensors`)
with the vehicle's equations (1)-(2) at the nominal coefficients and the actuators' outputs, and hands
the reference and the controller its estimate in ``/hsv/state``'s layout. Its state (``N_X = 13``):

- the rigid body ``x = [V, gamma, h, theta, Q]`` (:mod:`hsv_ros.vehicle`'s order);
- three model-error accelerations ``a = [a_V, a_gamma, a_Q]``, random walks added to ``V'``, ``gamma'``,
  ``Q'`` (the +-40 % coefficients, a fault, a gust: what (1)-(2) at the nominal coefficients miss);
- one sensor error ``e_s`` per measured signal, the bias and Gauss-Markov drift of the sensor model
  (``z_s = x_s + e_s + v_s``): ``e_s' = -e_s / tau_s + w_s`` (Simon, *Optimal State Estimation*, 2006,
  7.1: state augmentation for coloured measurement noise), at the sensor model's ``sigma_d`` and ``tau``;
  a bias without a drift is a random constant; stationary variance ``b^2 + sigma_d^2``.

Prediction over a period ``T`` with the command ``u`` held: the mean is the plant's own RK4 step
(:func:`hsv_ros.plant.step` at the nominal coefficients, the actuators from their measured outputs)
plus ``a`` (``V += a_V T``, ``gamma += a_gamma T``, ``Q += a_Q T``, ``theta += a_Q T^2 / 2``), the
sensor errors times ``phi_s = exp(-T / tau_s)``; the covariance ``P = Phi P Phi' + Q_d`` with
``Phi = I + A T + (A T)^2 / 2`` for the rigid block (``A = df/dx`` of (1) by central differences),
``T`` (and ``T^2 / 2``) coupling ``a``, ``phi_s`` the sensor errors. ``Q_d``: ``q_a^2 T`` for each ``a``
(``navigation_process_*``), ``(b^2 + sigma_d^2) (1 - phi_s^2)`` for each sensor error (the bias folded into the
drift, which keeps the stationary variance ``b^2 + sigma_d^2``).

Update: ``z = H x + v``, ``H`` a one for ``x_s`` and for ``e_s`` in row ``s``; ``R`` diagonal,
``noise^2 + quant^2 / 12`` of the sensor model times ``navigation_measurement_scale^2``; the five
rows are fused one at a time (the same estimate and covariance as the joint update with a diagonal
``R``), and the normalised innovation squared ``NIS = nu' S^-1 nu`` is the sum of the sequential ones
(Bar-Shalom, Li and Kirubarajan, 2001, 5.4). A sample the sensor delivered again (a dropout: the five
values equal to the last ones) is not fused.

Delay (``D`` periods, the sensor model's): the sample delivered at ``t_k`` is of ``t_{k-D}``, so the
filter runs ``D`` periods behind, at ``t_{k-D}`` (fusing each sample at its own time: Simon 10.5's
"filter on the delayed horizon", as PX4 EKF2), and what it hands on is its estimate predicted to
``t_k`` through the ``D`` commands sent since (kept in a ring; the mean only).

Alignment (``navigation_alignment_time`` ``T_a``; docs/design.md, "Navigation"): a navigation filter runs before
the law engages, so the loop starts from a converged estimate, not from one sample. :func:`align` fuses
``T_a / T`` samples of the sensor model of the vehicle held at its state at ``t_0`` (the command held at the
actuators' outputs), drawn from a stream of their own (``default_rng([sensor_seed, 1])``): white noise and dropouts
as the model draws them, the drifts a stationary Gauss-Markov path that ends at the run's own ``d_0`` (the process
is time-reversible: the path is drawn backwards from ``d_0`` with the same ``phi``), so the run's samples continue
it. The reference and the controller then start from its estimate at ``t_0``.

Observability (docs/design.md, "Navigation"): ``theta' = Q`` makes a drift of ``Q`` observable through
``theta``; ``h' = V sin(gamma)`` makes a drift of ``gamma`` observable through ``h`` (an error of
3e-4 rad is a climb rate of 1.4 m/s at 4590 m/s). The biases and drifts of ``V`` and ``h`` are not:
nothing else measures speed or altitude (their influence on (1) through ``qbar`` is far below the
+-40 % the model does not know). With ``navigation_air_data_errors: consider`` (shipped) they are Schmidt's
consider states (Simon 2006, 7.5): in the covariance, so the gains and the NIS account for them, but never
updated (their rows of each gain are 0, their block of ``P`` keeps its prediction), so the model's errors cannot
leak into them and the estimate keeps the sensor's own bias and drift, no more; ``estimate`` updates them like
the other states.

:func:`step` is the compiled filter, its parameters one vector (``N_*``), its state another (``NX_*``);
:class:`Navigation` builds both from a configuration.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from hsv_ros import plant, sensors, vehicle
from hsv_ros.actuators import Elevator, Engine, clip
from hsv_ros.jit import jit, local_array
from hsv_ros.parameters import PLANT, ParamSpec, table
from hsv_ros.plant import (
    BETA_MAX,
    BETA_MIN,
    COEFFICIENTS,
    DELTA_E_LIMIT,
    N_OUTPUT,
    TAU_E,
    Y_ALPHA,
    Y_BETA,
    Y_BETA_DOT,
    Y_DELTA_E,
)
from hsv_ros.vehicle import Vehicle

if TYPE_CHECKING:
    from hsv_ros.parameters import Values

N_RIGID, N_ACCEL, N_MEASURED = 5, 3, 5
#: Index of each state: the rigid body (vehicle order), the model-error accelerations, the sensor errors.
X_A_V, X_A_GAMMA, X_A_Q = 5, 6, 7
X_ERROR = 8  #: ``e_s`` of measured signal ``s`` (:data:`hsv_ros.sensors.MEASURED` order) is ``X_ERROR + s``
N_X = 13
N_P = N_X * N_X
N_A = N_RIGID * N_RIGID  #: entries of the rigid block of ``A``
N_PLANT_STATE = plant.N_STATE
#: Layout of the parameter vector: the plant's nominal parameters, then per measured signal ``R``, the
#: sensor errors' ``phi``, their process and prior variances, then the process variances of the rigid
#: states and accelerations a period, the accelerations' prior variances, and the scalars.
N_PLANT = 0
N_R = plant.N_PARAMS
N_PHI = N_R + N_MEASURED
N_QE = N_PHI + N_MEASURED
N_P0E = N_QE + N_MEASURED
N_QD = N_P0E + N_MEASURED  #: ``V, gamma, h, theta, Q, a_V, a_gamma, a_Q``
N_P0A = N_QD + N_RIGID + N_ACCEL
N_DELAY = N_P0A + N_ACCEL
N_GATE = N_DELAY + 1  #: the NIS bound of the divergence test
N_GATE_PERIODS = N_GATE + 1  #: periods in a row beyond it that make the filter diverged
N_ON = N_GATE_PERIODS + 1
N_CONSIDER = N_ON + 1  #: per measured signal: 1 where its sensor error is a consider state (never updated)
N_PARAMS = N_CONSIDER + N_MEASURED
#: Layout of the state vector: estimate, covariance (row-major), actuator outputs at the filter's time,
#: the period count, the periods in a row beyond the gate, the last sample, the last NIS and innovations,
#: then the ring of the last ``D + 1`` commands (two entries each).
NX_X = 0
NX_P = NX_X + N_X
NX_ACT = NX_P + N_P
NX_K = NX_ACT + 3
NX_OVER = NX_K + 1
NX_LAST = NX_OVER + 1
NX_NIS = NX_LAST + N_MEASURED
NX_NU = NX_NIS + 1
NX_RING = NX_NU + N_MEASURED
#: The output vector: the estimate at ``t_k`` in ``/hsv/state``'s order, the sensor-error estimates,
#: the model-error accelerations, the innovations, the NIS (names: :data:`hsv_ros.signals.NAVIGATION`).
O_ERROR = N_OUTPUT
O_ACCEL = O_ERROR + N_MEASURED
O_NU = O_ACCEL + N_ACCEL
O_NIS = O_NU + N_MEASURED
N_OUT = O_NIS + 1
#: Relative step of the central differences of ``A`` (of ``1 + |x_i|``).
DIFF_STEP = 1e-6


@jit()
def _rigid(s: int) -> int:
    """Index in the rigid state of measured signal ``s`` (``V, h, gamma, theta, Q``)."""
    return vehicle.V if s == 0 else vehicle.H if s == 1 else vehicle.GAMMA if s == 2 else vehicle.THETA \
        if s == 3 else vehicle.Q


@jit()
def _rates(x: np.ndarray, pp: np.ndarray, act: np.ndarray, out: np.ndarray) -> None:
    """``f(x)`` of (1) at the nominal coefficients with the actuators' outputs ``act = [delta_e, beta, .]``."""
    felt = clip(act[0], -pp[DELTA_E_LIMIT], pp[DELTA_E_LIMIT])
    vehicle.derivatives(x, pp[:COEFFICIENTS], pp[COEFFICIENTS:TAU_E], felt, clip(act[1], pp[BETA_MIN], pp[BETA_MAX]),
                        0.0, 1.0, out)


@jit()
def _advance(full: np.ndarray, a: np.ndarray, pp: np.ndarray, de_cmd: float, beta_cmd: float) -> None:
    """The mean of one period: the plant's RK4 step of ``full = [x, delta_e, beta, beta_dot]`` plus the
    model-error accelerations ``a``."""
    dt = pp[plant.DT]
    plant.step(full, pp, de_cmd, beta_cmd)
    full[vehicle.V] += a[0] * dt
    full[vehicle.GAMMA] += a[1] * dt
    full[vehicle.Q] += a[2] * dt
    full[vehicle.THETA] += 0.5 * a[2] * dt * dt


@jit()
def _predict(nx: np.ndarray, npar: np.ndarray, de_cmd: float, beta_cmd: float) -> None:
    """One period of the filter's time update (module docstring)."""
    pp = npar[N_PLANT:N_PLANT + plant.N_PARAMS]
    dt = pp[plant.DT]
    x, P, act = nx[NX_X:NX_X + N_X], nx[NX_P:NX_P + N_P], nx[NX_ACT:NX_ACT + 3]
    # A = df/dx at the estimate, central differences
    A, xs = local_array(N_A), local_array(N_RIGID)
    fp, fm = local_array(N_RIGID), local_array(N_RIGID)
    for j in range(N_RIGID):
        for i in range(N_RIGID):
            xs[i] = x[i]
        step = DIFF_STEP * (1.0 + abs(x[j]))
        xs[j] = x[j] + step
        _rates(xs, pp, act, fp)
        xs[j] = x[j] - step
        _rates(xs, pp, act, fm)
        for i in range(N_RIGID):
            A[i * N_RIGID + j] = (fp[i] - fm[i]) / (2.0 * step)
    Phi = local_array(N_P)
    for i in range(N_P):
        Phi[i] = 0.0
    for i in range(N_RIGID):
        for j in range(N_RIGID):
            a2 = 0.0
            for m in range(N_RIGID):
                a2 += A[i * N_RIGID + m] * A[m * N_RIGID + j]
            Phi[i * N_X + j] = (1.0 if i == j else 0.0) + A[i * N_RIGID + j] * dt + 0.5 * a2 * dt * dt
    Phi[vehicle.V * N_X + X_A_V] = dt
    Phi[vehicle.GAMMA * N_X + X_A_GAMMA] = dt
    Phi[vehicle.Q * N_X + X_A_Q] = dt
    Phi[vehicle.THETA * N_X + X_A_Q] = 0.5 * dt * dt
    for i in range(N_ACCEL):
        Phi[(X_A_V + i) * N_X + X_A_V + i] = 1.0
    for s in range(N_MEASURED):
        Phi[(X_ERROR + s) * N_X + X_ERROR + s] = npar[N_PHI + s]
    # the mean
    full = local_array(N_PLANT_STATE)
    for i in range(N_RIGID):
        full[i] = x[i]
    full[plant.DELTA_E], full[plant.BETA], full[plant.BETA_DOT] = act[0], act[1], act[2]
    _advance(full, x[X_A_V:X_A_V + N_ACCEL], pp, de_cmd, beta_cmd)
    for i in range(N_RIGID):
        x[i] = full[i]
    act[0], act[1], act[2] = full[plant.DELTA_E], full[plant.BETA], full[plant.BETA_DOT]
    for s in range(N_MEASURED):
        x[X_ERROR + s] *= npar[N_PHI + s]
    # P = Phi P Phi' + Q_d
    T = local_array(N_P)
    for i in range(N_X):
        for j in range(N_X):
            acc = 0.0
            for m in range(N_X):
                f = Phi[i * N_X + m]
                if f != 0.0:
                    acc += f * P[m * N_X + j]
            T[i * N_X + j] = acc
    for i in range(N_X):
        for j in range(i, N_X):
            acc = 0.0
            for m in range(N_X):
                f = Phi[j * N_X + m]
                if f != 0.0:
                    acc += T[i * N_X + m] * f
            P[i * N_X + j] = acc
            P[j * N_X + i] = acc
    for i in range(N_RIGID + N_ACCEL):
        P[i * N_X + i] += npar[N_QD + i]
    for s in range(N_MEASURED):
        P[(X_ERROR + s) * (N_X + 1)] += npar[N_QE + s]


@jit()
def _considered(npar: np.ndarray, i: int) -> bool:
    """State ``i`` is a sensor error the filter considers but does not estimate (Schmidt's consider state)."""
    return i >= X_ERROR and npar[N_CONSIDER + i - X_ERROR] != 0.0


@jit()
def _update(nx: np.ndarray, npar: np.ndarray, y: np.ndarray) -> None:
    """Fuse the measured ``y[:5]`` one row at a time; the innovations and the NIS into the state."""
    x, P = nx[NX_X:NX_X + N_X], nx[NX_P:NX_P + N_P]
    for s in range(N_MEASURED):
        nx[NX_NU + s] = y[s] - x[_rigid(s)] - x[X_ERROR + s]
    nis = 0.0
    PH = local_array(N_X)
    for s in range(N_MEASURED):
        r, e = _rigid(s), X_ERROR + s
        for i in range(N_X):
            PH[i] = P[i * N_X + r] + P[i * N_X + e]
        S = PH[r] + PH[e] + npar[N_R + s]
        nu = y[s] - x[r] - x[e]
        nis += nu * nu / S
        for i in range(N_X):
            if not _considered(npar, i):
                x[i] += PH[i] / S * nu
        for i in range(N_X):
            for j in range(i, N_X):
                if _considered(npar, i) and _considered(npar, j):
                    continue  # the Schmidt update: a gain of 0 leaves the consider block as it was
                v = P[i * N_X + j] - PH[i] * PH[j] / S
                P[i * N_X + j] = v
                P[j * N_X + i] = v
    nx[NX_NIS] = nis


@jit()
def _start(nx: np.ndarray, npar: np.ndarray, y: np.ndarray) -> None:
    """From the first sample ``y``: the sensor errors at their prior mean 0, the covariance of that."""
    x, P, act = nx[NX_X:NX_X + N_X], nx[NX_P:NX_P + N_P], nx[NX_ACT:NX_ACT + 3]
    for i in range(N_P):
        P[i] = 0.0
    for i in range(N_X):
        x[i] = 0.0
    for s in range(N_MEASURED):
        r, e = _rigid(s), X_ERROR + s
        x[r] = y[s]
        p0 = npar[N_P0E + s]
        P[r * N_X + r] = npar[N_R + s] + p0
        P[e * N_X + e] = p0
        P[r * N_X + e] = P[e * N_X + r] = -p0
        nx[NX_LAST + s] = y[s]
        nx[NX_NU + s] = 0.0
    for i in range(N_ACCEL):
        P[(X_A_V + i) * (N_X + 1)] = npar[N_P0A + i]
    act[0], act[1], act[2] = y[Y_DELTA_E], y[Y_BETA], y[Y_BETA_DOT]
    nx[NX_NIS] = 0.0
    nx[NX_OVER] = 0.0


@jit()
def _fuse(nx: np.ndarray, npar: np.ndarray, y: np.ndarray) -> None:
    """Fuse the sample ``y`` unless the sensor delivered its last one again (a dropout), and count the periods in
    a row beyond the gate."""
    repeated = True
    for s in range(N_MEASURED):
        if y[s] != nx[NX_LAST + s]:
            repeated = False
    if not repeated:
        act = nx[NX_ACT:NX_ACT + 3]
        act[0], act[1], act[2] = y[Y_DELTA_E], y[Y_BETA], y[Y_BETA_DOT]
        _update(nx, npar, y)
        nx[NX_OVER] = nx[NX_OVER] + 1.0 if nx[NX_NIS] > npar[N_GATE] or not math.isfinite(nx[NX_NIS]) else 0.0
    for s in range(N_MEASURED):
        nx[NX_LAST + s] = y[s]


@jit()
def _output(nx: np.ndarray, npar: np.ndarray, first: int, last: int, out: np.ndarray) -> None:
    """The estimate predicted through the commands of periods ``first .. last - 1`` of the ring (the mean only)
    and the diagnostics into ``out``."""
    delay = int(npar[N_DELAY])
    ring = nx[NX_RING:NX_RING + 2 * (delay + 1)]
    x, act = nx[NX_X:NX_X + N_X], nx[NX_ACT:NX_ACT + 3]
    full = local_array(N_PLANT_STATE)
    for i in range(N_RIGID):
        full[i] = x[i]
    full[plant.DELTA_E], full[plant.BETA], full[plant.BETA_DOT] = act[0], act[1], act[2]
    pp = npar[N_PLANT:N_PLANT + plant.N_PARAMS]
    for j in range(first, last):
        slot = j % (delay + 1)
        _advance(full, x[X_A_V:X_A_V + N_ACCEL], pp, ring[2 * slot], ring[2 * slot + 1])
    for s in range(N_MEASURED):
        out[s] = full[_rigid(s)]
        out[O_ERROR + s] = x[X_ERROR + s]
        out[O_NU + s] = nx[NX_NU + s]
    out[Y_ALPHA] = full[vehicle.THETA] - full[vehicle.GAMMA]
    out[Y_DELTA_E] = clip(full[plant.DELTA_E], -pp[DELTA_E_LIMIT], pp[DELTA_E_LIMIT])
    out[Y_BETA] = clip(full[plant.BETA], pp[BETA_MIN], pp[BETA_MAX])
    out[Y_BETA_DOT] = full[plant.BETA_DOT]
    for i in range(N_ACCEL):
        out[O_ACCEL + i] = x[X_A_V + i]
    out[O_NIS] = nx[NX_NIS]


@jit('void(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])')
def step(nx: np.ndarray, npar: np.ndarray, y: np.ndarray, cmd: np.ndarray, out: np.ndarray) -> None:
    """The filter at ``t_k``: the sample ``y`` delivered now (``/hsv/state`` order), ``cmd`` the command sent
    at ``t_{k-1}`` (not read at ``k = 0``); the estimate at ``t_k`` and the diagnostics into ``out`` (``O_*``).

    Call it once per period, ``k = 0, 1, 2, ...`` in order (after :func:`align`, ``k`` goes on from there).
    """
    k = int(nx[NX_K])
    delay = int(npar[N_DELAY])
    ring = nx[NX_RING:NX_RING + 2 * (delay + 1)]
    if k == 0:
        _start(nx, npar, y)
    else:
        slot = (k - 1) % (delay + 1)
        ring[2 * slot], ring[2 * slot + 1] = cmd[0], cmd[1]
        if k > delay:  # a sample of t_{k-D}: the filter moves on to it
            slot = (k - 1 - delay) % (delay + 1)
            _predict(nx, npar, ring[2 * slot], ring[2 * slot + 1])
            _fuse(nx, npar, y)
    # the estimate predicted from the filter's t_{k-D} (t_0 before) to t_k with the commands sent since
    _output(nx, npar, max(k - delay, 0), k, out)
    nx[NX_K] = k + 1


@jit('b1(f8[::1], f8[::1])')
def diverged(nx: np.ndarray, npar: np.ndarray) -> bool:
    """Whether the NIS has been beyond the gate for the stated periods in a row (or is not finite)."""
    return nx[NX_OVER] >= npar[N_GATE_PERIODS]  # type: ignore[no-any-return]


def resolved(c: Values) -> str:
    """``navigation`` as every engine flies it: ``auto`` is ``ekf`` when the sensor model has a bias, a drift or a
    delay (errors a loop on the samples carries to the truth: docs/design.md, "Navigation", "Which runs fly it"),
    else ``none``."""
    if c.navigation != 'auto':
        return str(c.navigation)
    per_signal, delay = sensors.errors(c)
    return 'ekf' if delay > 0 or any(e.bias or e.drift for e in per_signal) else 'none'


def is_on(c: Values) -> bool:
    """The configuration flies the filter."""
    return resolved(c) != 'none'


def parameters(c: Values) -> np.ndarray:
    """The parameter vector of :func:`step` (``N_ON`` 0 with ``navigation: none``)."""
    npar = np.zeros(N_PARAMS)
    if not is_on(c):
        return npar
    elevator = Elevator(c.elevator_time_constant, math.radians(c.elevator_limit_deg),
                        math.radians(c.elevator_rate_limit_deg_s))
    engine = Engine(c.engine_wn, c.engine_zeta, c.beta_min, c.beta_max)
    # the nominal vehicle in the nominal atmosphere, as the controllers know it; healthy actuators, still air
    npar[N_PLANT:N_PLANT + plant.N_PARAMS] = plant.parameters(Vehicle(), elevator, engine, c.control_period,
                                                              c.plant_substeps)
    per_signal, delay = sensors.errors(c)
    dt = c.control_period
    scale = c.navigation_measurement_scale
    for s, e in enumerate(per_signal):
        npar[N_R + s] = max((e.noise ** 2 + e.quant ** 2 / 12.0) * scale ** 2, MIN_VARIANCE[s])
        if e.drift > 0.0:
            phi = math.exp(-dt / e.drift_tau)
            npar[N_PHI + s], npar[N_QE + s] = phi, (e.bias ** 2 + e.drift ** 2) * (1.0 - phi * phi)
        else:
            npar[N_PHI + s] = 1.0 if e.bias != 0.0 else 0.0
        npar[N_P0E + s] = e.bias ** 2 + e.drift ** 2
    q = (c.navigation_process_V, c.navigation_process_gamma, c.navigation_process_Q)
    for i in range(N_ACCEL):
        npar[N_QD + N_RIGID + i] = q[i] ** 2 * dt
        npar[N_P0A + i] = ACCEL_PRIOR[i] ** 2
    npar[N_DELAY] = delay
    npar[N_GATE] = c.navigation_nis_gate
    npar[N_GATE_PERIODS] = max(1, round(c.navigation_divergence_time / dt))
    npar[N_ON] = 1.0
    if c.navigation_air_data_errors == 'consider':
        npar[N_CONSIDER + sensors.MEASURED.index('V')] = npar[N_CONSIDER + sensors.MEASURED.index('h')] = 1.0
    return npar


#: The smallest measurement variance the filter assumes per signal (a signal the sensor model leaves exact
#: is still fused as a measurement of this variance: (1e-3 m/s)^2, (1e-2 m)^2, (1e-6 rad)^2 ...).
MIN_VARIANCE = (1e-6, 1e-4, 1e-12, 1e-12, 1e-12)
#: Prior standard deviation of each model-error acceleration (m/s^2, rad/s, rad/s^2): about what +-40 %
#: of the coefficients gives at the paper's trim (docs/design.md, "Navigation").
ACCEL_PRIOR = (1.0, 2e-3, 0.1)


#: Default alignment time (s): docs/design.md, "Navigation", "Alignment" has the measurements behind it.
ALIGNMENT_TIME = 10.0


@jit()
def _predict_held(nx: np.ndarray, npar: np.ndarray) -> None:
    """One period of the alignment's time update: the vehicle and its actuators held (the rigid states and the
    accelerations as they are), the sensor errors as in flight (``phi_s``, their process noise)."""
    x, P = nx[NX_X:NX_X + N_X], nx[NX_P:NX_P + N_P]
    for s in range(N_MEASURED):
        e, phi = X_ERROR + s, npar[N_PHI + s]
        x[e] *= phi
        for j in range(N_X):
            P[e * N_X + j] *= phi
            P[j * N_X + e] *= phi
        P[e * (N_X + 1)] += npar[N_QE + s]


@jit('void(f8[::1], f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[::1], f8[::1], f8[::1])')
def align(nx: np.ndarray, npar: np.ndarray, sp: np.ndarray, sx: np.ndarray, rnd: np.ndarray, y0: np.ndarray,
          cmd: np.ndarray, out: np.ndarray) -> None:
    """Alignment (module docstring) of a fresh filter state ``nx``: ``len(rnd)`` samples of the sensor model
    (parameters ``sp``, a fresh state ``sx``, the draws ``rnd`` of :func:`alignment_draws`) of the vehicle held at
    its output ``y0``, fused on a model that knows it held (:func:`_predict_held`: the samples of a held vehicle are
    all of its state, so the delay plays no part); the ring then holds the command ``cmd`` held, so that
    :func:`step` goes on in flight, its first call reading ``cmd`` as the command sent before ``t_0``. The held
    estimate into ``out``."""
    y = local_array(N_OUTPUT)
    for k in range(rnd.shape[0]):
        sensors.measure(sp, sx, k, y0, rnd, y)
        if k == 0:
            _start(nx, npar, y)
        else:
            _predict_held(nx, npar)
            _fuse(nx, npar, y)
    delay = int(npar[N_DELAY])
    k = max(rnd.shape[0], delay + 1)  # step's ring and horizon as after k periods of flight
    ring = nx[NX_RING:NX_RING + 2 * (delay + 1)]
    for slot in range(delay + 1):
        ring[2 * slot], ring[2 * slot + 1] = cmd[0], cmd[1]
    _output(nx, npar, k, k, out)
    nx[NX_K] = k


def alignment_draws(c: Values, sensor_p: np.ndarray, first_draws: np.ndarray) -> np.ndarray:
    """The random numbers of :func:`align` (``sensors.draws``' columns), ``navigation_alignment_time / T`` rows: the
    white noise and the dropouts from ``default_rng([sensor_seed, 1])``, the drifts' ``xi`` such that the sensor
    model's own recursion flies a stationary path that ends where the run's draws ``first_draws`` (its row of
    ``t_0``) start the drift: ``d_0 = sigma_d xi_0``, the path drawn backwards ``r_{i+1} = phi r_i + sigma_d
    sqrt(1 - phi^2) eta_i`` and flown forwards, ``xi_j = (r_{n-j} - phi r_{n-j+1}) / (sigma_d sqrt(1 - phi^2))``."""
    n = round(c.navigation_alignment_time / c.control_period)
    rng = np.random.default_rng([c.sensor_seed, 1])
    out = np.empty((n, sensors.N_DRAWS))
    out[:, :sensors.W_DROPOUT] = rng.standard_normal((n, sensors.W_DROPOUT))
    out[:, sensors.W_DROPOUT] = rng.random(n)
    for j in range(sensors.N_MEASURED):
        sigma = sensor_p[sensors.S_DRIFT + j]
        if n == 0 or sigma == 0.0:
            continue
        phi = math.exp(-c.control_period / sensor_p[sensors.S_DRIFT_TAU + j])
        w = sigma * math.sqrt(1.0 - phi * phi)
        r = np.empty(n + 1)  # r[i]: the drift i periods before t_0
        r[0] = sigma * first_draws[sensors.W_DRIFT + j]
        eta = out[:, sensors.W_DRIFT + j].copy()  # fresh normals, reused for the backward path
        for i in range(n):
            r[i + 1] = phi * r[i] + w * eta[i]
        path = r[n:0:-1]  # the drift at alignment samples 0 .. n - 1
        out[0, sensors.W_DRIFT + j] = path[0] / sigma
        out[1:, sensors.W_DRIFT + j] = (path[1:] - phi * path[:-1]) / w
    return out


def state(npar: np.ndarray) -> np.ndarray:
    """A fresh state vector of :func:`step` for parameters ``npar``."""
    return np.zeros(NX_RING + 2 * (int(npar[N_DELAY]) + 1))


#: How :func:`reason` begins.
DIVERGED = 'navigation filter diverged: '


def reason(nx: np.ndarray, npar: np.ndarray, t: float) -> str:
    """What a diverged filter says: the NIS, its bound, for how long and when (a filter found diverged at the
    first period of flight has been beyond its gate since the alignment)."""
    periods = int(npar[N_GATE_PERIODS])
    when = 'during the alignment, before t = 0' if t == 0.0 and nx[NX_K] > 1 else f'at t = {t:.2f} s'
    return (f'{DIVERGED}NIS = {nx[NX_NIS]:.3g} beyond {npar[N_GATE]:g} for {periods} control '
            f'periods in a row {when}')


def is_divergence(why: str | None) -> bool:
    """``why`` (a run's reason) says its filter diverged (:func:`reason`)."""
    return why is not None and why.startswith(DIVERGED)


class Navigation:
    """The filter of a configuration with its state: :meth:`step` once a period."""

    def __init__(self, c: Values) -> None:
        self.p = parameters(c)
        self.x = state(self.p)
        self.on = is_on(c)
        self.out = np.zeros(N_OUT)

    def step(self, y: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        """The estimate and diagnostics at the next period for the sample ``y`` and the last command ``cmd``."""
        step(self.x, self.p, y, cmd, self.out)
        return self.out

    def align(self, c: Values, sensor: sensors.Sensor, y0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`align` for the true output ``y0`` at ``t_0`` and the run's ``sensor``: ``(the output to start
        the reference from, the command held before t_0)``. The reference starts from the first state it is given,
        as the reference node does: here the filter's estimate of ``t_0`` (the aligned filter having fused the
        sample of ``t_0``, flown on copies of the filter's and the sensor's states, which stay as aligned); without
        an alignment time, the first sample (the filter then starts from it in flight, and its estimate of ``t_0``
        is that sample)."""
        held = np.array([y0[Y_DELTA_E], y0[Y_BETA]])
        rnd = alignment_draws(c, sensor.p, sensor.rnd[0]) if self.on else np.zeros((0, sensors.N_DRAWS))
        if len(rnd) == 0:
            return sensor.first(y0), held
        align(self.x, self.p, sensor.p, sensors.state(sensor.p), rnd, np.ascontiguousarray(y0, dtype=float), held,
              self.out)
        x, out = self.x.copy(), np.empty(N_OUT)
        step(x, self.p, sensor.first(y0), held, out)
        return out[:N_OUTPUT].copy(), held


def needs_a_sensor_model(c: Values) -> str:
    """A filter has nothing to filter without a sensor model (issue 32, item 8): '' or the problem."""
    if c.navigation == 'ekf' and not sensors.is_on(sensors.parameters(c)):
        return (f'navigation {c.navigation} needs a sensor model: sensor_profile {c.sensor_profile} with no '
                'sensor_* errors delivers the truth')
    return ''


#: The checks of a whole configuration (:data:`hsv_ros.configuration.CHECKS`).
CHECKS = (needs_a_sensor_model,)

#: The parameters of the navigation filter (docs/design.md, "Navigation"); its measurement noise and
#: sensor-error models are the sensor model's.
PARAMETERS = table('navigation', (
    ParamSpec(name='navigation', default='auto', section=PLANT, choices=('none', 'ekf', 'auto'),
              description='Navigation: none (reference and controller see /hsv/state), ekf (they see the '
                          "extended Kalman filter's estimate of it; needs a sensor model) or auto (ekf for a sensor "
                          'model with a bias, drift or delay, else none).'),
    ParamSpec(name='navigation_measurement_scale', default=1.0, section=PLANT, positive=True,
              description="Navigation: the filter's measurement noise is the sensor model's (white noise and "
                          'quantisation) times this.'),
    ParamSpec(name='navigation_process_V', default=0.05, section=PLANT, low=0.0,
              description="Navigation: random-walk intensity of the model error in V' (m/s^2 per sqrt(s))."),
    ParamSpec(name='navigation_process_gamma', default=1e-4, section=PLANT, low=0.0,
              description="Navigation: random-walk intensity of the model error in gamma' (rad/s per sqrt(s))."),
    ParamSpec(name='navigation_process_Q', default=0.1, section=PLANT, low=0.0,
              description="Navigation: random-walk intensity of the model error in Q' (rad/s^2 per sqrt(s))."),
    ParamSpec(name='navigation_air_data_errors', default='consider', section=PLANT, choices=('consider', 'estimate'),
              description="Navigation: the bias and drift of V and h, which nothing observes: consider (in the "
                          "filter's covariance, never in its estimate: the Schmidt-Kalman filter) or estimate "
                          '(states like the others).'),
    ParamSpec(name='navigation_alignment_time', default=ALIGNMENT_TIME, section=PLANT, low=0.0, high=600.0,
              description='Navigation: the filter fuses this long (s) of the sensor model of the vehicle held at its '
                          'initial state before the loop engages, and the reference and controller start from its '
                          'estimate; 0: from the first sample.'),
    ParamSpec(name='navigation_nis_gate', default=40.0, section=PLANT, positive=True,
              description='Navigation: the filter has diverged when its normalised innovation squared (5 degrees '
                          'of freedom) stays beyond this for navigation_divergence_time.'),
    ParamSpec(name='navigation_divergence_time', default=1.0, section=PLANT, positive=True,
              description='Navigation: how long the NIS may stay beyond its gate (s).'),
))
