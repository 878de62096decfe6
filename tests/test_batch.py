"""The batch engine is a second implementation of the direct engine's equations: hold it to them.

Every signal of every sample agrees to 1e-9 relative (to the signal's largest
magnitude in the run, since many signals cross zero), the metrics to 1e-9, the
verdicts exactly; a run's outcome does not depend on its neighbours in a batch.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hsv_ros import metrics
from hsv_ros.batch import engine
from hsv_ros.scenarios import PAPER_CASES
from hsv_ros.simulation import simulate

RTOL = 1e-9
SHORT = {'duration': 2.0}
DIVERGING = {'uncertainty_case': 'nominal', 'engine_wn': 5000.0, 'plant_substeps': 1}  # RK4 unstable: inf in 0.7 s
RUNS = [
    *({'uncertainty_case': c} for c in PAPER_CASES),
    *({'uncertainty_case': f'random{i}'} for i in range(10)),
    *({'uncertainty_case': c, 'V_step': -100.0, 'h_step': -1000.0} for c in ('nominal', 'minus40', 'random3')),
    *({'uncertainty_case': c, 'V_step': 200.0, 'h_step': 2000.0} for c in ('plus40', 'thrust_low_drag_high')),
    {'uncertainty_case': 'nominal', 'V_step': -200.0, 'h_step': -2000.0},
    {'uncertainty_case': 'nominal', 'V_step': 0.0, 'h_step': 0.0},
    {'uncertainty_case': 'moment_low_lift_high', 'V_step': 0.0, 'h_step': 0.0},  # converged in 2 s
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
]
RUNS = [{**SHORT, **r} for r in RUNS]


@pytest.fixture(scope='module')
def flown():
    """Each run by both engines: the batch flies them all together (three groups of rates and substeps)."""
    batch = engine.simulate_batch(RUNS, record=True)
    return [(simulate(v), b) for v, b in zip(RUNS, batch)]


def _close(a: float, b: float) -> bool:
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b if isinstance(a, (bool, int)) else abs(a - b) <= RTOL * max(abs(a), abs(b))


def test_enough_runs_of_every_kind(flown):
    assert len(RUNS) >= 30
    verdicts = [(m['converged'], m['completed']) for m in (metrics.compute(d) for d, _ in flown)]
    assert (True, True) in verdicts and (False, True) in verdicts and (False, False) in verdicts


@pytest.mark.parametrize('i', range(len(RUNS)))
def test_every_signal_of_every_sample_agrees(flown, i):
    direct, batch = flown[i]
    assert batch.record.topics.keys() == direct.topics.keys()
    for topic, d in direct.topics.items():
        b = batch.record[topic]
        assert b.names == d.names and len(b) == len(d) > 0, topic
        assert np.array_equal(b.t, d.t), topic
        scale = np.max(np.abs(d.values), axis=0)
        err = np.max(np.abs(b.values - d.values), axis=0)
        bad = [(n, e / s) for n, e, s in zip(d.names, err, scale) if not e <= RTOL * s]
        assert not bad, f'{topic}: {bad}'
    assert batch.diverged == direct.meta['diverged']


@pytest.mark.parametrize('i', range(len(RUNS)))
def test_metrics_equal_those_of_the_direct_record(flown, i):
    direct, batch = flown[i]
    expected = metrics.compute(direct, RUNS[i])
    assert batch.metrics.keys() == expected.keys()
    assert {k: v for k, v in batch.metrics.items() if not _close(v, expected[k])} == {}
    from_record = metrics.compute(batch.record, RUNS[i])
    assert {k: v for k, v in batch.metrics.items() if not _close(v, from_record[k])} == {}


def test_the_diverging_run_stops_early_without_disturbing_the_others(flown):
    i = RUNS.index({**SHORT, **DIVERGING})
    _, batch = flown[i]
    assert batch.diverged and 0 < batch.metrics['samples'] < 200 and not batch.metrics['completed']
    alone = engine.simulate_batch([RUNS[0]])[0]
    assert alone.metrics == flown[0][1].metrics


def test_a_run_gets_the_same_bits_wherever_it_sits_in_a_batch():
    """Chunks of different sizes and positions (numpy's SIMD loops treat an array's tail apart)."""
    runs = [{**SHORT, 'duration': 1.0, 'uncertainty_case': f'random{i}'} for i in range(19)]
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
    extra = parameters.ParamSpec('reference_governor', parameters.REFERENCE, True, 'an addition')
    monkeypatch.setattr(engine, 'SPECS', (*parameters.SPECS, extra))
    with pytest.raises(engine.UnsupportedError, match=r'reference_governor.*--engine direct'):
        engine.simulate_batch([SHORT])


def test_a_controller_it_does_not_implement_is_refused(monkeypatch):
    monkeypatch.setattr(engine, 'ONLY', {'controller': ('another',)})
    with pytest.raises(engine.UnsupportedError, match=r'flies controller another only, not ii; fly with --engine'):
        engine.simulate_batch([SHORT])
