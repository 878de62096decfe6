"""The batch engine flies the direct engine's compiled loop: hold it to the same bits.

Every signal of every sample, every metric, every verdict and envelope reason
equal the direct engine's exactly, with the additions of issue 10 on (the
default) and with ``paper_literal``; a run's outcome does not depend on its
neighbours in a batch, on its position or on the number of threads.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from hsv_ros import batch, metrics
from hsv_ros.scenarios import PAPER_CASES
from hsv_ros.simulation import simulate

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
    # the other built-in controllers: the CE baseline (also at a limit, with a swept gain) and the oracle
    {'uncertainty_case': 'minus40', 'controller': 'ce'},
    {'uncertainty_case': 'nominal', 'controller': 'ce', 'beta_max': 0.3, 'adaptation_gain_factor': 10.0},
    {'uncertainty_case': 'random3', 'controller': 'oracle', 'V_step': -100.0},
]
RUNS = [{**SHORT, **r} for r in RUNS]
#: The additions of issue 10 (on by default) and the paper's law.
MODES = {'additions': {}, 'paper_literal': {'paper_literal': True}}


@pytest.fixture(scope='module', params=list(MODES))
def flown(request):
    """Each run by both engines: the batch flies them all together on two threads."""
    runs = [{**r, **MODES[request.param]} for r in RUNS]
    flown = batch.simulate_batch(runs, record=True, threads=2)
    return request.param, runs, [(simulate(v), b) for v, b in zip(runs, flown)]


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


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
def test_every_signal_of_every_sample_is_the_same(flown, i):
    direct, flown_batch = flown[2][i]
    assert flown_batch.record.topics.keys() == direct.topics.keys()
    for topic, d in direct.topics.items():
        b = flown_batch.record[topic]
        assert b.names == d.names and np.array_equal(b.t, d.t), topic
        assert b.values.tobytes() == d.values.tobytes(), topic
    assert flown_batch.diverged == direct.meta['diverged']


@pytest.mark.parametrize('i', range(len(RUNS)))
def test_metrics_are_those_of_the_direct_record(flown, i):
    _, runs, pairs = flown
    direct, flown_batch = pairs[i]
    expected = metrics.compute(direct, runs[i])
    assert expected.keys() == flown_batch.metrics.keys()
    assert {k: v for k, v in flown_batch.metrics.items() if not _same(v, expected[k])} == {}


def test_the_diverging_run_stops_early_without_disturbing_the_others(flown):
    _, runs, pairs = flown
    _, flown_batch = pairs[RUNS.index({**SHORT, **DIVERGING})]
    assert flown_batch.diverged and 0 < flown_batch.metrics['samples'] < 200
    assert not flown_batch.metrics['completed'] and flown_batch.metrics['reason'].startswith('left the envelope: ')
    alone = batch.simulate_batch([runs[0]])[0]
    assert alone.metrics == pairs[0][1].metrics


@pytest.mark.parametrize('threads', [1, 3])
def test_a_run_gets_the_same_bits_wherever_it_sits_in_a_batch(threads):
    """Chunks of different sizes, positions and orders, on one thread and on three, with runs whose
    governor and projection act and one that leaves the envelope."""
    varied = ({}, {'beta_max': 0.3}, {'elevator_limit_deg': 2.0}, {'V_step': -200.0}, {'paper_literal': True})
    runs = [{**SHORT, 'duration': 1.0, 'uncertainty_case': f'random{i}', **varied[i % len(varied)]}
            for i in range(19)]
    runs[7]['envelope_alpha_deg'] = 1.0
    whole = [r.metrics for r in batch.simulate_batch(runs, threads=2)]
    for chunk in (runs[3:4], runs[:8], runs[5:18], runs[::-1], runs[1::2]):
        for r, run in zip(chunk, batch.simulate_batch(chunk, threads=threads)):
            assert run.metrics == whole[runs.index(r)]


def test_the_oracle_distance_is_that_of_the_direct_engines_twin():
    """``oracle=True``: one twin per group of runs that share it, and the metrics of the direct engine's
    record measured against the direct engine's flight of the twin."""
    from hsv_ros.configuration import Config
    from hsv_ros.control.oracle import twin

    runs = [{**SHORT, 'uncertainty_case': c, 'controller': k}
            for c in ('nominal', 'minus40') for k in ('ii', 'ce', 'oracle')]
    flown = batch.simulate_batch(runs, threads=2, oracle=True)
    for values, b in zip(runs, flown):
        config = Config.of(values)
        expected = metrics.compute(simulate(config), config, simulate(twin(config)))
        assert set(b.metrics) == set(expected)
        assert all(_same(b.metrics[k], expected[k]) for k in expected), values
        assert (b.metrics['oracle_L2_V'] == 0.0) == (values['controller'] == 'oracle')


def test_metrics_only_runs_reuse_a_threads_traces_without_reading_a_previous_run():
    """Without ``record`` the runs of a thread write the same scratch traces (no new 9 MB a run):
    a short run after a long one, a diverged one, one with a sensor model (truth and measurement
    differ), controllers with fewer and more internals and another control rate, on one thread,
    each give the metrics of its own direct record."""
    runs = [RUNS[RUNS.index({**SHORT, **DIVERGING})], *RUNS]
    runs.insert(1, {**SHORT, 'uncertainty_case': 'nominal', 'duration': 5.0})
    runs.insert(3, {**SHORT, 'uncertainty_case': 'minus40', 'sensor_profile': 'ins_grade'})  # truth != state
    flown = batch.simulate_batch(runs, threads=1)
    for values, b in zip(runs, flown):
        assert b.record is None
        expected = metrics.compute(simulate(values), values)
        assert {k: v for k, v in b.metrics.items() if not _same(v, expected[k])} == {}, values
    again = batch.simulate_batch(runs[:1], threads=1)[0]
    assert again.metrics == flown[0].metrics


FAULTS_A_RUN = """
import resource
from hsv_ros import batch
runs = [{'duration': 200.0, 'uncertainty_case': f'random{i}'} for i in range(6)]
batch.simulate_batch(runs[:2], threads=1)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
batch.simulate_batch(runs, threads=1)
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / len(runs), batch.keep_freed_memory())
"""


def test_metrics_only_runs_fault_in_no_new_memory() -> None:
    """After a first run, a thread's metrics-only runs reuse its traces and glibc keeps what their metrics
    free: next to no page faults a run (a 200 s run faulted 1400-2800 pages before, ~6 us each here). In a
    fresh interpreter, where nothing else set glibc's thresholds."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, '-c', FAULTS_A_RUN], capture_output=True, text=True, check=True).stdout
    faults, kept = out.split()
    if kept != 'True':
        pytest.skip('not glibc: the thresholds are left alone')
    assert float(faults) < 30, f'{float(faults):.0f} page faults a run'
