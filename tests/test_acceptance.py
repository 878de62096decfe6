"""The paper's Section 4 scenario, flown by the batch engine (the direct engine's runs on threads):
the acceptance bounds of the core issue.

One set of gains (config/hsv_params.yaml), 200 s, estimates from zero, for the
paper case set and 20 seeded random ±40 % cases. A case in which beta sits at
its upper limit for more than 1 s is thrust-limited: its peak V bound is 15 m/s.
"""
import pytest

from hsv_ros import configuration, metrics
from hsv_ros.batch import simulate_batch
from hsv_ros.scenarios import SCENARIOS
from hsv_ros.simulation import simulate

CASES = SCENARIOS['paper'].cases + SCENARIOS['random'].cases


@pytest.fixture(scope='module')
def results():
    base = {**configuration.load_file(configuration.default_params_file()), 'duration': 200.0}
    runs = simulate_batch([{**base, 'uncertainty_case': case} for case in CASES])
    return {case: run.metrics for case, run in zip(CASES, runs)}


@pytest.mark.parametrize('case', CASES)
def test_case_meets_bounds(results, case):
    m = results[case]
    assert m['converged'] and m['samples'] == 20000
    assert m['delta_e_min_deg'] >= -20.0 and m['delta_e_max_deg'] <= 20.0
    assert m['beta_min'] >= 0.05 and m['beta_max'] <= 1.5
    assert m['max_abs_alpha_deg'] <= 10.0
    assert m['max_abs_Q_deg_s'] <= 10.0
    assert m['peak_abs_h_error'] <= 30.0
    assert m['final_abs_h_error'] <= 0.5
    thrust_limited = m['beta_upper_saturated_s'] > 1.0
    assert m['peak_abs_V_error'] <= (15.0 if thrust_limited else 2.0)
    assert m['final_abs_V_error'] <= 0.05
    assert m['V_c_98pct_s'] <= 100.0 and m['h_c_98pct_s'] <= 100.0


def test_the_paper_saturation_happens_only_when_thrust_is_low(results):
    """As the paper reports: beta saturates (briefly) when C_T is 40 % low, not in the nominal case."""
    assert results['nominal']['beta_upper_saturated_s'] == 0.0
    assert results['thrust_low_drag_high']['beta_upper_saturated_s'] > 1.0


def test_control_rate_sensitivity():
    """Nominal at 100 Hz and 1 kHz agree within 10 % on the peak errors (which occur in the first 5 s)."""
    slow = metrics.compute(simulate({'duration': 30.0}))
    fast = metrics.compute(simulate({'duration': 30.0, 'control_rate_hz': 1000.0, 'plant_substeps': 1}))
    for key in ('peak_abs_V_error', 'peak_abs_h_error'):
        assert slow[key] == pytest.approx(fast[key], rel=0.10), key
