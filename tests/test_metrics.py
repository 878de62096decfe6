"""Metrics against the target as well as the reference, on a hand-made record."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hsv_ros import metrics, signals
from hsv_ros.run_record import RunRecord, TopicTrace


def record(V: np.ndarray, V_c: np.ndarray, delta_e_deg: float = 0.0, beta: float = 0.2,
           V_governed: np.ndarray | None = None) -> tuple[RunRecord, dict]:
    """A record of ``len(V)`` samples at 100 Hz with h flying its reference exactly."""
    n = len(V)
    t = np.arange(n) * 0.01
    h = np.full(n, 33528.0)
    state = np.zeros((n, len(signals.STATE)))
    for name, col in (('V', V), ('h', h), ('delta_e', math.radians(delta_e_deg)), ('beta', beta)):
        state[:, signals.STATE.index(name)] = col
    ref = np.zeros((n, len(signals.REFERENCE)))
    ref[:, signals.REFERENCE.index('V_c')] = V_c
    ref[:, signals.REFERENCE.index('h_c')] = h
    if V_governed is not None:
        ref[:, signals.REFERENCE.index('V_governed')] = V_governed
    values = {'duration': n * 0.01, 'V0': float(V[0]), 'h0': 33528.0, 'V_step': 100.0, 'h_step': 0.0}
    topics = {signals.TOPIC_STATE: TopicTrace(signals.STATE, t, state),
              signals.TOPIC_REFERENCE: TopicTrace(signals.REFERENCE, t, ref)}
    return RunRecord(topics, {'parameters': values}), values


def test_converged_needs_the_target_not_only_the_reference() -> None:
    """A reference that waited short of the target, flown perfectly, is not a converged run."""
    V = np.linspace(4590.3, 4680.0, 3000)
    m = metrics.compute(*record(V, V))
    assert m['final_abs_V_error'] == 0.0 and m['completed']
    assert m['final_abs_V_cmd_error'] == pytest.approx(10.3)
    assert not m['converged'] and math.isnan(m['V_98pct_s'])
    V = np.concatenate([np.linspace(4590.3, 4690.3, 2000), np.full(1000, 4690.3)])
    m = metrics.compute(*record(V, V))
    assert m['converged'] and m['final_abs_V_cmd_error'] < 1e-9 and m['final_abs_h_cmd_error'] == 0.0
    assert m['V_98pct_s'] == pytest.approx(19.6, abs=0.011) and m['h_98pct_s'] == 0.0


def test_seconds_at_a_limit_and_governed() -> None:
    V = np.full(500, 4590.3)
    governed = np.zeros(500)
    governed[100:250] = 1.0
    m = metrics.compute(*record(V, V, delta_e_deg=-20.0, beta=1.5, V_governed=governed))
    assert m['delta_e_saturated_s'] == pytest.approx(5.0)
    assert m['beta_upper_saturated_s'] == pytest.approx(5.0) == m['beta_saturated_s']
    assert m['governor_active_s'] == pytest.approx(1.5)


def test_the_comparison_metrics_of_a_run() -> None:
    from hsv_ros.simulation import simulate

    values = {'duration': 12.0, 'uncertainty_case': 'minus40'}
    record = simulate(values)
    m = metrics.compute(record, values)
    dt = 0.01
    state, ref = record[signals.TOPIC_STATE], record[signals.TOPIC_REFERENCE]
    e_V = state['V'] - ref['V_c']
    assert m['ise_V_error'] == pytest.approx(np.sum(e_V**2) * dt, rel=1e-12)
    assert m['iae_h_error'] == pytest.approx(np.sum(np.abs(state['h'] - ref['h_c'])) * dt, rel=1e-12)
    assert m['effort_beta'] == pytest.approx(np.sum(state['beta']**2) * dt, rel=1e-12)
    assert m['tv_beta_cmd'] == pytest.approx(np.sum(np.abs(np.diff(np.clip(
        record[signals.TOPIC_COMMAND]['beta_cmd'], 0.05, 1.5)))), rel=1e-12)
    assert 0.0 < m['P_V_error_1s'] <= 1.5 and 0.0 < m['P_Q_error_10s'] <= 1.5
    assert math.isnan(m['P_V_error_100s'])  # the run is 12 s long
    assert 'oracle_L2_V' not in m
    with_oracle = metrics.compute(record, values, record)
    assert with_oracle['oracle_L2_V'] == with_oracle['oracle_L2_h'] == 0.0


def test_settled_is_when_the_error_enters_its_band_for_good() -> None:
    """``gamma_error_settled_s``: the sample after the last outside ``SETTLE_BANDS['gamma']``, 0 if never
    outside, nan if outside at the end."""
    band = metrics.SETTLE_BANDS['gamma']
    V = np.full(6, 4590.3)
    for pattern, expected in (([2, 2, 0, 2, 0, 0], 0.04), ([0] * 6, 0.0), ([2] * 6, math.nan)):
        rec, values = record(V, V)
        rec[signals.TOPIC_STATE].values[:, signals.STATE.index('gamma')] = np.array(pattern) * band
        got = metrics.compute(rec, values)['gamma_error_settled_s']
        assert got == pytest.approx(expected, abs=1e-12) if not math.isnan(expected) else math.isnan(got), pattern


def test_a_record_without_samples_has_nan_extremes_and_zero_integrals() -> None:
    one, values = record(np.full(1, 4590.3), np.full(1, 4590.3))
    rec = RunRecord({topic: TopicTrace(trace.names, trace.t[:0], trace.values[:0])
                     for topic, trace in one.topics.items()}, one.meta)
    m = metrics.compute(rec, values)
    assert m['samples'] == 0 and not m['completed'] and not m['converged']
    assert math.isnan(m['peak_abs_V_error']) and math.isnan(m['V_98pct_s']) and math.isnan(m['tv_beta_cmd'])
    assert m['ise_V_error'] == 0.0 == m['beta_saturated_s'] == m['effort_beta']
