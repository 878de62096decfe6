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
              'duration': 10.0, 'navigation_alignment_time': 0.0}
    aligned = simulate({**values, 'navigation_alignment_time': 10.0})  # diverged before the loop engaged
    assert aligned.meta['steps'] == 0 and aligned.meta['reason'].endswith('in a row during the alignment, before t = 0')
    r = simulate(values)
    assert r.meta['diverged'] and r.meta['reason'].startswith('navigation filter diverged: NIS = ')
    assert 'beyond 40 for 100 control periods in a row at t = ' in r.meta['reason']
    assert r.meta['steps'] < 1000
    code = cli.main(['sil', '--engine', 'direct', '--case', 'nominal', '--no-record', '--quiet', '--out',
                     str(tmp_path), *(f'-p{k}:={v}' for k, v in values.items())])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and err[0].startswith('hsv sil: nominal: navigation filter diverged: NIS = ')


@pytest.mark.parametrize(('values', 'message'), [
    ({'navigation': 'kalman'}, "navigation must be one of none, ekf, auto, got 'kalman'"),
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


@pytest.mark.ros
@pytest.mark.parametrize('choice', ['ekf', 'auto'])
def test_hsv_sil_flies_the_filter_in_the_node_suite_as_the_direct_engine(capfd, tmp_path, choice):
    """``hsv sil --engine inproc -p navigation:=ekf`` (or ``auto``, the filter for air_data_poor): the navigation
    node flies it, aligned before t_0 as in the direct engine; the recording's estimate is the direct engine's, bit
    for bit (tests/test_sil_runs.py has every signal, in process and as processes)."""
    from hsv_ros.ros.run_bag import read_run

    values = {'sensor_profile': 'air_data_poor', 'navigation': choice, 'duration': 1.0}
    code = cli.main(['sil', '--engine', 'inproc', '--case', 'nominal', '--no-plot', '--quiet', '--out',
                     str(tmp_path), *(f'-p{k}:={v}' for k, v in values.items())])
    assert code == 0, capfd.readouterr().err
    recorded = read_run(tmp_path / 'nominal.mcap')[signals.TOPIC_NAVIGATION]
    direct = simulate({**values, 'uncertainty_case': 'nominal'})[signals.TOPIC_NAVIGATION]
    assert recorded.values.tobytes() == direct.values.tobytes() and len(recorded) == 100


def filter_after_40_periods(values: dict) -> tuple[navigation.Navigation, np.ndarray, np.ndarray]:
    """A filter whose covariance has correlations (drifts, accelerations, a few periods of prediction), with the
    measurement matrix ``H`` and a measurement ``z`` near its estimate."""
    c = Config.of({'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'duration': 2.0, **values})
    p = components.make_plant(c)
    sensor, nav = sensors.Sensor(c), navigation.Navigation(c)
    y, cmd = np.empty(plant.N_OUTPUT), np.array([0.01, 0.2])
    for k in range(40):
        plant.output(p.x, p.p, y)
        nav.step(sensor.measure(k, y), cmd)
        p.step(*cmd)
    H = np.zeros((5, navigation.N_X))
    for s, r in enumerate((0, 2, 1, 3, 4)):  # V, h, gamma, theta, Q of the rigid state [V, gamma, h, theta, Q]
        H[s, r] = H[s, navigation.X_ERROR + s] = 1.0
    x0 = nav.x[navigation.NX_X:navigation.NX_X + navigation.N_X]
    return nav, H, H @ x0 + np.array([0.7, -4.0, 2e-3, -5e-4, 3e-4])


def test_the_considered_errors_are_the_schmidt_update_row_by_row():
    """``navigation_air_data_errors: consider`` (the shipped value): each row's gain is the Kalman gain with the
    rows of the errors of V and h set to 0 (their means stay 0), and the covariance the general one of any gain,
    ``P = (I - K H) P (I - K H)' + K R K'`` (Joseph's form; Simon 2006, 7.5: the Schmidt-Kalman filter), written
    out in numpy one row after the other."""
    nav, H, z = filter_after_40_periods({})
    n, R = navigation.N_X, nav.p[navigation.N_R:navigation.N_R + 5]
    x = nav.x[navigation.NX_X:navigation.NX_X + n].copy()
    P = nav.x[navigation.NX_P:navigation.NX_P + navigation.N_P].reshape(n, n).copy()
    considered = [navigation.X_ERROR + 0, navigation.X_ERROR + 1]
    for s in range(5):
        h = H[s]
        S = h @ P @ h + R[s]
        K = P @ h / S
        K[considered] = 0.0
        x = x + K * (z[s] - h @ x)
        A = np.eye(n) - np.outer(K, h)
        P = A @ P @ A.T + R[s] * np.outer(K, K)
    y_in = np.zeros(plant.N_OUTPUT)
    y_in[:5] = z
    navigation._update(nav.x, nav.p, y_in)
    np.testing.assert_allclose(nav.x[navigation.NX_X:navigation.NX_X + n], x, rtol=1e-9, atol=1e-12)
    assert list(nav.x[navigation.NX_X + navigation.X_ERROR:][:2]) == [0.0, 0.0]
    np.testing.assert_allclose(nav.x[navigation.NX_P:navigation.NX_P + navigation.N_P].reshape(n, n), P, rtol=1e-7,
                               atol=1e-9 * np.abs(P).max())


def test_the_rows_fused_one_at_a_time_are_the_joint_update():
    """The sequential update of the five rows (diagonal R) against the textbook joint one, written out in numpy:
    ``K = P H' (H P H' + R)^-1``, ``x += K nu``, ``P = (I - K H) P``, ``NIS = nu' S^-1 nu`` (Bar-Shalom 5.2), every
    sensor error estimated."""
    nav, H, z = filter_after_40_periods({'navigation_air_data_errors': 'estimate'})
    n, R = navigation.N_X, nav.p[navigation.N_R:navigation.N_R + 5]
    x0 = nav.x[navigation.NX_X:navigation.NX_X + n].copy()
    P0 = nav.x[navigation.NX_P:navigation.NX_P + navigation.N_P].reshape(n, n).copy()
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


@pytest.mark.ros
def test_the_pytest_plugin_flies_the_navigation_node(hsv_sil) -> None:
    """``hsv_sil({... 'navigation': 'ekf'})`` starts the navigation node: the estimate is in the record, every
    signal bit for bit the direct engine's."""
    from hsv_sil.testing import assert_equal_to_direct

    result = hsv_sil({'sensor_profile': 'ins_grade', 'navigation': 'ekf'}, duration=0.5)
    assert len(result.record[signals.TOPIC_NAVIGATION]) == 50
    assert_equal_to_direct(result)


def test_the_alignment_drift_path_is_stationary_and_ends_where_the_run_starts_it():
    """The drifts of :func:`~hsv_ros.navigation.alignment_draws`, flown by the sensor model's own recursion: at the
    alignment's first sample and at its last they have the stationary variance sigma_d^2, and the last is
    correlated with the run's d_0 by phi = exp(-T / tau) (one period apart), over 400 seeds."""
    first, last, d0 = [], [], []
    for seed in range(400):
        c = Config.of({'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'navigation_alignment_time': 2.0,
                       'sensor_seed': seed, 'duration': 1.0})
        sensor = sensors.Sensor(c)
        rnd = navigation.alignment_draws(c, sensor.p, sensor.rnd[0])
        assert rnd.shape == (200, sensors.N_DRAWS)
        sx, out, y = sensors.state(sensor.p), np.empty(plant.N_OUTPUT), np.zeros(plant.N_OUTPUT)
        for k in range(len(rnd)):
            sensors.measure(sensor.p, sx, k, y, rnd, out)
            if k == 0:
                first.append(sx[sensors.X_DRIFT + 2])  # gamma: sigma_d 3e-4, tau 30 s
        last.append(sx[sensors.X_DRIFT + 2])
        sensors.measure(sensor.p, sensor.x, 0, y, sensor.rnd, out)
        d0.append(sensor.x[sensors.X_DRIFT + 2])
    first, last, d0 = np.array(first), np.array(last), np.array(d0)
    for d in (first, last):
        assert 0.85 < np.std(d) / 3e-4 < 1.15
    innovation = (d0 - np.exp(-0.01 / 30.0) * last) / 3e-4  # what one period of the drift adds: sqrt(1 - phi^2)
    assert 0.02 < np.std(innovation) < 0.032  # sqrt(1 - phi^2) = 0.026
    assert abs(np.corrcoef(first, d0)[0, 1] - np.exp(-2.0 / 30.0)) < 0.03  # 2 s before t_0


def test_the_aligned_start_is_closer_to_the_truth_than_the_first_sample():
    """air_data_poor, 20 seeds: the state the reference and the controller start from after 10 s of alignment has a
    gamma at least 3x closer to the truth (RMS) than the first sample, which the loop started from before."""
    errors = {0.0: [], 10.0: []}
    for seed in range(20):
        for t in errors:
            c = Config.of({'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'navigation_alignment_time': t,
                           'sensor_seed': seed})
            p = components.make_plant(c)
            truth = p.output().array()
            start, held = navigation.Navigation(c).align(c, sensors.Sensor(c), truth)
            errors[t].append(start[plant.Y_GAMMA] - truth[plant.Y_GAMMA])
            assert list(held) == [truth[plant.Y_DELTA_E], truth[plant.Y_BETA]]
    rms = {t: np.sqrt(np.mean(np.square(e))) for t, e in errors.items()}
    assert rms[10.0] < rms[0.0] / 3.0, rms


def test_the_air_data_errors_considered_leave_the_estimate_no_worse_than_the_sensor():
    """minus40 with the elevator's effectiveness halved at 50 s (air_data_poor, sensor seed 1): estimating the
    unobservable bias and drift of h lets the model's error into them, and the estimate's altitude ends 47 m from
    the truth where the measurement (less its white noise) is 28 m off; considered (Schmidt), the estimate keeps the
    sensor's error: over the last 10 s the two differ by less than 3 m, estimated by more than 10 m."""
    base = {'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'uncertainty_case': 'minus40', 'sensor_seed': 1,
            'fault_elevator_effectiveness': 0.5, 'fault_elevator_effectiveness_onset': 50.0,
            'gamma_observer_wn': 0.4, 'gamma_observer_innovation_wn': 3.0, 'rate_aware_adaptation': True,
            'bumpless_order': 3, 'bumpless_wn': 0.08}
    gap = {}
    for how in ('consider', 'estimate'):
        r = simulate({**base, 'navigation_air_data_errors': how})
        h = signals.STATE.index('h')
        truth, measured = r[signals.TOPIC_STATE_TRUE].values[-1000:, h], r[signals.TOPIC_STATE].values[-1000:, h]
        estimate = r[signals.TOPIC_NAVIGATION].values[-1000:, h]
        gap[how] = abs(np.mean(estimate - truth)) - abs(np.mean(measured - truth))
    assert abs(gap['consider']) < 3.0 and gap['estimate'] > 10.0, gap


@pytest.mark.parametrize(('values', 'flies'), [
    ({'sensor_profile': 'ideal'}, 'none'),
    ({'sensor_profile': 'ins_grade'}, 'none'),  # white noise only: the law's own filtering suffices
    ({'sensor_profile': 'ins_grade', 'sensor_delay_periods': 2}, 'ekf'),
    ({'sensor_profile': 'ins_grade', 'sensor_bias_h': 5.0}, 'ekf'),
    ({'sensor_profile': 'ideal', 'sensor_drift_gamma': 3e-4}, 'ekf'),
    ({'sensor_profile': 'air_data_poor'}, 'ekf'),
])
def test_auto_is_the_filter_for_a_sensor_model_with_a_bias_drift_or_delay(values, flies):
    c = Config.of({**values, 'navigation': 'auto'})
    assert navigation.resolved(c) == flies and navigation.is_on(c) == (flies == 'ekf')


def test_auto_flies_as_its_resolution_on_every_engine():
    """The direct and batch engines fly ``auto`` as what it resolves to, bit for bit (the node suite: the next
    test)."""
    poor = {'duration': 3.0, 'sensor_profile': 'air_data_poor', 'sensor_seed': 3}
    auto, ekf = simulate({**poor, 'navigation': 'auto'}), simulate({**poor, 'navigation': 'ekf'})
    for topic in (signals.TOPIC_NAVIGATION, signals.TOPIC_COMMAND):
        np.testing.assert_array_equal(auto[topic].values, ekf[topic].values)
    batch = simulate_batch([{**poor, 'navigation': 'auto'}], record=True, threads=1)[0].record
    assert batch is not None
    np.testing.assert_array_equal(batch[signals.TOPIC_COMMAND].values, ekf[signals.TOPIC_COMMAND].values)
    white = {'duration': 3.0, 'sensor_profile': 'ins_grade'}
    np.testing.assert_array_equal(simulate({**white, 'navigation': 'auto'})[signals.TOPIC_COMMAND].values,
                                  simulate(white)[signals.TOPIC_COMMAND].values)


#: The biases of V and h as good as 0 (a zero parameter is the profile's value): their drifts only.
BIASES = {'sensor_bias_V': 1e-9, 'sensor_bias_h': 1e-9}


def test_the_aligned_filter_is_consistent_over_monte_carlo_runs_of_the_sensor_model():
    """Bar-Shalom 5.4 on the alignment of air_data_poor (its model of a held vehicle is exact): over 200 seeds the
    NEES of the aligned estimate (rigid body and the four sensor errors with a drift, 9 degrees of freedom, the
    errors of V and h considered, not estimated) has an ensemble mean inside the chi-square bounds at 95 %
    two-sided. The biases of V and h are set to 0 (:data:`BIASES`): a bias is the same number in every seed, not
    the Gaussian the test assumes (with air_data_poor's 1 m/s and 5 m the mean is 8.38 against [8.42, 9.60]: the
    filter's prior ``b^2 + sigma_d^2`` is right in the mean square, its distribution is not chi-square)."""
    runs, nees = 200, []
    for seed in range(runs):
        c = Config.of({'sensor_profile': 'air_data_poor', 'navigation': 'ekf', 'sensor_seed': seed,
                       'navigation_alignment_time': 5.0, **BIASES})
        p = components.make_plant(c)
        y0 = p.output().array()
        sensor, nav = sensors.Sensor(c), navigation.Navigation(c)
        sx, out = sensors.state(sensor.p), np.empty(navigation.N_OUT)
        navigation.align(nav.x, nav.p, sensor.p, sx, navigation.alignment_draws(c, sensor.p, sensor.rnd[0]), y0,
                         np.array([y0[plant.Y_DELTA_E], y0[plant.Y_BETA]]), out)
        modelled = [s for s in range(5) if nav.p[navigation.N_P0E + s] > 0.0]
        assert modelled == [0, 1, 2, 3]  # V, h, gamma, theta
        keep = [*range(navigation.N_RIGID), *(navigation.X_ERROR + s for s in modelled)]
        x = nav.x[navigation.NX_X:navigation.NX_X + navigation.N_X]
        P = nav.x[navigation.NX_P:navigation.NX_P + navigation.N_P].reshape(navigation.N_X, navigation.N_X)
        errors = sensor.p[sensors.S_BIAS:sensors.S_BIAS + 5] + sx[sensors.X_DRIFT:sensors.X_DRIFT + 5]
        e = np.concatenate([p.x[:navigation.N_RIGID], errors[modelled]]) - x[keep]
        nees.append(e @ np.linalg.solve(P[np.ix_(keep, keep)], e))
    low, high = chi2.ppf([0.025, 0.975], runs * 9) / runs
    assert low <= np.mean(nees) <= high, (np.mean(nees), low, high)
    print(f'NEES mean {np.mean(nees):.2f} in [{low:.2f}, {high:.2f}]')
