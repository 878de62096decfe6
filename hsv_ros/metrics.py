"""Tracking metrics of a run, the numbers reports, tests and benchmarks quote.

Errors are against the prefiltered references ``V_c`` and ``h_c`` at the same
stamps. ``final_*`` is the maximum over the last ``final_window`` seconds.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hsv_ros.parameters import Config
from hsv_ros.run_record import RunRecord
from hsv_ros.signals import TOPIC_REFERENCE, TOPIC_STATE

FINAL_WINDOW = 20.0  #: s
#: A run counts as converged when it finished, stayed finite and ends inside these bounds.
CONVERGED_V_ERROR = 1.0  #: m/s
CONVERGED_H_ERROR = 5.0  #: m
CONVERGED_ALPHA_DEG = 30.0


def _aligned(record: RunRecord) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    state, ref = record[TOPIC_STATE], record[TOPIC_REFERENCE]
    n = min(len(state), len(ref))
    if n and not np.array_equal(state.t[:n], ref.t[:n]):
        raise ValueError('state and reference stamps differ: not a lock-step record')
    s = {name: state[name][:n] for name in state.names}
    r = {name: ref[name][:n] for name in ref.names}
    return state.t[:n], s, r


def _time_where(mask: np.ndarray, dt: float) -> float:
    return float(np.count_nonzero(mask)) * dt


def compute(record: RunRecord, values: Mapping[str, Any] | Config | None = None) -> dict[str, Any]:
    """Per-run metrics (SI units unless the key says ``deg``).

    :param record: a lock-step run (state and reference at the same stamps).
    :param values: the run's parameters (for actuator limits and the expected length);
        default: the record's ``meta['parameters']``.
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
    tol = 1e-9
    at_upper = beta >= p.beta_max - tol
    at_lower = beta <= p.beta_min + tol

    def peak(x: np.ndarray) -> float:
        return float(np.max(np.abs(x))) if len(x) else math.nan

    out = {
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
        'V_c_98pct_s': _settle_time(t, r['V_c'], p.V_step),
        'h_c_98pct_s': _settle_time(t, r['h_c'], p.h_step),
    }
    out['completed'] = bool(finite and len(t) >= expected and not record.meta.get('diverged')
                            and not record.meta.get('aborted'))
    out['converged'] = bool(
        out['completed'] and out['final_abs_V_error'] <= CONVERGED_V_ERROR
        and out['final_abs_h_error'] <= CONVERGED_H_ERROR
        and out['max_abs_alpha_deg'] <= CONVERGED_ALPHA_DEG)
    return out


def _settle_time(t: np.ndarray, ref: np.ndarray, step: float) -> float:
    """First time the reference has covered 98 % of its step and stays beyond (nan if never)."""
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
