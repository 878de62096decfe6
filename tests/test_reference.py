"""Prefilter step response and the analytic derivative of (3)."""
import math

import numpy as np
import pytest

from hsv_ros import signals
from hsv_ros.plant import PlantState
from hsv_ros.reference import ReferenceGenerator, ReferenceParams
from hsv_ros.simulation import simulate


def _state(t, V=4590.3, h=33528.0, gamma=0.0):
    return PlantState(t, V, h, gamma, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0)


def test_prefilter_step_response_is_second_order():
    p = ReferenceParams(V_wn=0.1, V_zeta=0.9, h_wn=0.05, h_zeta=0.9)
    gen = ReferenceGenerator(p, 0.01)
    gen.reset(4590.3, 33528.0)
    gen.set_targets(4690.3, 34528.0)
    refs = [gen.step(_state(k * 0.01)) for k in range(6001)]
    for wn, z, step, get in ((0.1, 0.9, 100.0, lambda r: (r.V_c - 4590.3, r.V_c_dot)),
                             (0.05, 0.9, 1000.0, lambda r: (r.h_c - 33528.0, r.h_c_dot))):
        wd = wn * math.sqrt(1 - z * z)
        for k in (100, 1000, 3000, 6000):
            t = k * 0.01
            e = math.exp(-z * wn * t)
            y = step * (1 - e * (math.cos(wd * t) + z / math.sqrt(1 - z * z) * math.sin(wd * t)))
            y_dot = step * e * wn / math.sqrt(1 - z * z) * math.sin(wd * t)
            value, rate = get(refs[k])
            assert value == pytest.approx(y, abs=1e-9 * step)
            assert rate == pytest.approx(y_dot, abs=1e-9 * step)


def test_prefilters_reach_98_percent_by_100_s():
    rec = simulate({'duration': 100.0})
    ref = rec[signals.TOPIC_REFERENCE]
    assert (ref['V_c'][-1] - ref['V_c'][0]) / 100.0 >= 0.98
    assert (ref['h_c'][-1] - ref['h_c'][0]) / 1000.0 >= 0.98


def test_fpa_command_matches_eq3_and_its_derivative():
    """gamma_c of (3) from the logged signals, and gamma_c' against a finite difference of gamma_c."""
    rec = simulate({'duration': 30.0, 'control_rate_hz': 1000.0, 'plant_substeps': 1})
    ref, st = rec[signals.TOPIC_REFERENCE], rec[signals.TOPIC_STATE]
    p = ReferenceParams()
    e_h = st['h'] - ref['h_c']
    integral = np.concatenate([[0.0], np.cumsum(e_h[:-1]) * 1e-3])
    np.testing.assert_allclose(ref['gamma_c'], -np.arctan(p.k_h * e_h + p.k_i * integral), rtol=0, atol=1e-12)
    dt = 1e-3
    fd = (ref['gamma_c'][2:] - ref['gamma_c'][:-2]) / (2 * dt)
    analytic = ref['gamma_c_dot'][1:-1]
    scale = np.max(np.abs(analytic))
    assert np.max(np.abs(fd - analytic)) < 2e-3 * scale


@pytest.mark.parametrize('bad', [{'k_h': 0.0}, {'V_wn': -1.0}, {'h_zeta': math.nan}])
def test_bad_reference_parameters_are_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        ReferenceParams(**bad)
