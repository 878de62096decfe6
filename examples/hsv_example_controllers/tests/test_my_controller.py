"""Your own controller on the bench: the node suite flies it as the direct engine does, bit for bit.

The fixtures ``hsv_sil`` and ``hsv_direct`` come from hsv_ros's pytest plugin: no import,
no conftest.py. ``example_pd`` is this package's compiled controller, found through its
entry point; ``example_pitch_hold`` its Python-only one.
"""
import pytest

from hsv_sil.testing import assert_equal_to_direct, assert_within

#: Gains of the PD autopilot (its own parameters, PDController.PARAMETERS) and a short flight.
PD = {'pd_k_V': 0.1, 'pd_k_gamma': 8.0, 'pd_k_theta': 8.0, 'pd_k_Q': 4.0, 'duration': 10.0}


def test_the_suite_flies_my_controller_as_the_direct_engine(hsv_sil):
    result = hsv_sil(PD, controller='example_pd')
    assert result.verdict['completed']
    assert result.record['/hsv/controller/internals'].names == ('theta_c', 'theta_err', 'V_err', 'V_err_integral')
    assert_within(result, max_abs_alpha_deg=10.0, max_abs_Q_deg_s=10.0)
    assert_equal_to_direct(result)


@pytest.mark.parametrize('case', ['nominal', 'minus40'])
def test_my_controller_against_the_baseline(hsv_direct, case):
    """The direct engine alone (no ROS, a fraction of a second): my controller and the I&I baseline."""
    mine = hsv_direct({**PD, 'uncertainty_case': case}, controller='example_pd')
    baseline = hsv_direct({'duration': 10.0, 'uncertainty_case': case})
    assert mine.verdict['completed'] and baseline.verdict['completed']
    assert_within(mine, max_abs_alpha_deg=2 * baseline.metrics['max_abs_alpha_deg'] + 1.0)


def test_a_python_only_controller_flies_interpreted(hsv_direct):
    result = hsv_direct({'hold_k_theta': 4.0, 'hold_k_Q': 2.0, 'duration': 2.0}, controller='example_pitch_hold')
    assert result.verdict['completed']
    assert list(result.record['/hsv/controller/internals']['steps']) == [k + 1.0 for k in range(200)]
