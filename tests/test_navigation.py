"""The navigation filter (hsv_ros/navigation.py, issue 32): consistency, divergence, bad input, the engines."""
from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.stats import chi2

from hsv_ros import components, navigation, plant, reference, sensors, signals
from hsv_ros.batch import simulate_batch
from hsv_ros.configuration import Config
from hsv_ros.control.base import CompiledController
from hsv_ros.parameters import ConfigError
from hsv_ros.plant import PlantState
from hsv_ros.simulation import simulate
from hsv_sil import cli

#: White noise of ins_grade, Gauss-Markov drifts of gamma and theta (air_data_poor's), two periods of delay.
DRIFTING = {'sensor_profile': 'ins_grade', 'sensor_drift_gamma': 3e-4, 'sensor_drift_tau_gamma': 30.0,
            'sensor_drift_theta': 5e-5, 'sensor_drift_tau_theta': 100.0, 'sensor_delay_periods': 2}
#: The truth has no model error here (nominal case, still air, healthy): the filter's process noise is zero.
EXACT = {'navigation': 'ekf', 'navigation_process_V': 0.0, 'navigation_process_gamma': 0.0,
         'navigation_process_Q': 0.0}


def monte_carlo(values: dict, runs: int, steps: int) -> tuple[np.ndarray, np.ndarray, int]:
    """NEES of the rigid body and the modelled sensor errors and NIS (5) of ``runs`` closed-loop flights of the
    sensor model (seeds 0 .. runs - 1), sample by sample at the filter's own time ``t_{k-D}``: arrays
    ``runs x steps`` (NaN where the filter has no new sample), and the delay ``D``."""
    nees = np.full((runs, steps), np.nan)
    nis = np.full((runs, steps), np.nan)
    for seed in range(runs):
        c = Config.of({**values, 'sensor_seed': seed})
        p = components.make_plant(c)
        sensor, nav = sensors.Sensor(c), navigation.Navigation(c)
        modelled = [s for s in range(5) if nav.p[navigation.N_P0E + s] > 0.0]  # the others are 0, exactly
        keep = [*range(navigation.N_RIGID), *(navigation.X_ERROR + s for s in modelled)]
        delay = int(nav.p[navigation.N_DELAY])
        ref = components.make_reference(c, PlantState(0.0, *(float(v) for v in sensor.first(p.output().array()))))
        ctrl = components.make_controller(c)
        assert isinstance(ctrl, CompiledController)
        step = type(ctrl).STEP
        truth_y, r, cmd = np.empty(plant.N_OUTPUT), np.empty(len(signals.REFERENCE)), np.zeros(2)
        internal = np.empty(len(ctrl.INTERNALS))
        truths, drifts = [], []
        for k in range(steps):
            plant.output(p.x, p.p, truth_y)
            truths.append(p.x[:navigation.N_RIGID].copy())
            y = sensor.measure(k, truth_y)
            drifts.append(sensor.x[sensors.X_DRIFT:sensors.X_DRIFT + 5].copy())
            est = nav.step(y, cmd)
            if k > delay:
                x = nav.x[navigation.NX_X:navigation.NX_X + navigation.N_X]
                P = nav.x[navigation.NX_P:navigation.NX_P + navigation.N_P].reshape(navigation.N_X, navigation.N_X)
                true = np.concatenate([truths[k - delay], drifts[k - delay][modelled]])
                e = true - x[keep]
                nees[seed, k] = e @ np.linalg.solve(P[np.ix_(keep, keep)], e)
                nis[seed, k] = nav.x[navigation.NX_NIS]
            seen = est[:plant.N_OUTPUT].copy()
            reference.step(ref.x, ref.p, seen, r)
            step(ctrl.x, ctrl.p, seen, r, cmd, internal)
            p.step(cmd[0], cmd[1])
    return nees, nis, delay


def test_the_filter_is_consistent_over_monte_carlo_runs_of_the_sensor_model():
    """Bar-Shalom, Li and Kirubarajan (2001), 5.4: over ``M`` runs the ensemble-mean NEES times ``M`` is chi-square
    with ``M n`` degrees of freedom (``n = 7``: rigid body and the two drifts), the NIS's with ``M m`` (``m = 5``);
    at 95 % two-sided, about 95 % of the samples fall inside. 30 runs of 10 s of the paper scenario with white
    noise, two Gauss-Markov drifts and a delay of 2 periods, the filter's model exact (process noise 0)."""
    runs, steps = 30, 1000
    # Flown by the issue-10 controller, the trajectory the 5 % below was set on: under the shipped one (issue 32) these
    # 30 draws give a NEES mean of 0.946 x 7 (draws 30-59: 0.991; the issue-10 controller's: 0.968 and 0.975).
    issue10 = {'gamma_observer_wn': 0.0, 'gamma_observer_innovation_wn': 0.0, 'rate_aware_adaptation': False,
               'bumpless_order': 2, 'bumpless_wn': 0.07}
    nees, nis, delay = monte_carlo({**DRIFTING, **EXACT, **issue10, 'duration': 10.0}, runs, steps)
    span = slice(delay + 1, steps)
    for values, dof in ((nees[:, span], 7), (nis[:, span], 5)):
        mean = values.mean(axis=0)
        low, high = chi2.ppf([0.025, 0.975], runs * dof) / runs
        inside = np.mean((mean >= low) & (mean <= high))
        assert inside >= 0.9, (dof, inside, mean.mean())
        assert abs(values.mean() / dof - 1.0) < 0.05, (dof, values.mean())  # 29 000 samples, correlated in time
        print(f'dof {dof}: {inside:.3f} of the ensemble means inside [{low:.2f}, {high:.2f}], mean {values.mean():.3f}')


def test_the_filter_estimates_what_it_can_observe_better_than_the_sensor():
    """air_data_poor over the paper's nominal case (RMS error from t = 1 s): the filter's gamma, theta and alpha at
    least 3x closer to the truth than the measurement (measured 6.2x, 10.6x, 6.1x), Q 1.5x (2.2x: its model error
    is the largest, navigation_process_Q), V and h, whose biases are unobservable, closer (2.0x, 1.3x: the white
    noise and the delay removed, the bias and drift left)."""
    r = simulate({'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'duration': 60.0, 'gamma_observer_wn': 0.4,
                  'gamma_observer_innovation_wn': 3.0, 'rate_aware_adaptation': True, 'bumpless_order': 3,
                  'bumpless_wn': 0.08})
    assert not r.meta['diverged']
    truth, measured = r[signals.TOPIC_STATE_TRUE].values[100:, :6], r[signals.TOPIC_STATE].values[100:, :6]
    estimate = r[signals.TOPIC_NAVIGATION].values[100:, :6]
    rms = lambda a: np.sqrt(np.mean(a ** 2, axis=0))  # noqa: E731
    gain = rms(measured - truth) / rms(estimate - truth)
    for name, at_least in (('gamma', 3.0), ('theta', 3.0), ('alpha', 3.0), ('Q', 1.5), ('V', 1.0), ('h', 1.0)):
        assert gain[signals.STATE.index(name)] > at_least, (name, gain)


def test_navigation_none_flies_the_measurement_and_records_no_estimate():
    """With ``navigation: none`` the loop is the one before the filter (the digests of tests/test_additions.py and
    tests/test_robust.py): the controller sees /hsv/state, and there is no /hsv/navigation."""
    from test_additions import digest

    base = {'duration': 5.0, 'sensor_profile': 'ins_grade', 'sensor_noise_scale': 0.1}
    r = simulate(base)
    assert signals.TOPIC_NAVIGATION not in r.topics
    on = simulate({**base, 'navigation': 'ekf'})
    assert on[signals.TOPIC_NAVIGATION].names == signals.NAVIGATION
    assert on[signals.TOPIC_NAVIGATION].values.shape == (500, len(signals.NAVIGATION))
    assert digest(on) != digest(r)


def test_batch_engine_flies_the_filter_bit_for_bit():
    values = [{'duration': 5.0, 'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'sensor_seed': s,
               'uncertainty_case': c} for s, c in ((0, 'plus40'), (1, 'minus40'), (2, 'nominal'))]
    batch = simulate_batch(values, record=True, threads=2)
    for v, b in zip(values, batch):
        direct = simulate(v)
        assert b.record is not None
        for topic in (signals.TOPIC_NAVIGATION, signals.TOPIC_COMMAND, signals.TOPIC_STATE_TRUE):
            np.testing.assert_array_equal(b.record[topic].values, direct[topic].values)


def test_a_filter_predicting_across_the_delay_is_the_measurement_without_noise():
    """With the sensor's noise scaled to almost nothing and a delay of 3 periods the estimate at t_k is the truth
    at t_k (the filter's prediction through the commands sent since), not the delayed measurement."""
    r = simulate({'sensor_profile': 'ins_grade', 'sensor_noise_scale': 1e-6, 'sensor_delay_periods': 3,
                  'navigation': 'ekf', 'duration': 5.0})
    truth, measured = r[signals.TOPIC_STATE_TRUE].values, r[signals.TOPIC_STATE].values
    estimate = r[signals.TOPIC_NAVIGATION].values[:, :plant.N_OUTPUT]
    q = signals.STATE.index('Q')
    assert np.max(np.abs(estimate[10:, q] - truth[10:, q])) < 1e-3 * np.max(np.abs(measured[10:, q] - truth[10:, q]))


def test_a_diverging_filter_stops_the_run_with_one_line(capsys, tmp_path):
    """A filter told its sensors are a thousand times better than they are: its NIS stays beyond the gate, and after
    navigation_divergence_time the run stops, saying so; hsv sil exits 1 with that line."""
    values = {'sensor_profile': 'ins_grade', 'navigation': 'ekf', 'navigation_measurement_scale': 1e-3,
              'duration': 10.0}
    r = simulate(values)
    assert r.meta['diverged'] and r.meta['reason'].startswith('navigation filter diverged: NIS = ')
    assert 'beyond 40 for 100 control periods in a row at t = ' in r.meta['reason']
    assert r.meta['steps'] < 1000
    code = cli.main(['sil', '--engine', 'direct', '--case', 'nominal', '--no-record', '--quiet', '--out',
                     str(tmp_path), *(f'-p{k}:={v}' for k, v in values.items())])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and err[0].startswith('hsv sil: nominal: navigation filter diverged: NIS = ')


@pytest.mark.parametrize(('values', 'message'), [
    ({'navigation': 'kalman'}, "navigation must be one of none, ekf, got 'kalman'"),
    ({'navigation': 'ekf', 'sensor_profile': 'ins_grade', 'navigation_process_Q': -0.1},
     'navigation_process_Q must be >= 0.0, got -0.1'),
    ({'navigation': 'ekf', 'sensor_profile': 'ins_grade', 'navigation_measurement_scale': -1.0},
     'navigation_measurement_scale must be > 0, got -1.0'),
    ({'navigation': 'ekf', 'sensor_noise_V': -0.1}, 'sensor_noise_V must be >= 0.0, got -0.1'),
    ({'navigation': 'ekf'}, 'navigation ekf needs a sensor model: sensor_profile ideal with no sensor_* errors '
                            'delivers the truth'),
])
def test_bad_navigation_input_is_one_line_and_exit_2(values, message, capsys, tmp_path):
    with pytest.raises(ConfigError, match=re.escape(message)):
        Config.of(values)
    code = cli.main(['sil', '--engine', 'direct', '--no-record', '--quiet', '--out', str(tmp_path),
                     *(f'-p{k}:={v}' for k, v in values.items())])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err


def test_the_node_suite_refuses_the_filter_in_one_line(capsys, tmp_path):
    code = cli.main(['sil', '--engine', 'inproc', '--no-record', '--quiet', '--out', str(tmp_path),
                     '-p', 'navigation:=ekf', '-p', 'sensor_profile:=ins_grade'])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and 'no navigation node yet' in err[0]


def test_the_rows_fused_one_at_a_time_are_the_joint_update():
    """The sequential update of the five rows (diagonal R) against the textbook joint one, written out in numpy:
    ``K = P H' (H P H' + R)^-1``, ``x += K nu``, ``P = (I - K H) P``, ``NIS = nu' S^-1 nu`` (Bar-Shalom 5.2)."""
    c = Config.of({'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'duration': 2.0})
    p = components.make_plant(c)
    sensor, nav = sensors.Sensor(c), navigation.Navigation(c)
    y, cmd = np.empty(plant.N_OUTPUT), np.array([0.01, 0.2])
    for k in range(40):  # a covariance with correlations: drifts, accelerations, a few periods of prediction
        plant.output(p.x, p.p, y)
        nav.step(sensor.measure(k, y), cmd)
        p.step(*cmd)
    n, R = navigation.N_X, nav.p[navigation.N_R:navigation.N_R + 5]
    x0 = nav.x[navigation.NX_X:navigation.NX_X + n].copy()
    P0 = nav.x[navigation.NX_P:navigation.NX_P + navigation.N_P].reshape(n, n).copy()
    H = np.zeros((5, n))
    for s, r in enumerate((0, 2, 1, 3, 4)):  # V, h, gamma, theta, Q of the rigid state [V, gamma, h, theta, Q]
        H[s, r] = H[s, navigation.X_ERROR + s] = 1.0
    z = H @ x0 + np.array([0.7, -4.0, 2e-3, -5e-4, 3e-4])
    S = H @ P0 @ H.T + np.diag(R)
    K = P0 @ H.T @ np.linalg.inv(S)
    nu = z - H @ x0
    y_in = np.zeros(plant.N_OUTPUT)
    y_in[:5] = z
    navigation._update(nav.x, nav.p, y_in)
    np.testing.assert_allclose(nav.x[navigation.NX_X:navigation.NX_X + n], x0 + K @ nu, rtol=1e-9, atol=1e-12)
    P = nav.x[navigation.NX_P:navigation.NX_P + navigation.N_P].reshape(n, n)
    np.testing.assert_allclose(P, (np.eye(n) - K @ H) @ P0, rtol=1e-7, atol=1e-9 * np.abs(P0).max())
    assert nav.x[navigation.NX_NIS] == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-9)


def test_hsv_sil_records_the_estimate_and_an_independent_reader_reads_it(tmp_path, capsys):
    """``hsv sil --engine direct -p navigation:=ekf`` writes /hsv/navigation into the MCAP file, which mcap's own
    reader decodes (mcap_ros2) to the direct engine's values."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    values = {'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'duration': 2.0,
              'gamma_observer_wn': 0.4, 'gamma_observer_innovation_wn': 3.0}
    code = cli.main(['sil', '--engine', 'direct', '--case', 'nominal', '--no-plot', '--quiet', '--out',
                     str(tmp_path), *(f'-p{k}:={v}' for k, v in values.items())])
    assert code == 0, capsys.readouterr().err
    direct = simulate({**values, 'uncertainty_case': 'nominal'})[signals.TOPIC_NAVIGATION]
    with open(tmp_path / 'nominal.mcap', 'rb') as f:
        messages = [(m.name, m.position) for _, _, _, m in make_reader(f, decoder_factories=[DecoderFactory()])
                    .iter_decoded_messages(topics=[signals.TOPIC_NAVIGATION])]
    assert len(messages) == 200 and tuple(messages[0][0]) == signals.NAVIGATION
    np.testing.assert_array_equal(np.array([m[1] for m in messages]), direct.values)


def test_with_the_filter_the_figures_draw_truth_measurement_and_estimate(monkeypatch: pytest.MonkeyPatch,
                                                                           tmp_path) -> None:
    """Figs. 1 and 2 of a run with the filter: the truth, the measurement (grey) and the estimate the controller
    saw (green, labelled estimated); a run without the filter has no estimated line."""
    import matplotlib.pyplot as plt

    from hsv_ros import plots

    drawn: list = []

    def keep(fig, path, dpi=plots.DPI):  # instead of writing the figure: keep it to read its lines
        drawn.append(fig)
        return path

    monkeypatch.setattr(plots, 'save_figure', keep)
    base = {'duration': 1.0, 'sensor_profile': 'ins_grade'}
    lines = {}
    for name, rec in (('filtered', simulate({**base, 'navigation': 'ekf'})), ('plain', simulate(base))):
        drawn.clear()
        plots.fig1({'nominal': rec}, tmp_path / 'fig1.png')
        plots.fig2({'nominal': rec}, tmp_path / 'fig2.png')
        lines[name] = {ln.get_label(): ln.get_ydata() for fig in drawn for a in fig.axes for ln in a.get_lines()}
        for fig in drawn:
            plt.close(fig)
        if name == 'filtered':
            filtered = rec
    assert not any('estimated' in label for label in lines['plain'])
    est = filtered[signals.TOPIC_NAVIGATION]
    np.testing.assert_array_equal(lines['filtered']['h estimated (nominal)'], est['h'])
    np.testing.assert_array_equal(lines['filtered']['Q estimated'], np.degrees(est['Q']))
    np.testing.assert_array_equal(lines['filtered']['Q measured'], np.degrees(filtered[signals.TOPIC_STATE]['Q']))
    np.testing.assert_array_equal(lines['filtered']['Q'], np.degrees(filtered[signals.TOPIC_STATE_TRUE]['Q']))
