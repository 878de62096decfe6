"""The batch engine is a second implementation of the direct engine's equations: hold it to them.

Every signal of every sample agrees to 1e-9 relative (to the signal's largest
magnitude in the run, since many signals cross zero), the metrics to 1e-9, the
verdicts and envelope reasons exactly, with the additions of issue 10 on (the
default) and with ``paper_literal``; a run's outcome does not depend on its
neighbours in a batch.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from hsv_ros import metrics
from hsv_ros.batch import engine
from hsv_ros.scenarios import PAPER_CASES
from hsv_ros.simulation import simulate

RTOL = 1e-9
SHORT = {'duration': 2.0}
DIVERGING = {'uncertainty_case': 'nominal', 'engine_wn': 5000.0, 'plant_substeps': 1}  # RK4 unstable: inf in 0.7 s
RUNS: list[dict[str, Any]] = [
    *({'uncertainty_case': c} for c in PAPER_CASES),
    *({'uncertainty_case': f'random{i}'} for i in range(10)),
    *({'uncertainty_case': c, 'V_step': -100.0, 'h_step': -1000.0} for c in ('nominal', 'minus40', 'random3')),
    *({'uncertainty_case': c, 'V_step': 200.0, 'h_step': 2000.0} for c in ('plus40', 'thrust_low_drag_high')),
    {'uncertainty_case': 'nominal', 'V_step': -200.0, 'h_step': -2000.0},
    {'uncertainty_case': 'nominal', 'V_step': 0.0, 'h_step': 0.0},
    {'uncertainty_case': 'moment_low_lift_high', 'V_step': 0.0, 'h_step': 0.0, 'duration': 30.0},  # converged
    {'uncertainty_case': 'nominal', 'gamma0': 0.01},
    {'uncertainty_case': 'plus40', 'gamma0': 0.0312, 'theta0': 0.0312},
    {'uncertainty_case': 'random5', 'Q0': 0.01, 'gamma0': -0.005},
    {'uncertainty_case': 'minus40', 'V0': 4200.0, 'h0': 31000.0},
    DIVERGING,
    {'uncertainty_case': 'nominal', 'control_rate_hz': 50.0, 'plant_substeps': 1},
    {'uncertainty_case': 'random7', 'control_rate_hz': 50.0, 'plant_substeps': 1},
    {'uncertainty_case': 'moment_low_lift_high', 'control_rate_hz': 200.0, 'plant_substeps': 4},
    {'uncertainty_case': 'nominal', 'plant_substeps': 3, 'k_Q': 4.0, 'r_V': 1.0, 'lam': 25.0, 'h_wn': 0.08},
    {'uncertainty_case': 'random11', 'beta_max': 1.0, 'elevator_limit_deg': 15.0, 'V_wn': 0.2},
    {'uncertainty_case': 'nominal', 'beta_max': 0.3},  # beta at its limit: governor, saturation-aware adaptation
    {'uncertainty_case': 'nominal', 'elevator_limit_deg': 0.5},  # delta_e at its limit
    {'uncertainty_case': 'nominal', 'envelope_alpha_deg': 1.0},  # leaves the envelope at 0.7 s
    {'uncertainty_case': 'minus40', 'envelope_h_max': 33000.0},  # outside from the start: no sample
]
RUNS = [{**SHORT, **r} for r in RUNS]
#: The additions of issue 10 (on by default) and the paper's law.
MODES = {'additions': {}, 'paper_literal': {'paper_literal': True}}


@pytest.fixture(scope='module', params=list(MODES))
def flown(request):
    """Each run by both engines: the batch flies them all together (groups of rates, substeps, durations)."""
    runs = [{**r, **MODES[request.param]} for r in RUNS]
    batch = engine.simulate_batch(runs, record=True)
    return request.param, runs, [(simulate(v), b) for v, b in zip(runs, batch)]


def _close(a: object, b: object) -> bool:
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    if isinstance(a, (bool, int, str)) or a is None:
        return a == b
    assert isinstance(a, float) and isinstance(b, float)
    return abs(a - b) <= RTOL * max(abs(a), abs(b))


def test_enough_runs_of_every_kind(flown):
    mode, runs, pairs = flown
    assert len(runs) >= 30
    computed = [metrics.compute(d) for d, _ in pairs]
    verdicts = [(m['converged'], m['completed']) for m in computed]
    assert (True, True) in verdicts and (False, True) in verdicts and (False, False) in verdicts
    reasons = [m['reason'] for m in computed if m['reason']]
    assert any('alpha = ' in r for r in reasons) and any(': h = ' in r for r in reasons)
    assert any(m['delta_e_saturated_s'] > 0 for m in computed)
    governed = [m['governor_active_s'] > 0 for m in computed]
    assert any(governed) if mode == 'additions' else not any(governed)


@pytest.mark.parametrize('i', range(len(RUNS)))
def test_every_signal_of_every_sample_agrees(flown, i):
    direct, batch = flown[2][i]
    assert batch.record.topics.keys() == direct.topics.keys()
    for topic, d in direct.topics.items():
        b = batch.record[topic]
        assert b.names == d.names and len(b) == len(d), topic
        assert np.array_equal(b.t, d.t), topic
        if not len(d):
            continue
        scale = np.max(np.abs(d.values), axis=0)
        err = np.max(np.abs(b.values - d.values), axis=0)
        bad = [(n, e / s) for n, e, s in zip(d.names, err, scale) if not e <= RTOL * s]
        assert not bad, f'{topic}: {bad}'
    assert batch.diverged == direct.meta['diverged']


@pytest.mark.parametrize('i', range(len(RUNS)))
def test_metrics_equal_those_of_the_direct_record(flown, i):
    _, runs, pairs = flown
    direct, batch = pairs[i]
    expected = metrics.compute(direct, runs[i])
    assert batch.metrics.keys() == expected.keys()
    assert {k: v for k, v in batch.metrics.items() if not _close(v, expected[k])} == {}
    from_record = metrics.compute(batch.record, runs[i])
    assert {k: v for k, v in batch.metrics.items() if not _close(v, from_record[k])} == {}


def test_the_diverging_run_stops_early_without_disturbing_the_others(flown):
    _, runs, pairs = flown
    _, batch = pairs[RUNS.index({**SHORT, **DIVERGING})]
    assert batch.diverged and 0 < batch.metrics['samples'] < 200 and not batch.metrics['completed']
    assert batch.metrics['reason'].startswith('left the envelope: ')
    alone = engine.simulate_batch([runs[0]])[0]
    assert alone.metrics == pairs[0][1].metrics


def test_a_run_gets_the_same_bits_wherever_it_sits_in_a_batch():
    """Chunks of different sizes and positions (numpy's SIMD loops treat an array's tail apart), with
    runs whose governor and projection act (``np.where`` over the chunk) and one that leaves the envelope."""
    varied = ({}, {'beta_max': 0.3}, {'elevator_limit_deg': 2.0}, {'V_step': -200.0}, {'paper_literal': True})
    runs = [{**SHORT, 'duration': 1.0, 'uncertainty_case': f'random{i}', **varied[i % len(varied)]}
            for i in range(19)]
    runs[7]['envelope_alpha_deg'] = 1.0
    whole = [r.metrics for r in engine.simulate_batch(runs)]
    for chunk in (runs[3:4], runs[:8], runs[5:18], runs[::-1], runs[1::2]):
        for r, run in zip(chunk, engine.simulate_batch(chunk)):
            assert run.metrics == whole[runs.index(r)]


def test_dot_adds_in_index_order():
    """What :func:`hsv_ros.batch.loop._dot` relies on: numpy reduces a non-inner axis row by row."""
    from hsv_ros.batch.loop import _dot
    rng = np.random.default_rng(3)
    a = rng.normal(size=(7, 37)) * 10.0 ** rng.integers(-12, 12, size=(7, 37))
    b = rng.normal(size=(7, 37))
    expected = a[0] * b[0]
    for k in range(1, 7):
        expected = expected + a[k] * b[k]
    assert np.array_equal(_dot(a, b), expected)


def test_a_parameter_it_does_not_implement_is_refused(monkeypatch):
    from hsv_ros import parameters
    extra = parameters.ParamSpec('wind_gust', parameters.PLANT, 0.0, 'a parameter of the future')
    monkeypatch.setattr(engine, 'SPECS', (*parameters.SPECS, extra))
    with pytest.raises(engine.UnsupportedError, match=r'wind_gust.*--engine direct'):
        engine.simulate_batch([SHORT])


def test_a_controller_it_does_not_implement_is_refused(monkeypatch):
    monkeypatch.setattr(engine, 'ONLY', {'controller': ('another',)})
    with pytest.raises(engine.UnsupportedError, match=r'flies controller another only, not ii; fly with --engine'):
        engine.simulate_batch([SHORT])


def test_the_saturation_aware_update_is_the_scalar_modules():
    """:class:`BatchModule` against :class:`IIModule` with the actuator at either limit, inside, and
    a windup that is (and is not) projected out, column by column."""
    from hsv_ros.batch.loop import BatchModule
    from hsv_ros.control.ii_module import IIModule
    rng = np.random.default_rng(11)
    n, size = 6, 5
    scalar = [IIModule(size, 0.3, 2.0, 20.0, 0.01) for _ in range(n)]
    batch = BatchModule([IIModule(size, 0.3, 2.0, 20.0, 0.01) for _ in range(n)])
    projected = 0
    for _ in range(40):
        e, phi = rng.normal(size=n), rng.normal(size=(size, n))
        side = rng.integers(-1, 2, size=n).astype(float)
        u, u_f, e_f, estimate = batch.step(e, phi, saturation=side)
        for j, m in enumerate(scalar):
            before = m.P_hat.copy()
            out = m.step(float(e[j]), phi[:, j].copy(), saturation=int(side[j]))
            projected += bool(side[j]) and -float(phi[:, j] @ (m.P_hat - before)) == 0.0
            assert abs(out.u - u[j]) <= RTOL * max(1.0, abs(out.u)) and out.e_f == e_f[j]
            assert abs(out.u_f - u_f[j]) <= RTOL * max(1.0, abs(out.u_f))
            assert np.allclose(out.estimate, estimate[:, j], rtol=RTOL, atol=0.0)
            assert np.allclose(m.P_hat, batch.P_hat[:, j], rtol=RTOL, atol=0.0)
    assert projected
