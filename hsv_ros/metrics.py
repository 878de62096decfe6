"""Tracking metrics of a run, the numbers reports, tests and benchmarks quote.

Errors are against the prefiltered references ``V_c`` and ``h_c`` at the same
stamps. ``final_*`` is the maximum over the last ``final_window`` seconds.
``final_abs_*_cmd_error`` is against the raw targets ``V0 + V_step``, ``h0 + h_step``
at the last sample: a reference that waited (a governor) cannot hide a vehicle
that never arrived. ``V_98pct_s``/``h_98pct_s`` are the vehicle's times to 98 % of
the step, ``V_c_98pct_s``/``h_c_98pct_s`` the reference's. ``V_overshoot_pct``/``h_overshoot_pct``
is how far the vehicle went beyond its target, in per cent of the step (0 for a zero step or
none): the bound of issue 10 is 5 %.

The comparison of controllers (docs/comparison.md) adds, from the same record
(integrals by the rectangle rule over the control period ``T``):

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
from hsv_ros.control.truth import SIZES, true_parameters
from hsv_ros.parameters import Config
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
    """``values.T`` (a row per signal), copied only when a signal's samples are not side by side."""
    columns = values.T
    return columns if columns.strides[-1] == columns.itemsize else np.ascontiguousarray(columns)


def _time_where(mask: np.ndarray, dt: float) -> float:
    return float(np.count_nonzero(mask)) * dt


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
    expected = p.step_count
    e_V = s['V'] - r['V_c']
    e_h = s['h'] - r['h_c']
    final = t >= (t[-1] - FINAL_WINDOW) if len(t) else t.astype(bool)
    finite = bool(len(t)) and all(np.all(np.isfinite(v)) for v in s.values())
    beta = s['beta']
    tol = AT_LIMIT  # the governor's and the projection's "at a limit"
    at_upper = beta >= p.beta_max - tol
    at_lower = beta <= p.beta_min + tol
    at_elevator_limit = np.abs(s['delta_e']) >= math.radians(p.elevator_limit_deg) - tol
    governed = (r['V_governed'] != 0.0) | (r['h_governed'] != 0.0)
    V_cmd, h_cmd = p.V0 + p.V_step, p.h0 + p.h_step

    def peak(x: np.ndarray) -> float:
        return float(np.max(np.abs(x))) if len(x) else math.nan

    out: dict[str, Any] = {
        'samples': len(t),
        'duration_s': round(len(t) * dt, 9),
        'peak_abs_V_error': peak(e_V),
        'final_abs_V_error': peak(e_V[final]),
        'rms_V_error': float(np.sqrt(np.mean(e_V**2))) if len(t) else math.nan,
        'peak_abs_h_error': peak(e_h),
        'final_abs_h_error': peak(e_h[final]),
        'rms_h_error': float(np.sqrt(np.mean(e_h**2))) if len(t) else math.nan,
        'max_abs_alpha_deg': math.degrees(peak(s['alpha'])),
        'max_abs_Q_deg_s': math.degrees(peak(s['Q'])),
        'delta_e_min_deg': math.degrees(float(np.min(s['delta_e']))) if len(t) else math.nan,
        'delta_e_max_deg': math.degrees(float(np.max(s['delta_e']))) if len(t) else math.nan,
        'beta_min': float(np.min(beta)) if len(t) else math.nan,
        'beta_max': float(np.max(beta)) if len(t) else math.nan,
        'beta_saturated_s': _time_where(at_upper | at_lower, dt),
        'beta_upper_saturated_s': _time_where(at_upper, dt),
        'delta_e_saturated_s': _time_where(at_elevator_limit, dt),
        'governor_active_s': _time_where(governed, dt),
        'final_abs_V_cmd_error': abs(float(s['V'][-1]) - V_cmd) if len(t) else math.nan,
        'final_abs_h_cmd_error': abs(float(s['h'][-1]) - h_cmd) if len(t) else math.nan,
        'V_c_98pct_s': _settle_time(t, r['V_c'], p.V_step),
        'h_c_98pct_s': _settle_time(t, r['h_c'], p.h_step),
        'V_98pct_s': _settle_time(t, s['V'], p.V_step),
        'h_98pct_s': _settle_time(t, s['h'], p.h_step),
        'V_overshoot_pct': overshoot_pct(float(np.max(s['V'] - V_cmd)) if len(t) else math.nan,
                                         float(np.min(s['V'] - V_cmd)) if len(t) else math.nan, p.V_step),
        'h_overshoot_pct': overshoot_pct(float(np.max(s['h'] - h_cmd)) if len(t) else math.nan,
                                         float(np.min(s['h'] - h_cmd)) if len(t) else math.nan, p.h_step),
    }
    out.update(comparison(record, p, t, s, r))
    if oracle is not None:
        out.update(oracle_distance(s, oracle, dt))
    out['reason'] = record.meta.get('reason') or record.meta.get('aborted')
    completed = bool(finite and len(t) >= expected and not record.meta.get('diverged')
                     and not record.meta.get('aborted'))
    out.update(verdict(out, completed))
    return out


def comparison(record: RunRecord, p: Config, t: np.ndarray, s: dict[str, np.ndarray],
               r: dict[str, np.ndarray]) -> dict[str, float]:
    """The comparison's metrics of a run (see the module docstring), but the oracle distance."""
    dt = p.control_period
    errors = {'V': s['V'] - r['V_c'], 'gamma': s['gamma'] - r['gamma_c'], 'h': s['h'] - r['h_c']}
    out: dict[str, float] = {}
    for name, e in errors.items():
        out[f'ise_{name}_error'] = float(np.sum(e * e)) * dt
        out[f'iae_{name}_error'] = float(np.sum(np.abs(e))) * dt
    out['peak_abs_gamma_error_deg'] = math.degrees(float(np.max(np.abs(errors['gamma'])))) if len(t) else math.nan
    for name, e in errors.items():
        out[f'{name}_error_settled_s'] = _settled(t, e, SETTLE_BANDS[name], dt)
    out['effort_delta_e'] = float(np.sum(s['delta_e'] ** 2)) * dt
    out['effort_beta'] = float(np.sum(s['beta'] ** 2)) * dt
    n = len(t)
    if TOPIC_COMMAND in record.topics and len(record[TOPIC_COMMAND]) >= n:
        cmd = record[TOPIC_COMMAND]
        limit = math.radians(p.elevator_limit_deg)
        delta_e = np.clip(cmd['delta_e_cmd'][:n], -limit, limit)
        beta = np.clip(cmd['beta_cmd'][:n], p.beta_min, p.beta_max)
        out['tv_delta_e_cmd'] = float(np.sum(np.abs(np.diff(delta_e))))
        out['tv_beta_cmd'] = float(np.sum(np.abs(np.diff(beta))))
    else:
        out['tv_delta_e_cmd'] = out['tv_beta_cmd'] = math.nan
    out.update(estimate_errors(record, p, n))
    return out


def _settled(t: np.ndarray, e: np.ndarray, band: float, dt: float) -> float:
    """The time from which ``|e| <= band`` to the end: 0 if always, nan if not at the end."""
    if not len(t):
        return math.nan
    outside = np.nonzero(np.abs(e) > band)[0]
    if not len(outside):
        return 0.0
    last = outside[-1]
    return math.nan if last == len(t) - 1 else float(t[last]) + dt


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


def _settle_time(t: np.ndarray, ref: np.ndarray, step: float) -> float:
    """First time ``ref`` (a reference or the vehicle's own signal) has covered 98 % of the step
    and stays beyond (nan if never)."""
    if not len(t) or step == 0:
        return 0.0 if len(t) else math.nan
    progress = (ref - ref[0]) / step
    below = np.nonzero(progress < 0.98)[0]
    if not len(below):
        return float(t[0])
    last = below[-1]
    return float(t[last + 1]) if last + 1 < len(t) else math.nan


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


def table(results: dict[str, dict[str, Any]]) -> str:
    """A markdown table of per-case metrics."""
    header = [c[0] for c in _COLUMNS]
    rows = []
    for case, m in results.items():
        row = []
        for _, key, fmt in _COLUMNS:
            if key is None:
                row.append(case)
            elif isinstance(key, tuple):
                row.append(fmt.format(*(m[k] for k in key)))
            else:
                row.append(fmt.format('yes' if m[key] is True else 'NO' if m[key] is False else m[key]))
        rows.append(row)
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    lines = ['| ' + ' | '.join(h.ljust(w) for h, w in zip(header, widths)) + ' |',
             '|' + '|'.join('-' * (w + 2) for w in widths) + '|']
    lines += ['| ' + ' | '.join(v.ljust(w) for v, w in zip(r, widths)) + ' |' for r in rows]
    return '\n'.join(lines)
