"""The sensor model against its closed forms and statistics (white noise, bias, Gauss-Markov drift,
quantisation, delay, dropout), and the truth kept apart from the measurement."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hsv_ros import sensors, signals
from hsv_ros.configuration import Config
from hsv_ros.parameters import ConfigError
from hsv_ros.plant import Y_ALPHA, Y_GAMMA, Y_H, Y_Q, Y_THETA, Y_V
from hsv_ros.simulation import simulate

N = 100_000
Y = np.array([4590.3, 33528.0, 0.01, 0.04, 0.002, 0.03, -0.007, 0.18, 0.0])


def measured(values: dict, n: int = N) -> np.ndarray:
    """``n`` samples of the sensor model for the constant truth ``Y``."""
    c = Config.of({'duration': (n + 1) / 100.0, **values})
    s = sensors.Sensor(c)
    return np.array([s.measure(k, Y) for k in range(n)])


def autocorrelation(x: np.ndarray, lag: int) -> float:
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


def test_ideal_is_the_truth_bit_for_bit() -> None:
    c = Config()
    assert not sensors.is_on(sensors.parameters(c))
    rec = simulate({'duration': 1.0})
    assert signals.TOPIC_STATE_TRUE not in rec.topics


@pytest.mark.parametrize(('signal', 'index', 'sigma'), [('V', Y_V, 0.1), ('gamma', Y_GAMMA, 3e-4), ('Q', Y_Q, 1e-3)])
def test_white_noise_has_its_mean_variance_and_no_correlation(signal: str, index: int, sigma: float) -> None:
    e = measured({f'sensor_noise_{signal}': sigma})[:, index] - Y[index]
    assert abs(e.mean()) < 4 * sigma / math.sqrt(N)
    assert e.std() == pytest.approx(sigma, rel=0.015)  # the sample sigma's relative error is 1/sqrt(2N) = 0.2 %
    assert abs(autocorrelation(e, 1)) < 4 / math.sqrt(N)


def test_bias_is_constant_and_alpha_is_derived_from_theta_and_gamma() -> None:
    m = measured({'sensor_bias_theta': 1e-3, 'sensor_bias_h': -5.0, 'sensor_noise_gamma': 1e-4}, 1000)
    assert np.all(m[:, Y_THETA] == Y[Y_THETA] + 1e-3)
    assert np.all(m[:, Y_H] == Y[Y_H] - 5.0)
    assert np.array_equal(m[:, Y_ALPHA], m[:, Y_THETA] - m[:, Y_GAMMA])
    assert np.all(m[:, 6:] == Y[6:])  # the actuator outputs pass


def test_gauss_markov_drift_has_its_variance_and_correlation_time() -> None:
    """First-order Gauss-Markov, sigma 2 m, tau 1 s at 100 Hz over 1000 tau: stationary variance sigma^2,
    autocorrelation exp(-lag / tau) (Gelb Table 3.8-1)."""
    sigma, tau = 2.0, 1.0
    d = measured({'sensor_drift_h': sigma, 'sensor_drift_tau_h': tau})[:, Y_H] - Y[Y_H]
    assert abs(d.mean()) < 4 * sigma * math.sqrt(2 * tau / (N * 0.01))
    assert d.std() == pytest.approx(sigma, rel=0.1)
    phi = float(np.dot(d[:-1], d[1:]) / np.dot(d[:-1], d[:-1]))  # lag-1 correlation, the mean known to be 0
    # the estimate of phi = exp(-T / tau) has a standard error sqrt((1 - phi^2) / N): 4.5 % on tau; 3 of them
    assert -0.01 / math.log(phi) == pytest.approx(tau, rel=0.15)
    assert autocorrelation(d, 100) == pytest.approx(math.exp(-1.0), abs=0.06)
    assert autocorrelation(d, 200) == pytest.approx(math.exp(-2.0), abs=0.06)


def test_quantisation_gives_multiples_of_the_step() -> None:
    m = measured({'sensor_noise_V': 0.3, 'sensor_quant_V': 0.25}, 1000)[:, Y_V]
    assert np.allclose(m / 0.25, np.round(m / 0.25), rtol=0, atol=1e-9)
    assert np.all(np.abs(m - Y[Y_V]) < 0.3 * 6)


def test_delay_delivers_the_truth_of_d_periods_ago() -> None:
    rec = simulate({'duration': 2.0, 'sensor_delay_periods': 3})
    truth, seen = rec[signals.TOPIC_STATE_TRUE].values, rec[signals.TOPIC_STATE].values
    assert np.array_equal(seen[3:], truth[:-3])
    assert np.all(seen[:3] == truth[0])


def test_dropout_repeats_the_previous_sample_at_its_rate() -> None:
    m = measured({'sensor_noise_h': 1.0, 'sensor_dropout': 0.2}, 20_000)[:, Y_H]
    repeated = np.mean(m[1:] == m[:-1])
    assert repeated == pytest.approx(0.2, abs=4 * math.sqrt(0.2 * 0.8 / 20_000))


def test_profiles_and_overrides() -> None:
    per_signal, delay = sensors.errors(Config.of({'sensor_profile': 'ins_grade', 'sensor_noise_Q': 1e-3,
                                                  'sensor_noise_scale': 2.0}))
    assert [e.noise for e in per_signal] == [0.2, 2.0, 6e-4, 6e-4, 2e-3]
    assert min(e.noise for e in sensors.errors(Config.of({'sensor_profile': 'ins_grade'}))[0][2:]) >= 3e-4
    assert delay == 0 and sensors.errors(Config.of({'sensor_profile': 'air_data_poor'}))[1] == 2


def test_same_seed_same_numbers_other_seed_other_numbers() -> None:
    c = Config.of({'sensor_profile': 'ins_grade', 'duration': 1.0})
    assert np.array_equal(sensors.draws(c), sensors.draws(c))
    assert not np.array_equal(sensors.draws(c), sensors.draws(c.replace(sensor_seed=1)))


@pytest.mark.parametrize(('values', 'message'), [
    ({'sensor_noise_gamma': -1e-4}, 'sensor_noise_gamma must be >= 0.0'),
    ({'sensor_profile': 'perfect'}, 'sensor_profile must be one of ideal, ins_grade, air_data_poor'),
    ({'sensor_delay_periods': 100, 'duration': 1.0}, "sensor_delay_periods (100) must be < the run's 100"),
    ({'fault_elevator_jammed': True}, "unknown parameter 'fault_elevator_jammed'"),
])
def test_bad_sensor_and_fault_input_says_what(values: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace('(', r'\(').replace(')', r'\)')):
        Config.of(values)


def test_metrics_and_envelope_use_the_truth() -> None:
    """Noise so large on Q that the measurement leaves the envelope's 30 deg/s at once: the truth does not, so
    the run goes on; the metrics are those of the truth."""
    rec = simulate({'duration': 0.5, 'sensor_noise_Q': 1.0, 'paper_literal': True})
    seen, truth = rec[signals.TOPIC_STATE]['Q'], rec[signals.TOPIC_STATE_TRUE]['Q']
    assert np.max(np.abs(np.degrees(seen))) > 30.0
    from hsv_ros import metrics
    assert metrics.compute(rec)['max_abs_Q_deg_s'] == pytest.approx(math.degrees(np.max(np.abs(truth))))
    assert rec.meta['steps'] >= 1


def test_with_a_sensor_model_the_figures_draw_the_truth_and_what_was_measured(monkeypatch: pytest.MonkeyPatch,
                                                                              tmp_path) -> None:
    """Issue 22, item 2: Figs. 1 and 2 draw the truth, and under it what the controller saw, labelled measured;
    without a sensor model, no measured line."""
    import matplotlib.pyplot as plt

    from hsv_ros import plots

    drawn: list = []

    def keep(fig, path, dpi=plots.DPI):  # instead of writing the figure: keep it to read its lines
        drawn.append(fig)
        return path

    monkeypatch.setattr(plots, 'save_figure', keep)
    noisy, clean = simulate({'duration': 1.0, 'sensor_profile': 'ins_grade'}), simulate({'duration': 1.0})
    lines = {}
    for name, rec in (('noisy', noisy), ('clean', clean)):
        drawn.clear()
        plots.fig1({'nominal': rec}, tmp_path / 'fig1.png')
        plots.fig2({'nominal': rec}, tmp_path / 'fig2.png')
        lines[name] = {ln.get_label(): ln.get_ydata() for fig in drawn for a in fig.axes for ln in a.get_lines()}
        for fig in drawn:
            plt.close(fig)
    assert not any('measured' in label for label in lines['clean'])
    np.testing.assert_array_equal(lines['noisy']['V measured (nominal)'], noisy[signals.TOPIC_STATE]['V'])
    np.testing.assert_array_equal(lines['noisy']['Q measured'], np.degrees(noisy[signals.TOPIC_STATE]['Q']))
    np.testing.assert_array_equal(lines['noisy']['Q'], np.degrees(noisy[signals.TOPIC_STATE_TRUE]['Q']))
    assert not np.array_equal(lines['noisy']['Q'], lines['noisy']['Q measured'])
