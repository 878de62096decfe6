"""The CE baseline and the oracle (hsv_ros/control/backstepping.py, ce.py, oracle.py): the update law against
a closed form, the projection's box, the oracle's truth and who may know it, the adaptation gain factor."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from hsv_ros import components, signals
from hsv_ros.actuators import ActuatorLimits
from hsv_ros.configuration import Config
from hsv_ros.control import backstepping
from hsv_ros.control.backstepping import N_ESTIMATES, SIGN_KNOWN, estimate_box, gradient, remove_windup, true_estimates
from hsv_ros.control.ce import CEController
from hsv_ros.control.controller import IIController
from hsv_ros.control.oracle import twin
from hsv_ros.control.projection import project_step
from hsv_ros.control.truth import true_parameters
from hsv_ros.parameters import CONTROLLER, ConfigError
from hsv_ros.scenarios import PAPER_CASES
from hsv_ros.simulation import simulate
from hsv_ros.uncertainty import get_case
from hsv_ros.vehicle import S, dynamic_pressure

ESTIMATES = tuple(CEController.INTERNALS[backstepping.I_ESTIMATES:]) + ('C_La_hat',)


def _single_loop(k: float, b: float, phi: float, P: float, gain: float, dt: float, T: float,
                 box: tuple[float, float] = (-math.inf, math.inf)) -> tuple[np.ndarray, np.ndarray]:
    """``e' = -k e + b (u + phi P)``, ``u = -phi P_hat``, flown with the CE update of the step
    (:func:`gradient`, then a projected Euler step); the plant advanced exactly with ``u`` held."""
    e, P_hat = np.array([1.0]), np.zeros(1)
    tau = np.empty(1)
    low, high = np.array([box[0]]), np.array([box[1]])
    a = math.exp(-k * dt)
    out = []
    for _ in range(round(T / dt)):
        out.append((e[0], P_hat[0]))
        drive = b * phi * (P - P_hat[0])  # b (u + phi P), constant over the period
        gradient(tau, gain, np.ones(1), np.array([phi]), e[0])
        project_step(P_hat, tau, dt, low, high)
        e[0] = a * e[0] + (1.0 - a) / k * drive
    values = np.array(out)
    return values[:, 0], values[:, 1]


def test_the_update_law_follows_the_closed_form_of_a_single_loop():
    """``x = [e, P_hat - P]``: ``x' = [[-k, -b phi], [Gamma phi, 0]] x``, solved by the matrix exponential;
    the discrete law (ZOH control, Euler update) converges to it as ``dt`` shrinks, at first order."""
    k, b, phi, P, gain, T = 0.5, 2.0, 1.5, 3.0, 0.8, 10.0
    A = np.array([[-k, -b * phi], [gain * phi, 0.0]])
    worst = []
    for dt in (1e-2, 1e-3):
        e, P_hat = _single_loop(k, b, phi, P, gain, dt, T)
        every = round(0.1 / dt)
        t = np.arange(len(e))[::every] * dt
        exact = np.array([expm(A * ti) @ np.array([1.0, -P]) for ti in t])
        worst.append(max(np.max(np.abs(e[::every] - exact[:, 0])),
                         np.max(np.abs(P_hat[::every] - P - exact[:, 1]))))
    assert worst[1] < 0.015  # of an initial error of 1 and an estimate error of 3
    assert 8 < worst[0] / worst[1] < 12  # first order in dt
    # W = e^2 / 2 + b (P_hat - P)^2 / (2 Gamma): W' = -k e^2 <= 0, up to the Euler step's O(dt^2) per step
    e, P_hat = _single_loop(k, b, phi, P, gain, 1e-3, T)
    W = e**2 / 2 + b * (P_hat - P)**2 / (2 * gain)
    assert np.max(np.diff(W)) < 1e-5 * W[0] and W[-1] < 0.01 * W[0]


def test_projection_stops_the_estimate_at_the_face_of_its_box():
    _, P_hat = _single_loop(0.5, 2.0, 1.5, 3.0, 0.8, 1e-3, 10.0, box=(0.0, 2.0))
    assert P_hat.min() >= 0.0 and P_hat.max() == 2.0  # the truth (3) lies outside: the estimate waits at 2


def test_projection_keeps_any_update_inside_the_box():
    rng = np.random.default_rng(0)
    low, high = estimate_box(ActuatorLimits())
    theta = np.zeros(N_ESTIMATES)
    for _ in range(2000):
        project_step(theta, rng.normal(scale=1e3, size=N_ESTIMATES) * (high - low), 0.01, low, high)
        assert np.all(theta >= low) and np.all(theta <= high)


def test_the_box_holds_zero_every_case_and_the_known_signs():
    low, high = estimate_box(ActuatorLimits())
    assert np.all(low <= 0.0) and np.all(high >= 0.0)
    assert np.all(low[list(SIGN_KNOWN)] == 0.0)
    for case in (*PAPER_CASES, 'thrust_low', 'lift_low_drag_high', *(f'random{i}' for i in range(50))):
        truth = true_estimates(get_case(case).apply())
        assert np.all(truth >= low) and np.all(truth <= high), case


def test_saturation_aware_adaptation_removes_only_the_push_into_the_limit():
    phi = np.array([1.0, 2.0])
    tau = np.array([-1.0, -1.0])  # -phi^T tau = 3 > 0: pushes u up
    remove_windup(tau, phi, +1)
    assert abs(phi @ tau) < 1e-15
    tau = np.array([-1.0, -1.0])
    remove_windup(tau, phi, -1)  # at the lower limit, pushing up is allowed
    assert np.array_equal(tau, [-1.0, -1.0])


@pytest.mark.parametrize('case', ['nominal', 'minus40', 'moment_low_lift_high'])
def test_every_estimate_of_a_ce_flight_stays_in_its_box(case):
    record = simulate({'controller': 'ce', 'uncertainty_case': case, 'duration': 60.0})
    assert not record.meta['diverged']
    low, high = estimate_box(ActuatorLimits())
    internals = record[signals.TOPIC_INTERNALS]
    for i, name in enumerate(ESTIMATES):
        x = internals[name]
        assert x[0] == 0.0, name  # estimates start at zero
        assert low[i] <= x.min() and x.max() <= high[i], name


def test_the_ce_update_is_the_gradient_law_step_by_step():
    """One step from a state off the reference: ``P_hat(t1) = P_hat(t0) + T Gamma W Phi e`` in each loop."""
    config = Config.of({'controller': 'ce', 'saturation_aware_adaptation': False, 'normalised_adaptation': False})
    ctrl = CEController.from_config(config)
    y = np.array([4600.0, 33528.0, -0.001, 0.03, 0.002, 0.031, -0.007, 0.18, 0.0])
    ref = np.array([4590.3, 0.5, 33528.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    cmd, internals = np.zeros(2), np.zeros(len(ctrl.INTERNALS))
    CEController.STEP(ctrl.x, ctrl.p, y, ref, cmd, internals)
    w = (estimate_box(ActuatorLimits())[1] - estimate_box(ActuatorLimits())[0])**2
    phi_V = np.empty(5)
    c = ctrl.p[backstepping.P_CONSTANTS:backstepping.P_COMMAND_FILTER]
    backstepping.velocity_regressor(y, ref, config.k_V, dynamic_pressure(y[0], y[1], c) * c[S], c, phi_V)
    expected = config.control_period * config.Gamma_V * w[:5] * phi_V * (y[0] - ref[0])
    assert np.allclose(ctrl.x[:5], expected, rtol=1e-12, atol=0)
    assert internals[CEController.INTERNALS.index('gamma_err_bar')] == y[2] - ref[4]  # xi = 0 at t_0
    phi_gamma = np.empty(1)
    backstepping.fpa_regressor(y, ref, config.k_gamma, ctrl.p[backstepping.P_CONSTANTS:backstepping.P_COMMAND_FILTER],
                               phi_gamma)
    expected_gamma = config.control_period * config.Gamma_gamma * w[5] * phi_gamma[0] * (y[2] - ref[4])
    assert ctrl.x[5] == pytest.approx(expected_gamma, rel=1e-12) and expected_gamma > 0.0


def test_the_oracle_flies_the_truth_of_the_case_and_adapts_nothing():
    record = simulate({'controller': 'oracle', 'uncertainty_case': 'minus40', 'duration': 5.0})
    truth = true_parameters(get_case('minus40').apply())
    internals = record[signals.TOPIC_INTERNALS]
    for vector, values in truth.items():
        for i, v in enumerate(values):
            assert np.all(internals[f'{vector}_{i}'] == v)
    assert np.all(internals['C_La_hat'] == get_case('minus40').apply().C_La)


def test_only_the_oracle_reads_the_case():
    """The uncertainty case reaches the controllers through ``oracle_case``: ii and ce fly the same bits
    whatever it says; the oracle follows it."""
    for name in ('ii', 'ce'):
        a = simulate({'controller': name, 'duration': 2.0})
        b = simulate({'controller': name, 'duration': 2.0, 'oracle_case': 'minus40'})
        assert a[signals.TOPIC_COMMAND].values.tobytes() == b[signals.TOPIC_COMMAND].values.tobytes()
    a = simulate({'controller': 'oracle', 'duration': 2.0})
    b = simulate({'controller': 'oracle', 'duration': 2.0, 'oracle_case': 'minus40'})
    assert a[signals.TOPIC_COMMAND].values.tobytes() != b[signals.TOPIC_COMMAND].values.tobytes()


def test_the_controller_node_is_handed_the_plants_case():
    c = Config.of({'uncertainty_case': 'plus40'})
    assert c.oracle_case == '' and c.section(CONTROLLER)['oracle_case'] == 'plus40'
    assert Config.of({'uncertainty_case': 'plus40', 'oracle_case': 'nominal'}).section(CONTROLLER)['oracle_case'] \
        == 'nominal'
    with pytest.raises(ConfigError, match='oracle_case'):
        Config.of({'oracle_case': 'minus41'})


def test_the_oracle_twin_ignores_what_the_oracle_does_not_read():
    base = Config.of({'uncertainty_case': 'random3', 'V_step': -50.0})
    own = {'ii': {'r_V': 2.0}, 'ce': {'Gamma_Q': 1.0}, 'oracle': {'Gamma_Q': 1.0}}  # each controller's own gains
    runs = [base.replace(controller=c, adaptation_gain_factor=f, lam=30.0, **own[c])
            for c in ('ii', 'ce', 'oracle') for f in (0.1, 10.0)]
    twins = {twin(r) for r in runs}
    assert len(twins) == 1
    t = twins.pop()
    assert t.controller == 'oracle' and t.oracle_case == 'random3' and t.V_step == -50.0
    a, b = simulate(t.replace(duration=3.0)), simulate(runs[-1].replace(duration=3.0))  # ignored values change nothing
    assert a[signals.TOPIC_STATE].values.tobytes() == b[signals.TOPIC_STATE].values.tobytes()


@pytest.mark.parametrize(('cls', 'gains'), [(IIController, ('r_V', 'r_gamma', 'r_Q')),
                                            (CEController, ('Gamma_V', 'Gamma_gamma', 'Gamma_Q', 'Gamma_C_La'))])
def test_the_adaptation_gain_factor_multiplies_every_adaptation_gain_and_nothing_else(cls, gains):
    name = 'ii' if cls is IIController else 'ce'
    one = components.make_controller(Config.of({'controller': name}))
    ten = components.make_controller(Config.of({'controller': name, 'adaptation_gain_factor': 10.0}))
    assert isinstance(one, cls) and isinstance(ten, cls)
    assert components.adaptation_gains(cls) == gains
    for g in gains:
        assert ten.gain(g) == 10.0 * one.gain(g)
    differ = np.nonzero(one.p != ten.p)[0]
    assert set(differ) == {cls.GAINS[g] for g in gains}
    # a gain changed at run time is scaled the same way
    assert components.scaled_gains(cls, Config.of({'adaptation_gain_factor': 10.0}), {gains[0]: 1.0, 'k_V': 1.0}) \
        == {gains[0]: 10.0, 'k_V': 1.0}
