"""Tracking metrics of a run, the numbers reports, tests and benchmarks quote.

One compiled pass over a run's samples (:func:`series`) takes every extreme, sum, count and last event the
metrics need (the batch engine's threads compute them without the GIL); :func:`compute` names them.

Errors are against the prefiltered references ``V_c`` and ``h_c`` at the same
stamps. ``final_*`` is the maximum over the last ``final_window`` seconds.
``final_abs_*_cmd_error`` is against the raw targets ``V0 + V_step``, ``h0 + h_step``
at the last sample: a reference that waited (a governor) cannot hide a vehicle
that never arrived. ``V_98pct_s``/``h_98pct_s`` are the vehicle's times to 98 % of
the step, ``V_c_98pct_s``/``h_c_98pct_s`` the reference's. ``V_overshoot_pct``/``h_overshoot_pct``
is how far the vehicle went beyond its target, in per cent of the step (0 for a zero step or
none): the bound of issue 10 is 5 %.

The comparison of controllers (docs/comparison.md) adds, from the same record
(integrals by the rectangle rule over the control period ``T``, added in sample order):

- ``ise_*_error`` / ``iae_*_error``: ``sum e^2 T`` and ``sum |e| T`` of the V, gamma and h
  errors (m^2/s^2 s, rad^2 s, m^2 s; m/s s, rad s, m s); ``peak_abs_gamma_error_deg``;
- ``*_error_settled_s``: the time from which ``|e|`` stays within :data:`SETTLE_BANDS`
  (0 if always, nan if it is outside at the end);
- ``effort_delta_e`` / ``effort_beta``: ``sum delta_e^2 T`` (rad^2 s) and ``sum beta^2 T`` (s) of
  the actuator outputs; ``tv_delta_e_cmd`` / ``tv_beta_cmd``: the total variation
  ``sum |c_k - c_{k-1}|`` of the commands as the actuators take them (clipped to the limits),
  the measure of chatter;
- ``P_V_error_*``, ``P_gamma_error_*``, ``P_Q_error_*``: the normalised estimate error
  ``|P_hat(t) - P| / |P|`` of each parameter vector (the internals ``P_V_0..4``, ``P_gamma_0``,
  ``P_Q_0..6`` against :func:`hsv_ros.control.truth.true_parameters` of the run's case) at
  1, 10 and 100 s, at the end, and its mean over the run; present when the controller
  publishes those internals;
- with the run of the oracle controller on the same configuration (``oracle``): ``oracle_L2_V``,
  ``oracle_L2_gamma``, ``oracle_L2_h``, the L2 distance ``sqrt(sum (x - x_oracle)^2 T)`` of the
  trajectories over the samples both have (m/s s^0.5, rad s^0.5, m s^0.5).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hsv_ros.actuators import AT_LIMIT
from hsv_ros.configuration import Config
from hsv_ros.control.truth import SIZES, true_parameters
from hsv_ros.jit import jit
from hsv_ros.run_record import RunRecord, TopicTrace
from hsv_ros.signals import TOPIC_COMMAND, TOPIC_INTERNALS, TOPIC_REFERENCE, TOPIC_STATE, TOPIC_STATE_TRUE
from hsv_ros.uncertainty import get_case

FINAL_WINDOW = 20.0  #: s
#: A run counts as converged when it finished, stayed finite and ends inside these bounds.
CONVERGED_V_ERROR = 1.0  #: m/s
CONVERGED_H_ERROR = 5.0  #: m
CONVERGED_ALPHA_DEG = 30.0
CONVERGED_V_CMD_ERROR = 0.05  #: m/s, from the target at the end
CONVERGED_H_CMD_ERROR = 0.5  #: m
#: ``*_error_settled_s``: the band each error must stay in (the targets' convergence bounds; gamma in rad).
SETTLE_BANDS = {'V': CONVERGED_V_CMD_ERROR, 'gamma': math.radians(0.01), 'h': CONVERGED_H_CMD_ERROR}
#: Times (s) at which the estimate errors are quoted.
ESTIMATE_TIMES = (1.0, 10.0, 100.0)


def _aligned(record: RunRecord) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Stamps, true state and reference (the truth: ``/hsv/state_true`` when a sensor model was on)."""
    state = record.topics.get(TOPIC_STATE_TRUE)
    if state is None:
        state = record[TOPIC_STATE]
    ref = record[TOPIC_REFERENCE]
    n = min(len(state), len(ref))
    if n and not np.array_equal(state.t[:n], ref.t[:n]):
        raise ValueError('state and reference stamps differ: not a lock-step record')
    return state.t[:n], _columns(state, n), _columns(ref, n)


def _columns(trace: TopicTrace, n: int) -> dict[str, np.ndarray]:
    """The first ``n`` samples of every signal, each a contiguous vector: the metrics make some fifty
    passes over them, and a column of a row-major trace is strided (every pass would read the whole
    trace). The direct engine's traces are column-major already (:func:`hsv_ros.simulation.fly`): views."""
    return dict(zip(trace.names, _contiguous_columns(trace.values[:n])))


def _contiguous_columns(values: np.ndarray) -> np.ndarray:
    """``values.T`` (a row per signal) as float64, copied only when a signal's samples are not side by side
    float64s (a hand-made or foreign record)."""
    columns = values.T
    if columns.dtype == np.float64 and columns.strides[-1] == columns.itemsize:
        return columns
    return np.ascontiguousarray(columns, dtype=np.float64)


#: The inputs of :func:`series` beside the columns: ``Q_*``.
(Q_DT, Q_T_FINAL, Q_BETA_UPPER, Q_BETA_LOWER, Q_ELEVATOR_AT, Q_ELEVATOR_LIMIT, Q_BETA_MIN, Q_BETA_MAX, Q_V_CMD,
 Q_H_CMD, Q_V_STEP, Q_H_STEP, Q_BAND_V, Q_BAND_GAMMA, Q_BAND_H) = range(15)
N_Q = 15
#: What :func:`series` returns: ``S_*``. Extremes and sums of the errors ``e_V = V - V_c``, ``e_gamma``, ``e_h``
#: (``FINAL``: over the final window) and of the signals, counts of samples, the last index of each event
#: (-1: none).
(S_PEAK_V, S_FINAL_V, S_SQ_V, S_ABS_V, S_PEAK_H, S_FINAL_H, S_SQ_H, S_ABS_H, S_PEAK_GAMMA, S_SQ_GAMMA,
 S_ABS_GAMMA, S_PEAK_ALPHA, S_PEAK_Q, S_DELTA_E_MIN, S_DELTA_E_MAX, S_BETA_MIN, S_BETA_MAX, S_N_BETA_AT,
 S_N_BETA_UPPER, S_N_ELEVATOR_AT, S_N_GOVERNED, S_V_ABOVE, S_V_BELOW, S_H_ABOVE, S_H_BELOW, S_EFFORT_DELTA_E,
 S_EFFORT_BETA, S_TV_DELTA_E, S_TV_BETA, S_FINITE, S_LAST_V_C_SHORT, S_LAST_H_C_SHORT, S_LAST_V_SHORT,
 S_LAST_H_SHORT, S_LAST_V_OUT, S_LAST_GAMMA_OUT, S_LAST_H_OUT) = range(37)
N_S = 37


@jit(inline=True)
def _peak(m: float, x: float) -> float:
    """``max(m, x)`` that keeps a nan (as numpy's ``max``)."""
    return x if (x > m or x != x) else m


@jit(inline=True)
def _trough(m: float, x: float) -> float:
    """``min(m, x)`` that keeps a nan (as numpy's ``min``)."""
    return x if (x < m or x != x) else m


@jit(inline=True)
def _clip(x: float, low: float, high: float) -> float:
    """``x`` clipped to ``[low, high]``, a nan kept (as ``np.clip``)."""
    return low if x < low else high if x > high else x


@jit('void(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], '
     'f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])')
def series(t: np.ndarray, V: np.ndarray, h: np.ndarray, gamma: np.ndarray, theta: np.ndarray, Q: np.ndarray,
           alpha: np.ndarray, delta_e: np.ndarray, beta: np.ndarray, beta_dot: np.ndarray, V_c: np.ndarray,
           h_c: np.ndarray, gamma_c: np.ndarray, V_governed: np.ndarray, h_governed: np.ndarray,
           delta_e_cmd: np.ndarray, beta_cmd: np.ndarray, q: np.ndarray, out: np.ndarray) -> None:
    """Every extreme, sum, count and last event the metrics need of a run's ``n = len(t) > 0`` samples, in one
    pass (``out[S_*]``; ``q[Q_*]``: the period, the final window's start, the limits, the targets, the steps
    and the settling bands). Sums are added in sample order; an extreme keeps a nan; ``delta_e_cmd`` and
    ``beta_cmd`` are empty when the record has no commands (their total variations are then nan)."""
    n = t.shape[0]
    for i in range(N_S):
        out[i] = 0.0
    out[S_PEAK_V] = out[S_FINAL_V] = out[S_PEAK_H] = out[S_FINAL_H] = out[S_PEAK_GAMMA] = -math.inf
    out[S_PEAK_ALPHA] = out[S_PEAK_Q] = out[S_DELTA_E_MAX] = out[S_BETA_MAX] = -math.inf
    out[S_V_ABOVE] = out[S_H_ABOVE] = -math.inf
    out[S_DELTA_E_MIN] = out[S_BETA_MIN] = out[S_V_BELOW] = out[S_H_BELOW] = math.inf
    for i in range(S_LAST_V_C_SHORT, N_S):  # the last events
        out[i] = -1.0
    finite = True
    commands = delta_e_cmd.shape[0] >= n and beta_cmd.shape[0] >= n
    limit, beta_min, beta_max = q[Q_ELEVATOR_LIMIT], q[Q_BETA_MIN], q[Q_BETA_MAX]
    for k in range(n):
        e_V, e_h, e_gamma = V[k] - V_c[k], h[k] - h_c[k], gamma[k] - gamma_c[k]
        out[S_PEAK_V] = _peak(out[S_PEAK_V], abs(e_V))
        out[S_PEAK_H] = _peak(out[S_PEAK_H], abs(e_h))
        out[S_PEAK_GAMMA] = _peak(out[S_PEAK_GAMMA], abs(e_gamma))
        if t[k] >= q[Q_T_FINAL]:
            out[S_FINAL_V] = _peak(out[S_FINAL_V], abs(e_V))
            out[S_FINAL_H] = _peak(out[S_FINAL_H], abs(e_h))
        out[S_SQ_V] += e_V * e_V
        out[S_ABS_V] += abs(e_V)
        out[S_SQ_H] += e_h * e_h
        out[S_ABS_H] += abs(e_h)
        out[S_SQ_GAMMA] += e_gamma * e_gamma
        out[S_ABS_GAMMA] += abs(e_gamma)
        out[S_PEAK_ALPHA] = _peak(out[S_PEAK_ALPHA], abs(alpha[k]))
        out[S_PEAK_Q] = _peak(out[S_PEAK_Q], abs(Q[k]))
        out[S_DELTA_E_MIN] = _trough(out[S_DELTA_E_MIN], delta_e[k])
        out[S_DELTA_E_MAX] = _peak(out[S_DELTA_E_MAX], delta_e[k])
        out[S_BETA_MIN] = _trough(out[S_BETA_MIN], beta[k])
        out[S_BETA_MAX] = _peak(out[S_BETA_MAX], beta[k])
        upper, lower = beta[k] >= q[Q_BETA_UPPER], beta[k] <= q[Q_BETA_LOWER]
        if upper or lower:
            out[S_N_BETA_AT] += 1.0
        if upper:
            out[S_N_BETA_UPPER] += 1.0
        if abs(delta_e[k]) >= q[Q_ELEVATOR_AT]:
            out[S_N_ELEVATOR_AT] += 1.0
        if V_governed[k] != 0.0 or h_governed[k] != 0.0:
            out[S_N_GOVERNED] += 1.0
        out[S_V_ABOVE] = _peak(out[S_V_ABOVE], V[k] - q[Q_V_CMD])
        out[S_V_BELOW] = _trough(out[S_V_BELOW], V[k] - q[Q_V_CMD])
        out[S_H_ABOVE] = _peak(out[S_H_ABOVE], h[k] - q[Q_H_CMD])
        out[S_H_BELOW] = _trough(out[S_H_BELOW], h[k] - q[Q_H_CMD])
        out[S_EFFORT_DELTA_E] += delta_e[k] * delta_e[k]
        out[S_EFFORT_BETA] += beta[k] * beta[k]
        if commands and k > 0:  # the commands as the actuators take them
            out[S_TV_DELTA_E] += abs(_clip(delta_e_cmd[k], -limit, limit) - _clip(delta_e_cmd[k - 1], -limit, limit))
            out[S_TV_BETA] += abs(_clip(beta_cmd[k], beta_min, beta_max) - _clip(beta_cmd[k - 1], beta_min, beta_max))
        if finite and not (math.isfinite(V[k]) and math.isfinite(h[k]) and math.isfinite(gamma[k])
                           and math.isfinite(theta[k]) and math.isfinite(Q[k]) and math.isfinite(alpha[k])
                           and math.isfinite(delta_e[k]) and math.isfinite(beta[k]) and math.isfinite(beta_dot[k])):
            finite = False
        if q[Q_V_STEP] != 0.0:  # the 98 % times: the last sample short of 98 % of the step
            if (V_c[k] - V_c[0]) / q[Q_V_STEP] < 0.98:
                out[S_LAST_V_C_SHORT] = k
            if (V[k] - V[0]) / q[Q_V_STEP] < 0.98:
                out[S_LAST_V_SHORT] = k
        if q[Q_H_STEP] != 0.0:
            if (h_c[k] - h_c[0]) / q[Q_H_STEP] < 0.98:
                out[S_LAST_H_C_SHORT] = k
            if (h[k] - h[0]) / q[Q_H_STEP] < 0.98:
                out[S_LAST_H_SHORT] = k
        if abs(e_V) > q[Q_BAND_V]:
            out[S_LAST_V_OUT] = k
        if abs(e_gamma) > q[Q_BAND_GAMMA]:
            out[S_LAST_GAMMA_OUT] = k
        if abs(e_h) > q[Q_BAND_H]:
            out[S_LAST_H_OUT] = k
    out[S_FINITE] = 1.0 if finite else 0.0
    if not commands:
        out[S_TV_DELTA_E] = math.nan
        out[S_TV_BETA] = math.nan


def _settled(t: np.ndarray, last_outside: float, dt: float) -> float:
    """The time from which ``|e| <= band`` to the end, from the last sample outside the band: 0 if none, nan if
    it is the last sample."""
    if last_outside < 0:
        return 0.0
    last = int(last_outside)
    return math.nan if last == len(t) - 1 else float(t[last]) + dt


def _settle_time(t: np.ndarray, last_short: float, step: float) -> float:
    """First time a signal (a reference or the vehicle's own) has covered 98 % of the step and stays beyond
    (nan if never), from the last sample short of it; 0 for no step."""
    if step == 0:
        return 0.0
    if last_short < 0:
        return float(t[0])
    last = int(last_short) + 1
    return float(t[last]) if last < len(t) else math.nan


def compute(record: RunRecord, values: Mapping[str, Any] | Config | None = None,
            oracle: RunRecord | None = None) -> dict[str, Any]:
    """Per-run metrics (SI units unless the key says ``deg``).

    :param record: a lock-step run (state and reference at the same stamps).
    :param values: the run's parameters (for actuator limits and the expected length);
        default: the record's ``meta['parameters']``.
    :param oracle: the oracle controller's run of the same configuration: adds the ``oracle_L2_*`` keys.
    """
    p = Config.of(values if values is not None else record.meta.get('parameters', {}))
    t, s, r = _aligned(record)
    dt = p.control_period
    n = len(t)
    out: dict[str, Any] = {'samples': n, 'duration_s': round(n * dt, 9)}
    V_cmd, h_cmd = p.V0 + p.V_step, p.h0 + p.h_step
    finite = False
    if n:
        limit = math.radians(p.elevator_limit_deg)
        tol = AT_LIMIT  # the governor's and the projection's "at a limit"
        q = np.array([dt, t[-1] - FINAL_WINDOW, p.beta_max - tol, p.beta_min + tol, limit - tol, limit, p.beta_min,
                      p.beta_max, V_cmd, h_cmd, p.V_step, p.h_step, SETTLE_BANDS['V'], SETTLE_BANDS['gamma'],
                      SETTLE_BANDS['h']], dtype=float)
        command = record.topics.get(TOPIC_COMMAND)
        commands = _columns(command, n) if command is not None and len(command) >= n else {}
        none = np.empty(0)
        m = np.empty(N_S)
        series(t, s['V'], s['h'], s['gamma'], s['theta'], s['Q'], s['alpha'], s['delta_e'], s['beta'], s['beta_dot'],
               r['V_c'], r['h_c'], r['gamma_c'], r['V_governed'], r['h_governed'], commands.get('delta_e_cmd', none),
               commands.get('beta_cmd', none), q, m)
        finite = bool(m[S_FINITE])
        out.update({
            'peak_abs_V_error': float(m[S_PEAK_V]),
            'final_abs_V_error': float(m[S_FINAL_V]),
            'rms_V_error': math.sqrt(m[S_SQ_V] / n),
            'peak_abs_h_error': float(m[S_PEAK_H]),
            'final_abs_h_error': float(m[S_FINAL_H]),
            'rms_h_error': math.sqrt(m[S_SQ_H] / n),
            'max_abs_alpha_deg': math.degrees(m[S_PEAK_ALPHA]),
            'max_abs_Q_deg_s': math.degrees(m[S_PEAK_Q]),
            'delta_e_min_deg': math.degrees(m[S_DELTA_E_MIN]),
            'delta_e_max_deg': math.degrees(m[S_DELTA_E_MAX]),
            'beta_min': float(m[S_BETA_MIN]),
            'beta_max': float(m[S_BETA_MAX]),
            'beta_saturated_s': float(m[S_N_BETA_AT]) * dt,
            'beta_upper_saturated_s': float(m[S_N_BETA_UPPER]) * dt,
            'delta_e_saturated_s': float(m[S_N_ELEVATOR_AT]) * dt,
            'governor_active_s': float(m[S_N_GOVERNED]) * dt,
            'final_abs_V_cmd_error': abs(float(s['V'][-1]) - V_cmd),
            'final_abs_h_cmd_error': abs(float(s['h'][-1]) - h_cmd),
            'V_c_98pct_s': _settle_time(t, m[S_LAST_V_C_SHORT], p.V_step),
            'h_c_98pct_s': _settle_time(t, m[S_LAST_H_C_SHORT], p.h_step),
            'V_98pct_s': _settle_time(t, m[S_LAST_V_SHORT], p.V_step),
            'h_98pct_s': _settle_time(t, m[S_LAST_H_SHORT], p.h_step),
            'V_overshoot_pct': overshoot_pct(float(m[S_V_ABOVE]), float(m[S_V_BELOW]), p.V_step),
            'h_overshoot_pct': overshoot_pct(float(m[S_H_ABOVE]), float(m[S_H_BELOW]), p.h_step),
        })
        for name, square, absolute in (('V', S_SQ_V, S_ABS_V), ('gamma', S_SQ_GAMMA, S_ABS_GAMMA),
                                       ('h', S_SQ_H, S_ABS_H)):
            out[f'ise_{name}_error'] = float(m[square]) * dt
            out[f'iae_{name}_error'] = float(m[absolute]) * dt
        out['peak_abs_gamma_error_deg'] = math.degrees(m[S_PEAK_GAMMA])
        for name, last in (('V', S_LAST_V_OUT), ('gamma', S_LAST_GAMMA_OUT), ('h', S_LAST_H_OUT)):
            out[f'{name}_error_settled_s'] = _settled(t, m[last], dt)
        out.update({'effort_delta_e': float(m[S_EFFORT_DELTA_E]) * dt, 'effort_beta': float(m[S_EFFORT_BETA]) * dt,
                    'tv_delta_e_cmd': float(m[S_TV_DELTA_E]), 'tv_beta_cmd': float(m[S_TV_BETA])})
    else:
        out.update(dict.fromkeys(_NAN_WITHOUT_SAMPLES, math.nan))
        out.update(dict.fromkeys(_ZERO_WITHOUT_SAMPLES, 0.0))
        out['V_overshoot_pct'] = overshoot_pct(math.nan, math.nan, p.V_step)
        out['h_overshoot_pct'] = overshoot_pct(math.nan, math.nan, p.h_step)
    out.update(estimate_errors(record, p, n))
    if oracle is not None:
        out.update(oracle_distance(s, oracle, dt))
    out['reason'] = record.meta.get('reason') or record.meta.get('aborted')
    completed = bool(finite and n >= p.step_count and not record.meta.get('diverged')
                     and not record.meta.get('aborted'))
    out.update(verdict(out, completed))
    return out


#: The metrics of a record without samples: nan, or 0 (a time at a limit, an integral).
_NAN_WITHOUT_SAMPLES = (
    'peak_abs_V_error', 'final_abs_V_error', 'rms_V_error', 'peak_abs_h_error', 'final_abs_h_error', 'rms_h_error',
    'max_abs_alpha_deg', 'max_abs_Q_deg_s', 'delta_e_min_deg', 'delta_e_max_deg', 'beta_min', 'beta_max',
    'final_abs_V_cmd_error', 'final_abs_h_cmd_error', 'V_c_98pct_s', 'h_c_98pct_s', 'V_98pct_s', 'h_98pct_s',
    'peak_abs_gamma_error_deg', 'V_error_settled_s', 'gamma_error_settled_s', 'h_error_settled_s',
    'tv_delta_e_cmd', 'tv_beta_cmd')
_ZERO_WITHOUT_SAMPLES = (
    'beta_saturated_s', 'beta_upper_saturated_s', 'delta_e_saturated_s', 'governor_active_s', 'ise_V_error',
    'iae_V_error', 'ise_gamma_error', 'iae_gamma_error', 'ise_h_error', 'iae_h_error', 'effort_delta_e', 'effort_beta')


def estimate_errors(record: RunRecord, p: Config, n: int) -> dict[str, float]:
    """``{P_V,P_gamma,P_Q}_error_{1s,10s,100s,final,mean}``: ``|P_hat - P| / |P|`` from the internals
    (nothing when the controller does not publish ``P_V_0..4``, ``P_gamma_0``, ``P_Q_0..6``)."""
    internals = record.topics.get(TOPIC_INTERNALS)
    names = [f'{vector}_{i}' for vector, size in SIZES.items() for i in range(size)]
    if internals is None or n == 0 or any(x not in internals.names for x in names):
        return {}
    truth = true_parameters(get_case(p.uncertainty_case).apply())
    index = {name: i for i, name in enumerate(internals.names)}
    where = [index[c] for c in names]
    first = where[0]
    block = internals.values[:n, first:first + len(where)] if where == list(range(first, first + len(where))) \
        else internals.values[:n, where]
    columns = _contiguous_columns(block)
    out: dict[str, float] = {}
    square, term = np.empty(n), np.empty(n)
    row = 0
    for vector, size in SIZES.items():
        P = truth[vector]
        np.subtract(columns[row], P[0], out=square)
        np.multiply(square, square, out=square)
        for i in range(1, size):  # |P_hat - P|^2, summed in component order
            np.subtract(columns[row + i], P[i], out=term)
            np.multiply(term, term, out=term)
            np.add(square, term, out=square)
        row += size
        error = np.sqrt(square, out=square)
        error /= np.linalg.norm(P)
        for at in ESTIMATE_TIMES:
            k = round(at / p.control_period)
            out[f'{vector}_error_{at:g}s'] = float(error[k]) if k < n else math.nan
        out[f'{vector}_error_final'] = float(error[-1])
        out[f'{vector}_error_mean'] = float(np.mean(error))
    return out


def oracle_distance(s: dict[str, np.ndarray], oracle: RunRecord, dt: float) -> dict[str, float]:
    """``oracle_L2_{V,gamma,h}``: ``sqrt(sum (x - x_oracle)^2 T)`` over the samples both runs have."""
    o = oracle.topics.get(TOPIC_STATE_TRUE) or oracle[TOPIC_STATE]
    n = min(len(s['V']), len(o))
    return {f'oracle_L2_{name}': math.sqrt(float(np.sum((s[name][:n] - o[name][:n]) ** 2)) * dt)
            for name in ('V', 'gamma', 'h')}


def overshoot_pct(above: float, below: float, step: float) -> float:
    """How far beyond its target ``x_cmd`` the vehicle went, in per cent of ``step``.

    :param above: ``max(x - x_cmd)`` over the run; ``below``: ``min(x - x_cmd)``.
    """
    if step == 0 or math.isnan(above):
        return 0.0 if step == 0 else math.nan
    beyond = above if step > 0 else -below
    return max(0.0, beyond) / abs(step) * 100.0


def verdict(m: Mapping[str, Any], completed: bool) -> dict[str, bool]:
    """``completed``, ``tracking_converged`` (against the references only: what the plant node can
    judge) and ``converged`` (also within ``CONVERGED_*_CMD_ERROR`` of the targets) of metrics ``m``."""
    tracking = bool(completed and m['final_abs_V_error'] <= CONVERGED_V_ERROR
                    and m['final_abs_h_error'] <= CONVERGED_H_ERROR
                    and m['max_abs_alpha_deg'] <= CONVERGED_ALPHA_DEG)
    return {'completed': completed, 'tracking_converged': tracking,
            'converged': bool(tracking and m['final_abs_V_cmd_error'] <= CONVERGED_V_CMD_ERROR
                              and m['final_abs_h_cmd_error'] <= CONVERGED_H_CMD_ERROR)}


_COLUMNS = (
    ('case', None, '{}'),
    ('conv', 'converged', '{}'),
    ('peak|dV| m/s', 'peak_abs_V_error', '{:.3f}'),
    ('final|dV|', 'final_abs_V_error', '{:.1e}'),
    ('peak|dh| m', 'peak_abs_h_error', '{:.2f}'),
    ('final|dh|', 'final_abs_h_error', '{:.1e}'),
    ('max|alpha| deg', 'max_abs_alpha_deg', '{:.2f}'),
    ('max|Q| deg/s', 'max_abs_Q_deg_s', '{:.2f}'),
    ('delta_e deg', ('delta_e_min_deg', 'delta_e_max_deg'), '[{:.2f}, {:.2f}]'),
    ('beta', ('beta_min', 'beta_max'), '[{:.3f}, {:.3f}]'),
    ('beta sat s', 'beta_saturated_s', '{:.2f}'),
    ('delta_e sat s', 'delta_e_saturated_s', '{:.2f}'),
    ('governor s', 'governor_active_s', '{:.2f}'),
    ('final|V-V_cmd|', 'final_abs_V_cmd_error', '{:.1e}'),
    ('final|h-h_cmd|', 'final_abs_h_cmd_error', '{:.1e}'),
)


def table(results: dict[str, dict[str, Any]], beside: dict[str, dict[str, Any]] | None = None) -> str:
    """A markdown table of per-case metrics; with ``beside`` (the same cases flown otherwise) each cell is
    ``result / beside``."""

    def cell(m: dict[str, Any], key: str | tuple[str, ...], fmt: str) -> str:
        if isinstance(key, tuple):
            return fmt.format(*(m[k] for k in key))
        return fmt.format('yes' if m[key] is True else 'NO' if m[key] is False else m[key])

    header = [c[0] for c in _COLUMNS]
    rows = []
    for case, m in results.items():
        row = []
        for _, key, fmt in _COLUMNS:
            if key is None:
                row.append(case)
            else:
                row.append(cell(m, key, fmt) + ('' if beside is None else f' / {cell(beside[case], key, fmt)}'))
        rows.append(row)
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = ['| ' + ' | '.join(h.ljust(w) for h, w in zip(header, widths)) + ' |',
             '|' + '|'.join('-' * (w + 2) for w in widths) + '|']
    lines += ['| ' + ' | '.join(v.ljust(w) for v, w in zip(r, widths)) + ' |' for r in rows]
    return '\n'.join(lines)
