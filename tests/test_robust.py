"""Robust I&I adaptation (issue 22): dead zone, projection, sigma-modification, against closed forms."""
from collections.abc import Callable

import numpy as np
import pytest

from hsv_ros.configuration import Config
from hsv_ros.control import controller, layout, observers
from hsv_ros.control.ii_module import module_size, module_step
from hsv_ros.control.robust import dead_zone, robust_module_step
from hsv_ros.control.truth import SIZES, parameter_box
from hsv_ros.filters import first_order_lag
from hsv_ros.simulation import simulate

LAM, DT, K, R, C = 20.0, 0.01, 0.5, 3.0, 0.2
A, B = first_order_lag(LAM, DT)
PHI = np.array([0.7, -1.3])
WIDE = (np.full(2, -1e9), np.full(2, 1e9))


def module(e_f: float, phi_f: np.ndarray, P_hat: np.ndarray) -> np.ndarray:
    x = np.zeros(module_size(2))
    x[0], x[1:3], x[3:5] = e_f, phi_f, P_hat
    return x


def robust(x, e, width=0.0, box=WIDE, project=False, sigma=0.0, c=C):
    est = np.empty(2)
    u, u_f, _ = robust_module_step(x, K, R, LAM, A, B, DT, e, PHI, c, 0, est, width, box[0], box[1],
                                     project, sigma)
    return u, u_f, est


def test_dead_zone_is_the_continuous_dead_zone():
    assert [dead_zone(v, 0.5) for v in (-2.0, -0.5, 0.1, 0.5, 0.75)] == [-1.5, 0.0, 0.0, 0.0, 0.25]
    assert dead_zone(0.3, 0.0) == 0.3


def test_without_modifications_it_is_the_papers_module_step():
    phi_f, P_hat = np.array([0.03, -0.05]), np.array([0.4, 0.9])
    x0, x1 = module(0.02, phi_f, P_hat), module(0.02, phi_f, P_hat)
    est0 = np.empty(2)
    u0, uf0, _ = module_step(x0, K, R, LAM, A, B, DT, 0.3, PHI, C, 0, est0)
    u1, uf1, est1 = robust(x1, 0.3)
    assert u1 == pytest.approx(u0, rel=1e-13) and uf1 == pytest.approx(uf0, rel=1e-13)
    np.testing.assert_allclose(x1, x0, rtol=1e-13)
    np.testing.assert_array_equal(est1, est0)


def test_inside_the_dead_zone_the_estimate_is_frozen_and_u_has_no_error_term():
    """|e_f| <= w: D = 0, D' = 0: P_hat' = 0, delta = 0, u = -Phi^T P_hat (the noise path r |Phi_f|^2 e is gone)."""
    phi_f, P_hat = np.array([0.03, -0.05]), np.array([0.4, 0.9])
    x = module(0.02, phi_f, P_hat)
    u, _, est = robust(x, 5.0, width=0.05)
    np.testing.assert_array_equal(est, P_hat)
    np.testing.assert_array_equal(x[3:5], P_hat)
    assert u == pytest.approx(-PHI @ P_hat, rel=1e-14)
    assert x[0] == pytest.approx(A * 0.02 + B * 5.0, rel=1e-14)


def test_outside_the_dead_zone_the_update_is_the_closed_form():
    """e_f = 0.08, w = 0.05: D = 0.03, D' = 1: delta = r D Phi_f, P_hat' = r[(k e_f + c + lambda D) Phi_f - D Phi],
    u = -Phi^T theta - Phi_f^T theta' with theta' = r Phi_f (k e_f + c + e_f')."""
    e_f, e, w = 0.08, 0.4, 0.05
    phi_f, P_hat = np.array([0.03, -0.05]), np.array([0.4, 0.9])
    x = module(e_f, phi_f, P_hat)
    u, u_f, est = robust(x, e, width=w)
    D = e_f - w
    np.testing.assert_allclose(est, P_hat + R * D * phi_f, rtol=1e-14)
    P_hat_dot = R * ((K * e_f + C + LAM * D) * phi_f - D * PHI)
    np.testing.assert_allclose(x[3:5], P_hat + DT * P_hat_dot, rtol=1e-14)
    theta_dot = R * phi_f * (K * e_f + C + (-LAM * e_f + e))
    assert u == pytest.approx(-PHI @ est - phi_f @ theta_dot, rel=1e-13)
    assert u_f == pytest.approx(-phi_f @ est, rel=1e-14)


def test_dead_zone_keeps_eq18_outside_and_freezes_Z_inside():
    """Frozen regressor, plant e_f' = -b Phi_f^T Z - k e_f (c = 0): Z moves only along Phi_f
    (Z' = -r b D' Phi_f Phi_f^T Z), inside the band the estimate does not move, and the component along Phi_f
    ends where the band holds the error: |e_f| = |b Phi_f^T Z| / k <= w,
    i.e. |Z . Phi_f / |Phi_f|| <= k w / (b |Phi_f|)."""
    b_true, P = 1.7, np.array([0.5, -0.2])
    phi_f = PHI / LAM  # the filter's steady state for a constant Phi
    along, across = phi_f / np.linalg.norm(phi_f), np.array([1.3, 0.7]) / np.linalg.norm([1.3, 0.7])
    x = module(0.0, phi_f, np.zeros(2))
    w = 2e-3
    Z0 = -P
    inside_steps = 0
    for _ in range(30000):  # 300 s: (18)'s rate r b |Phi_f|^2 is 0.028 1/s here
        e_f = x[0]
        est = x[3:5] + R * dead_zone(e_f, w) * phi_f
        Z = est - P
        assert Z @ across == pytest.approx(Z0 @ across, abs=1e-12)
        e = (-b_true * phi_f @ Z - K * e_f) + LAM * e_f  # the error whose filter follows the plant
        before = est.copy()
        robust(x, e, width=w, c=0.0)
        if abs(e_f) <= w and abs(x[0]) <= w:
            inside_steps += 1
            np.testing.assert_array_equal(x[3:5] + R * dead_zone(x[0], w) * phi_f, before)
    assert inside_steps > 0
    bound = K * w / (b_true * np.linalg.norm(phi_f))
    assert abs(Z @ along) <= 1.05 * bound < 0.1 * abs(Z0 @ along)


def test_projection_keeps_the_estimate_in_the_box():
    box = (np.array([-0.1, -0.1]), np.array([0.3, 0.3]))
    x = module(0.0, np.zeros(2), np.zeros(2))
    worst = 0.0
    for i in range(3000):
        _, _, est = robust(x, 1.0 if i < 1500 else -1.0, box=box, project=True)
        worst = max(worst, float(np.max(est - box[1])), float(np.max(box[0] - est)))
    assert worst < 0.02  # on the faces up to one Euler step of the rate (no projection: far outside)
    x = module(0.0, np.zeros(2), np.zeros(2))
    for _ in range(1500):
        _, _, est = robust(x, 1.0, box=box, project=False)
    assert max(np.max(est - box[1]), np.max(box[0] - est)) > 0.3  # unprojected, the same drive leaves the box


def test_sigma_modification_is_leakage_toward_the_box_outside_it_only():
    box = (np.array([-0.1, -0.1]), np.array([0.3, 0.3]))
    phi_f = np.array([0.0, 0.0])
    P_hat = np.array([0.5, 0.2])  # first component outside, second inside
    x = module(0.0, phi_f, P_hat)
    robust(x, 0.0, box=box, sigma=2.0)
    np.testing.assert_allclose(x[3:5], [0.5 - DT * 2.0 * (0.5 - 0.3), 0.2], rtol=1e-14)


def test_box_layout_matches_the_parameter_vector():
    p = controller.IIController.from_config(Config.of({'estimate_projection': True})).p
    box, margin = parameter_box(), Config().estimate_box_margin
    low = np.concatenate([box[n][0] - margin * np.max(box[n][1] - box[n][0]) for n in SIZES])
    high = np.concatenate([box[n][1] + margin * np.max(box[n][1] - box[n][0]) for n in SIZES])
    np.testing.assert_array_equal(p[layout.P_BOX_LOW:layout.P_BOX_HIGH], low)
    np.testing.assert_array_equal(p[layout.P_BOX_HIGH:layout.P_BOX_HIGH + len(high)], high)
    offsets = (layout.BOX_V, layout.BOX_GAMMA, layout.BOX_Q)
    assert offsets == (0, SIZES['P_V'], SIZES['P_V'] + SIZES['P_gamma'])


def test_paper_literal_turns_robust_adaptation_off():
    values = {'dead_zone_gamma': 1e-5, 'alpha_c_filter_wn': 2.0, 'estimate_projection': True}
    on = controller.ControllerOptions.from_config(Config.of(values))
    off = controller.ControllerOptions.from_config(Config.of({**values, 'paper_literal': True}))
    assert on.robust and not off.robust
    p = controller.IIController.from_config(Config.of({**values, 'paper_literal': True})).p
    assert p[layout.P_ROBUST] == 0.0


def test_reference_filter_is_one_linear_filter_on_gamma_c_and_its_derivative():
    """F(gamma_c)' = F(gamma_c'): the filtered derivative the regressor uses is the derivative of the filtered
    command the error uses (central differences of the filter's own outputs, 1 kHz)."""
    from hsv_ros.control.controller import X_FPA_INPUT_F
    from hsv_ros.reference import R_GAMMA_C, R_GAMMA_C_DOT
    rec = simulate({**ISSUE10, 'duration': 3.0, 'control_rate_hz': 1000.0, 'fpa_reference_filter_wn': 2.0})
    ref = rec.topics['/hsv/reference']
    assert X_FPA_INPUT_F > 0 and not rec.meta['diverged']
    dt, wn = 1e-3, 2.0
    g_c, g_c_dot = ref.values[:, R_GAMMA_C], ref.values[:, R_GAMMA_C_DOT]
    f, f_dot = np.empty_like(g_c), np.empty_like(g_c)
    f[0], f_dot[0] = g_c[0], g_c_dot[0]
    a = np.exp(-wn * dt)
    for k in range(1, len(g_c)):
        f[k] = a * f[k - 1] + (1 - a) * g_c[k - 1]
        f_dot[k] = a * f_dot[k - 1] + (1 - a) * g_c_dot[k - 1]
    deriv = (f[2:] - f[:-2]) / (2 * dt)
    assert np.max(np.abs(deriv - f_dot[1:-1])) < 1e-3 * np.max(np.abs(f_dot)) + 1e-9


#: The issue-10 controller: the shipped defaults until issue 32 (item 1) shipped the setting for item 6 (the FPA
#: observer, its innovation filter and rate-aware adaptation off, the second-order engagement at 0.07 rad/s).
ISSUE10 = {'gamma_observer_wn': 0.0, 'gamma_observer_innovation_wn': 0.0, 'rate_aware_adaptation': False,
           'bumpless_order': 2, 'bumpless_wn': 0.07}
#: The FPA observer's setting of docs/design.md section 5 on the issue-10 controller (``gamma_observer_lift`` 0.7,
#: ``h_observer_gain`` 1: the defaults).
OBSERVER = {**ISSUE10, 'gamma_observer_wn': 0.4}


def test_paper_literal_and_robust_adaptation_off_turn_the_fpa_observer_off():
    on = controller.ControllerOptions.from_config(Config.of(OBSERVER))
    assert on.robust and on.gamma_observer_wn == 0.4 and on.h_observer_gain == 1.0
    for off_switch in ({'paper_literal': True}, {'robust_adaptation': False}):
        off = controller.ControllerOptions.from_config(Config.of({**OBSERVER, **off_switch}))
        assert not off.robust and off.gamma_observer_wn == 0.0 and off.h_observer_gain == 0.0
        p = controller.IIController.from_config(Config.of({**OBSERVER, **off_switch})).p
        assert p[layout.P_ROBUST] == 0.0 and p[layout.P_GAMMA_OBSERVER] == 0.0
        assert p[layout.P_H_OBSERVER] == 0.0


FROZEN_DT, FROZEN_LIFT, FROZEN_GAMMA = 1e-3, 0.8, 2e-3


def frozen_flight_error(options: dict, A_of: Callable[[float], np.ndarray],
                        seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """The FPA observer in frozen flight (V, h, theta and the measured gamma held; the observer's tests below):
    ``z = gamma_hat - gamma`` of the compiled step at 1 kHz and its closed form ``exp(A t)`` from ``z = 0``,
    ``beta = -b*`` (the other states 0), with ``A = A_of(a)``, ``a = qS C_La_hat / (mV)``, and
    ``b* = G(gamma) - a (theta - gamma)``, ``G(gamma) = (mu - V^2 r) cos(gamma) / (V r^2)``: the bias that holds
    gamma_hat on gamma."""
    from scipy.linalg import expm

    from hsv_ros.plant import Y_ALPHA, Y_BETA, Y_GAMMA, Y_H, Y_THETA, Y_V
    from hsv_ros.reference import R_GAMMA_C, R_H_C, R_V_C
    from hsv_ros.vehicle import MASS, MU, NOMINAL, R_E, S, VehicleConstants, dynamic_pressure
    ctl = controller.IIController.from_config(Config.of({**OBSERVER, 'control_rate_hz': 1.0 / FROZEN_DT,
                                                         'gamma_observer_lift': FROZEN_LIFT, **options}))
    V, h, gamma, theta = 4590.3, 33528.0, FROZEN_GAMMA, 0.05
    y = np.zeros(9)
    y[Y_V], y[Y_H], y[Y_GAMMA], y[Y_THETA], y[Y_ALPHA], y[Y_BETA] = V, h, gamma, theta, theta - gamma, 0.2
    ref = np.zeros(8)
    ref[R_V_C], ref[R_H_C], ref[R_GAMMA_C] = V, h, gamma
    c = VehicleConstants().array()
    a = dynamic_pressure(V, h, c) * c[S] / (c[MASS] * V) * FROZEN_LIFT * NOMINAL.C_La
    r = c[R_E] + h
    b_star = (c[MU] - V * V * r) * np.cos(gamma) / (V * r * r) - a * (theta - gamma)
    A = A_of(a)
    cmd, internals = np.zeros(2), np.zeros(len(controller.IIController.INTERNALS))
    z, exact = [], []
    state = np.zeros(len(A))
    state[1] = -b_star
    transition = expm(A * FROZEN_DT)
    for _ in range(round(seconds / FROZEN_DT)):
        controller.step(ctl.x, ctl.p, y, ref, cmd, internals)
        state = transition @ state
        z.append(ctl.x[controller.X_GAMMA_HAT] - gamma)
        exact.append(state[0])
    return np.array(z), np.array(exact)


def test_fpa_observer_is_the_closed_form_of_its_error_dynamics():
    """Frozen flight (:func:`frozen_flight_error`): z = gamma_hat - gamma and beta = b - b* obey
    z' = -(a + l1) z + beta, beta' = -l2 z (l1 = 2 w, l2 = w^2; G's slope ~1e-6 1/s left out) from z = 0,
    beta = -b*: exp(A t) against the compiled step at 1 kHz."""
    w = OBSERVER['gamma_observer_wn']
    # 20 s: ten time constants of the double pole at -w
    z, exact = frozen_flight_error({}, lambda a: np.array([[-(a + 2 * w), 1.0], [-w * w, 0.0]]), 20.0)
    assert np.max(np.abs(exact)) > 1e-5  # the transient is there to compare
    assert np.max(np.abs(z - exact)) < 2e-3 * np.max(np.abs(exact))  # explicit Euler at 1 kHz: O(w dt)
    assert abs(z[-1]) < 0.1 * np.max(np.abs(exact))  # and it settles: no steady error for a constant model error


def assert_inside_the_acceptance_bounds(rec) -> None:
    """Flew to the end, and |alpha| and |Q| on the truth stayed within issue 10's 10 deg and 10 deg/s."""
    assert not rec.meta['diverged']
    truth = rec.topics['/hsv/state_true']
    names = list(truth.names)
    assert np.degrees(np.max(np.abs(truth.values[:, names.index('alpha')]))) < 10.0
    assert np.degrees(np.max(np.abs(truth.values[:, names.index('Q')]))) < 10.0


def test_fpa_observer_flies_ins_grade_noise_where_the_issue10_law_leaves_the_envelope():
    """The issue-10 controller under ins_grade leaves the envelope within ~2 s (Q = 30 deg/s); with the observer the
    first 8 s fly inside the acceptance bounds on the truth (|alpha|, |Q| <= 10 deg, deg/s)."""
    base = {'duration': 8.0, 'sensor_profile': 'ins_grade', 'uncertainty_case': 'nominal'}
    assert simulate({**base, **ISSUE10}).meta['diverged']
    rec = simulate({**base, **OBSERVER})
    assert_inside_the_acceptance_bounds(rec)


def test_gamma_c_at_h_hat_is_eq3_at_the_observers_to_first_order():
    """The correction of docs/design.md section 5 against (3) itself: the reference node's gamma_c, gamma_c' from the
    measured h and V sin(gamma) (``reference.step``), moved by
    :func:`~hsv_ros.control.observers.reference_at_observers` to h_hat = h + dh and V sin(gamma_hat), equal (3)
    evaluated directly at h_hat and V sin(gamma_hat) with the reference's own h_c, h_c' and integral, to first order:
    the error falls as dh^2 (second order in k_h dh)."""
    from hsv_ros import components, reference
    from hsv_ros.plant import Y_GAMMA, Y_H, Y_V, PlantState
    config = Config.of({'gamma0': 0.004, 'theta0': 0.034, 'h_step': 1000.0})
    V, gamma, gamma_hat = 4590.3, 0.004, 0.0043
    k_h, k_i = config.k_h, config.k_i

    def measured_and_eq3(dh: float) -> tuple[np.ndarray, np.ndarray]:
        gen = components.make_reference(config, PlantState(0.0, V, 33528.0, gamma, gamma + 0.03, 0.0, 0.03, 0.0,
                                                           0.2, 0.0))
        y = np.zeros(9)
        y[Y_V], y[Y_H], y[Y_GAMMA] = V, 33528.0 + 120.0, gamma  # 120 m off h_c: (3) is away from its linear part
        integral = gen.x[reference.X_INTEGRAL]
        out = np.zeros(8)
        reference.step(gen.x, gen.p, y, out)
        h_c, h_c_dot = out[reference.R_H_C], out[reference.R_H_C_DOT]
        moved = observers.reference_at_observers(out[reference.R_GAMMA_C], out[reference.R_GAMMA_C_DOT], dh, V,
                                                  np.sin(gamma_hat), np.sin(gamma), k_h, k_i)
        s = k_h * (y[Y_H] + dh - h_c) + k_i * integral  # (3) at h_hat = h + dh and V sin(gamma_hat)
        exact = (-np.arctan(s), -(k_h * (V * np.sin(gamma_hat) - h_c_dot) + k_i * (y[Y_H] + dh - h_c)) / (1 + s * s))
        return np.array(moved), np.array(exact)

    errors = []
    for dh in (4.0, 2.0, 1.0):
        moved, exact = measured_and_eq3(dh)
        errors.append(np.abs(moved - exact))
        assert np.all(np.abs(moved - exact) <= [2 * (k_h * dh) ** 2, 2 * k_h * (k_h * dh) * 50.0])
    assert errors[0][0] > 0.0 and 3.5 < errors[0][0] / errors[1][0] < 4.5  # second order in dh
    assert 3.5 < errors[1][0] / errors[2][0] < 4.5
    zero, exact0 = measured_and_eq3(0.0)  # no observer error: the reference's own values, and (3)'s
    assert np.allclose(zero, exact0, rtol=0.0, atol=1e-6 * k_h * V * abs(gamma_hat - gamma) + 1e-15)


#: The observer, its innovation filter and rate-aware adaptation: the setting for item 6 but the reference's engagement.
ITEM6 = {**OBSERVER, 'gamma_observer_innovation_wn': 3.0, 'rate_aware_adaptation': True}


def test_paper_literal_and_robust_adaptation_off_turn_the_innovation_filter_and_rate_awareness_off():
    on = controller.ControllerOptions.from_config(Config.of(ITEM6))
    assert on.gamma_observer_innovation_wn == 3.0
    assert on.rate_threshold == pytest.approx(np.radians(50.0) * 0.05)  # rate limit x time constant
    p = controller.IIController.from_config(Config.of(ITEM6)).p
    assert p[layout.P_INNOVATION_FILTER] > 0.0 and p[layout.P_RATE_AWARE] == on.rate_threshold
    for off_switch in ({'paper_literal': True}, {'robust_adaptation': False}, {'saturation_aware_adaptation': False}):
        off = controller.ControllerOptions.from_config(Config.of({**ITEM6, **off_switch}))
        assert off.rate_threshold == 0.0
        p = controller.IIController.from_config(Config.of({**ITEM6, **off_switch})).p
        assert p[layout.P_RATE_AWARE] == 0.0
        if 'saturation_aware_adaptation' not in off_switch:
            assert off.gamma_observer_innovation_wn == 0.0 and p[layout.P_INNOVATION_FILTER] == -1.0
    without_observer = controller.ControllerOptions.from_config(
        Config.of({**ISSUE10, 'gamma_observer_innovation_wn': 3.0}))
    assert without_observer.gamma_observer_innovation_wn == 0.0  # only with the observer


def test_new_parameters_at_zero_are_the_observer_and_the_issue10_law_bit_for_bit():
    """gamma_observer_innovation_wn 0 and rate_aware_adaptation false fly every bit as before they existed: the
    digests (``tests/test_additions.py``'s ``digest``) of the issue-10 controller (then the shipped defaults) and of
    the FPA observer under ins_grade, both taken at a54d41a (main before them); and the shipped defaults, the setting
    for item 6 since issue 32, fly the digests taken when it became the default (noise-free and under ins_grade)."""
    from test_additions import digest
    base = {'duration': 20.0, 'uncertainty_case': 'minus40', 'gamma0': -0.01, 'theta0': -0.01}
    assert digest(simulate({**base, **ISSUE10})) == '479d570cd01a8aa3258cfc002a79674d8737f6b3a169d69c124ff122bfeeb665'
    assert digest(simulate({**base, **OBSERVER, 'sensor_profile': 'ins_grade'})) == (
        '25de1c63210e644c73af92fb2aa8d75ffcac29aa0d787955c5073095ee64a6d7')
    assert digest(simulate(base)) == '2d24650249e5478153fe6e6f4c46a1597f14de40cd741d2bbbbed8b38c0f9904'
    assert digest(simulate({**base, 'sensor_profile': 'ins_grade'})) == (
        '4e9c10c12eae5c22367ac9ccf848f1be6991ade4c64094a787ac280e8086567b')


def test_fpa_observer_with_innovation_filter_is_the_closed_form_of_its_error_dynamics():
    """As the observer's test, with the filtered innovation e_f' = w_f (-z - e_f) (z = gamma_hat - gamma) correcting:
    z' = -a z + beta + l1 e_f, beta' = l2 e_f (characteristic polynomial s^3 + (a + w_f) s^2 + w_f (a + l1) s + w_f l2,
    docs/design.md), from z = 0, beta = -b*, e_f = 0: exp(A t) against the compiled step at 1 kHz."""
    w, w_f = OBSERVER['gamma_observer_wn'], 3.0

    def A_of(a: float) -> np.ndarray:
        A = np.array([[-a, 1.0, 2 * w], [0.0, 0.0, w * w], [-w_f, 0.0, -w_f]])
        assert np.allclose(np.poly(A), [1.0, a + w_f, w_f * (a + 2 * w), w_f * w * w])
        assert np.all(np.linalg.eigvals(A).real < 0.0)
        return A
    z, exact = frozen_flight_error({'gamma_observer_innovation_wn': w_f}, A_of, 30.0)
    assert np.max(np.abs(exact)) > 1e-5
    assert np.max(np.abs(z - exact)) < 5e-3 * np.max(np.abs(exact))  # explicit Euler at 1 kHz: O(w_f dt)
    assert abs(z[-1]) < 0.1 * np.max(np.abs(exact))  # no steady error for a constant model error


def test_rate_side_is_the_elevators_rate_limit_under_the_last_command():
    limits = np.array([np.radians(20.0), 0.05, 1.5])
    threshold = np.radians(50.0) * 0.05  # |delta_e'| = |clip(cmd) - delta_e| / tau reaches 50 deg/s here
    d = np.radians
    assert controller.rate_side(d(1.0), d(1.0) + 1.01 * threshold, limits, threshold) == 1
    assert controller.rate_side(d(1.0), d(1.0) + 0.99 * threshold, limits, threshold) == 0
    assert controller.rate_side(d(1.0), d(1.0) - 1.01 * threshold, limits, threshold) == -1
    assert controller.rate_side(d(18.0), d(60.0), limits, threshold) == 0  # the command is clipped to 20 deg first
    assert controller.rate_side(d(17.0), d(60.0), limits, threshold) == 1
    assert controller.rate_side(d(-17.0), d(-60.0), limits, threshold) == -1


def test_rate_aware_adaptation_is_the_saturation_aware_rule_at_the_rate_limit():
    """One step with the elevator moving up at its rate limit under the last command (rate-aware adaptation on) updates
    every module as one step with the elevator sitting at its upper limit (the saturation-aware rule of addition 3):
    delta_e enters the controller only through the saturation side; and the step keeps its command."""
    from hsv_ros.plant import Y_ALPHA, Y_BETA, Y_DELTA_E, Y_GAMMA, Y_H, Y_Q, Y_THETA, Y_V
    from hsv_ros.reference import R_GAMMA_C, R_H_C, R_V_C
    y = np.zeros(9)
    y[Y_V], y[Y_H], y[Y_GAMMA], y[Y_THETA], y[Y_ALPHA] = 4590.3, 33528.0, 1e-3, 0.03, 0.029
    y[Y_Q], y[Y_BETA] = 0.02, 0.2
    ref = np.zeros(8)
    ref[R_V_C], ref[R_H_C], ref[R_GAMMA_C] = 4590.0, 33530.0, 0.0
    limit = np.radians(20.0)
    cmd, internals = np.zeros(2), np.zeros(len(controller.IIController.INTERNALS))

    def last_step(values: dict, last_command: float, delta_e: float) -> tuple[np.ndarray, np.ndarray, float]:
        ctl = controller.IIController.from_config(Config.of(values))
        for _ in range(50):  # the estimates move away from zero first, the elevator following its commands
            y[Y_DELTA_E] = ctl.x[controller.X_LAST_COMMAND] = 0.0
            controller.step(ctl.x, ctl.p, y, ref, cmd, internals)
        ctl.x[controller.X_LAST_COMMAND], y[Y_DELTA_E] = last_command, delta_e
        controller.step(ctl.x, ctl.p, y, ref, cmd, internals)
        return ctl.x[:controller.X_THETA_ERR_F].copy(), cmd.copy(), ctl.x[controller.X_LAST_COMMAND]

    # both the robust step
    rate_aware, robust_step_only = {**ISSUE10, 'rate_aware_adaptation': True}, {**ISSUE10, 'dead_zone_Q': 1e-300}
    free = last_step(rate_aware, 0.0, 0.0)  # the elevator where it was asked to be: the plain update
    acted = 0
    for side in (1.0, -1.0):
        at_rate = last_step(rate_aware, side * limit, side * (limit - 0.1))  # moving at 50 deg/s toward the limit
        at_limit = last_step(robust_step_only, side * limit, side * limit)  # sitting at it
        assert np.array_equal(at_rate[0], at_limit[0]) and np.array_equal(at_rate[1], at_limit[1])
        assert at_rate[2] == at_rate[1][0]  # the step keeps its command for the next one
        acted += not np.array_equal(at_rate[0], free[0])
    assert acted >= 1  # on the side an update pushes toward


#: The setting for item 6: ITEM6 and the reference's third-order engagement (docs/design.md section 5, "An
#: engagement that asks no pull-up"): the shipped defaults since issue 32.
ITEM6_ENGAGED = {**ITEM6, 'bumpless_order': 3, 'bumpless_wn': 0.08}


def test_the_shipped_defaults_are_the_setting_for_item_6():
    """Issue 32, item 1: the defaults (the parameter tables, and the shipped file with them) fly the setting for item 6
    and leave the issue-10 controller one set of values away."""
    from hsv_ros import configuration
    shipped = configuration.load_file(configuration.default_params_file())
    for name, value in ITEM6_ENGAGED.items():
        assert getattr(Config(), name) == value == shipped[name], name
    assert all(getattr(Config(), name) != value for name, value in ISSUE10.items())


@pytest.mark.parametrize('case', ['minus40', 'moment_low_lift_high'])
def test_the_third_order_engagement_flies_the_descending_start_that_ins_grade_noise_tumbled(case: str) -> None:
    """G2's descending alpha-0 start (gamma0 = theta0 = -0.01) under ins_grade, sensor seed 4: with the second-order
    engagement the pull-up asked at t = 0 (8.9 m/s^2) tumbles it (|Q| 25.6-29.7 deg/s within seconds); asking none,
    it flies inside the acceptance bounds on the truth."""
    run = {'duration': 15.0, 'sensor_profile': 'ins_grade', 'sensor_seed': 4, 'uncertainty_case': case,
           'gamma0': -0.01, 'theta0': -0.01, 'Q0': 0.0}
    assert simulate({**run, **ITEM6}).meta['diverged']
    rec = simulate({**run, **ITEM6_ENGAGED})
    assert_inside_the_acceptance_bounds(rec)
