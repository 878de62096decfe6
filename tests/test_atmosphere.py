"""Atmosphere (Dryden turbulence against its variance, autocorrelation and spectrum; the 1-cosine gust; the
density dispersion) and the actuator faults against their definitions."""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from hsv_ros import atmosphere, components, environment, plant, signals
from hsv_ros.configuration import Config
from hsv_ros.simulation import simulate
from hsv_ros.vehicle import VehicleConstants

SIGMA, L_W, SPEED, DT = 2.0, 533.4, 4590.3, 0.01


@pytest.fixture(scope='module')
def turbulence() -> np.ndarray:
    return atmosphere.dryden(SIGMA, L_W, SPEED, DT, 100_000, seed=7)


def test_dryden_has_its_variance_and_autocorrelation(turbulence: np.ndarray) -> None:
    """1e5 samples over 8600 correlation lengths: variance sigma_w^2, R_w(V tau) of MIL-F-8785C."""
    w = turbulence
    assert abs(w.mean()) < 0.05 * SIGMA
    assert w.var() == pytest.approx(SIGMA**2, rel=0.05)
    x = w - w.mean()
    for lag in (1, 5, 10, 20, 40):
        r = float(np.dot(x[:-lag], x[lag:]) / len(x))
        assert r == pytest.approx(float(atmosphere.dryden_autocorrelation(np.array(lag * DT), SIGMA, L_W, SPEED)),
                                  abs=0.03 * SIGMA**2)


def test_dryden_spectrum_is_the_milspec_one(turbulence: np.ndarray) -> None:
    """Welch's estimate against Phi_w(omega / V) / V in four bands from 0.2 to 8 Hz (the corner is
    V / L_w = 1.4 Hz; each band averages over 20 to 300 bins of about 48 segments: a few per cent)."""
    f, pxx = scipy.signal.welch(turbulence, fs=1.0 / DT, nperseg=4096)
    model = atmosphere.dryden_spectrum(2 * math.pi * f, SIGMA, L_W, SPEED) * 2 * math.pi  # per Hz
    for lo, hi in ((0.2, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 8.0)):
        band = (f >= lo) & (f < hi)
        assert np.mean(pxx[band] / model[band]) == pytest.approx(1.0, abs=0.08), (lo, hi)


def test_one_minus_cosine_gust() -> None:
    t = np.arange(0.0, 3.0, DT)
    w = atmosphere.one_minus_cosine(t, 10.0, 1.0, SPEED, SPEED)  # 1 s long at V
    assert np.all(w[t < 1.0] == 0.0) and np.all(w[t > 2.0 + 1e-9] == 0.0)
    assert w[np.argmin(np.abs(t - 1.5))] == pytest.approx(10.0)
    assert w[np.argmin(np.abs(t - 1.25))] == pytest.approx(5.0)


def test_gust_enters_alpha_as_w_over_V() -> None:
    """A steady 10 m/s updraft moves the lift as Delta alpha = w / V would."""
    c = Config.of({'duration': 1.0})
    p = components.make_plant(c)
    x = p.x.copy()
    out_still, out_gust, out_alpha = np.empty(plant.N_STATE), np.empty(plant.N_STATE), np.empty(plant.N_STATE)
    plant.rates(x, p.p, 0.0, 0.2, out_still)
    p.p[plant.WIND_W] = 10.0
    plant.rates(x, p.p, 0.0, 0.2, out_gust)
    p.p[plant.WIND_W] = 0.0
    x2 = x.copy()
    x2[3] += 10.0 / x[0]
    plant.rates(x2, p.p, 0.0, 0.2, out_alpha)
    assert out_gust[:5] == pytest.approx(out_alpha[:5], rel=1e-9, abs=1e-15)
    assert out_gust[1] != out_still[1]


def test_density_dispersion_scales_the_plant_atmosphere_only() -> None:
    assert atmosphere.constants(Config()) == VehicleConstants()
    c = atmosphere.constants(Config.of({'density_factor': 1.2, 'scale_height_factor': 0.9}))
    h = 33528.0
    nominal = VehicleConstants()
    expected = 1.2 * nominal.rho0 * math.exp(-h / (0.9 * nominal.h_scale))
    assert float(c.dynamic_pressure(1.0, h)) * 2 == pytest.approx(expected, rel=1e-14)


def test_elevator_faults() -> None:
    """Loss of effectiveness halves the elevator's moment; a bias adds a deflection; stuck freezes it."""
    c = Config.of({'duration': 1.0})
    p = components.make_plant(c)
    x = p.x.copy()
    x[plant.DELTA_E] = 0.02
    q_dot = {}
    for eta, bias in ((1.0, 0.0), (0.5, 0.0), (0.0, 0.0), (1.0, 0.01)):
        out = np.empty(plant.N_STATE)
        p.p[plant.ELEVATOR_EFFECTIVENESS], p.p[plant.ELEVATOR_BIAS] = eta, bias
        plant.rates(x, p.p, 0.0, 0.2, out)
        q_dot[eta, bias] = out[4]
    elevator = q_dot[1.0, 0.0] - q_dot[0.0, 0.0]
    assert q_dot[0.5, 0.0] - q_dot[0.0, 0.0] == pytest.approx(0.5 * elevator, rel=1e-9)
    assert q_dot[1.0, 0.01] - q_dot[1.0, 0.0] == pytest.approx(0.5 * elevator, rel=1e-9)  # 0.01 = 0.02 / 2


def test_thrust_loss_scales_the_thrust() -> None:
    c = Config.of({'duration': 1.0})
    p = components.make_plant(c)
    x = p.x.copy()
    outs = []
    for eta in (1.0, 0.7, 0.0):
        out = np.empty(plant.N_STATE)
        p.p[plant.THRUST_FACTOR] = eta
        plant.rates(x, p.p, 0.0, 0.2, out)
        outs.append(out[0])
    assert outs[1] - outs[2] == pytest.approx(0.7 * (outs[0] - outs[2]), rel=1e-9)


def test_scheduled_faults_act_from_their_onset_stamp() -> None:
    rec = simulate({'duration': 2.0, 'fault_elevator_stuck': True, 'fault_elevator_stuck_onset': 0.5,
                    'fault_thrust_effectiveness': 0.7, 'fault_thrust_onset': 1.0})
    de = rec[signals.TOPIC_STATE]['delta_e']
    assert de[50] != de[49]  # moving until the onset stamp t_50 = 0.5 s
    assert np.all(de[50:] == de[50])  # stuck from period 50 on
    schedule = environment.schedule(Config.of({'fault_thrust_effectiveness': 0.7, 'fault_thrust_onset': 1.0}))
    assert schedule[environment.F_THRUST] == 0.7 and schedule[environment.F_THRUST_ONSET] == 100


def test_healthy_and_still_air_leave_every_bit() -> None:
    """Explicit healthy values (factor 1, onset late) fly the default's bits."""
    base = simulate({'duration': 3.0})
    same = simulate({'duration': 3.0, 'fault_elevator_effectiveness': 1.0, 'fault_elevator_effectiveness_onset': 1.0,
                     'density_factor': 1.0, 'gust_amplitude': 0.0})
    for topic in base.topics:
        assert np.array_equal(base[topic].values, same[topic].values)
