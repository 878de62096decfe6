"""The additions to the paper's law: governor, bumpless start, saturation-aware adaptation, paper_literal."""
from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from hsv_ros import components, governor, metrics, reference, signals
from hsv_ros.configuration import Config
from hsv_ros.control import IIController
from hsv_ros.control.controller import scheduled_gains
from hsv_ros.control.ii_module import module_size, module_step
from hsv_ros.filters import advance, first_order_lag, second_order
from hsv_ros.plant import PlantState
from hsv_ros.simulation import simulate

DT = 0.01


def state(t: float = 0.0, V: float = 4590.3, h: float = 33528.0, gamma: float = 0.0, delta_e: float = 0.0,
          beta: float = 0.2) -> PlantState:
    return PlantState(t, V, h, gamma, gamma + 0.03, 0.0, 0.03, delta_e, beta, 0.0)


def digest(record) -> str:
    """sha256 of every signal the revision before the additions published (its 6 reference signals)."""
    h = hashlib.sha256()
    for topic in (signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND, signals.TOPIC_INTERNALS):
        values = record[topic].values
        h.update((values[:, :6] if topic == signals.TOPIC_REFERENCE else values).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize(('values', 'expected'), [
    ({'duration': 40.0, 'uncertainty_case': 'thrust_low_drag_high'},
     '3a9d4c844e8b00763e3e68a310c0aed1eb76dafde00065fadefb51a053112a31'),
    ({'duration': 1.0, 'gamma0': 0.005, 'Q0': 0.01},
     '833b4615b8a82a6cf701e7919ec1583fb70d6d2d57f5345441ec256eba92a324'),
])
def test_paper_literal_is_the_paper_law_bit_for_bit(values: dict, expected: str) -> None:
    """With paper_literal every bit is the paper's law as it was before the additions: one run with beta at
    both limits, one off-trim start. The digests were those of revision 39a9767 (main before the additions)
    until the compiled core, and were renewed once then: ``bench/compiled_vs_python.py`` steps the compiled
    core from every state of the Python core of 379f087 (which still gave 39a9767's digests) and finds
    one-period differences of at most 7.4e-15 and 3.8e-16 relative for these two runs (summation order:
    BLAS dot products there, index order here), grown by the closed loop to 1.2e-10 and 4.3e-12."""
    assert digest(simulate({**values, 'paper_literal': True})) == expected
    assert digest(simulate(values)) != expected  # the additions are on by default, and act here


def test_governed_prefilter_is_the_paper_prefilter_while_not_governed() -> None:
    ad, bd = second_order(0.1, 0.9, DT)
    p = governor.prefilter_parameters(0.1, 0.9, 1.0, DT)
    paper, governed = np.array([4590.3, 0.0]), np.array([4590.3, 0.0])
    for _ in range(500):
        assert governor.prefilter_output(governed, 1.0, 0.0, False) == tuple(paper)
        advance(paper, ad.ravel(), bd, 4690.3)
        governor.prefilter_advance(governed, p, 4690.3, 0.0, False)
    assert paper[1] > 0.0  # it moved


def test_governed_prefilter_waits_for_a_vehicle_that_cannot_follow() -> None:
    """A vehicle limited to 1 m/s^2 against a reference that would rise at up to 3.9 m/s^2: the
    governed reference stays within a few m/s of the vehicle and its rate tends to the vehicle's."""
    p = governor.prefilter_parameters(0.1, 0.9, 1.0, DT)
    f = np.array([4590.3, 0.0])
    V = 4590.3
    gaps = []
    for _ in range(3000):  # 30 s, all of it governed
        V_c, V_c_dot = governor.prefilter_output(f, 1.0, V, True)
        gaps.append(V_c - V)
        governor.prefilter_advance(f, p, 4690.3, V, True)
        V += 1.0 * DT
    assert max(gaps) < 3.0 and gaps[-1] < 1.5
    assert V_c_dot == pytest.approx(1.0, abs=0.2)


@pytest.mark.parametrize(('beta', 'V', 'V_governed'), [
    (1.5, 4589.0, 1.0),  # at the upper limit, behind the reference: wait
    (1.5 - 1e-9, 4589.0, 1.0),  # an engine held at a clipped command only approaches the limit
    (1.5, 4591.0, 0.0),  # at the upper limit but ahead: the limit does not stop it catching up
    (0.05, 4591.0, 1.0),  # at the lower limit, ahead of (above) the reference: wait
    (0.05, 4589.0, 0.0),
    (0.7, 4589.0, 0.0),  # not at a limit
])
def test_the_generator_governs_only_at_a_limit_that_holds_the_vehicle_back(beta: float, V: float,
                                                                             V_governed: float) -> None:
    gen = components.make_reference(Config(), state())
    ref = gen.step(state(V=V, beta=beta))
    assert ref.V_governed == V_governed and ref.h_governed == 0.0
    paper = components.make_reference(Config(paper_literal=True), state()).step(state(V=V, beta=beta))
    assert paper.V_governed == 0.0


@pytest.mark.parametrize('gamma0', [-0.01, 0.005, 0.02])
def test_bumpless_start_begins_at_the_vehicles_flight_path(gamma0: float) -> None:
    s0 = state(gamma=gamma0)
    ref = components.make_reference(Config(), s0).step(s0)
    assert ref.gamma_c == pytest.approx(gamma0, abs=1e-15)
    assert ref.gamma_c_dot == pytest.approx(0.0, abs=1e-15)
    assert ref.h_c_dot == s0.V * math.sin(gamma0) and ref.h_c == s0.h and ref.V_c == s0.V
    paper = components.make_reference(Config(paper_literal=True), s0).step(s0)
    assert paper.gamma_c == 0.0 and paper.h_c_dot == 0.0  # the paper's start: a step of -gamma0 in gamma_c


def test_the_engagement_transient_is_critically_damped_and_gone_by_200_s() -> None:
    """h_c = h_f + e: the prefilter at rest at h0 (the paper's) and the initial climb rate in
    e = v0 t exp(-w t), w = bumpless_wn; so h_c(t) - h_c(paper) is exactly e(t), and 46 m/s is gone
    (< 1 cm) at 200 s, where the prefilter's own slow mode would still hold 0.24 m of it."""
    gamma0, c = -0.01, Config(control_rate_hz=10.0, bumpless_order=2)  # exact discretisation: any rate gives e(t)
    s0, level = state(gamma=gamma0), state(gamma=0.0)
    bumpless = components.make_reference(c, s0)
    paper = components.make_reference(c, level)  # the same prefilter, no initial rate
    v0, w = s0.V * math.sin(gamma0), c.bumpless_wn
    for k in range(2001):
        t = k * c.control_period
        moved = state(t=t, gamma=0.0)  # any state: ungoverned (beta 0.2), so h_c is open loop
        e = bumpless.step(moved).h_c - paper.step(moved).h_c
        if k % 100 == 0:
            assert e == pytest.approx(v0 * t * math.exp(-w * t), abs=1e-6), t
    assert abs(e) < 0.01


def test_the_third_order_engagement_asks_no_pull_up_and_is_its_closed_form() -> None:
    """bumpless_order 3: (s + w)^3 e = 0 from [e, e', e''] = [0, v0, -h_f''(0)], so h_c = h_f + e starts with the
    vehicle's h, h' and no acceleration (the second order asks 2 w |v0| + h_wn^2 h_step = 8.9 m/s^2 of pull-up
    here), and e = (v0 t + (a0 / 2 + w v0) t^2) exp(-w t), a0 = -h_wn^2 h_step: 2.3 cm at 200 s (w 0.08)."""
    gamma0, c = -0.01, Config(control_rate_hz=10.0, bumpless_order=3, bumpless_wn=0.08)
    s0 = state(gamma=gamma0)
    third = components.make_reference(c, s0)
    second = components.make_reference(c.replace(bumpless_order=2), s0)
    paper = components.make_reference(c.replace(bumpless_start=False), s0)  # h_c = h_f: no engagement transient
    v0, w, a0 = s0.V * math.sin(gamma0), c.bumpless_wn, -c.h_wn ** 2 * c.h_step
    h_c: dict[str, list[float]] = {'third': [], 'second': []}
    for k in range(2001):
        t = k * c.control_period
        moved = state(t=t, gamma=0.0)  # ungoverned (beta 0.2): h_c is open loop
        ref, ref_2 = third.step(moved), second.step(moved)
        h_c['third'].append(ref.h_c)
        h_c['second'].append(ref_2.h_c)
        e = ref.h_c - paper.step(moved).h_c
        if k == 0:
            assert ref.h_c == s0.h and ref.h_c_dot == v0
        if k % 100 == 0:
            assert e == pytest.approx((v0 * t + (a0 / 2 + w * v0) * t * t) * math.exp(-w * t), abs=1e-6), t
    assert abs(e) < 0.025
    accel = {n: (h[2] - 2 * h[1] + h[0]) / c.control_period ** 2 for n, h in h_c.items()}  # over the first 0.2 s
    assert abs(accel['third']) < 0.2 and accel['second'] > 8.0, accel


def test_a_setpoint_before_the_first_state_is_the_engagements_target() -> None:
    """The third-order engagement cancels the prefilter's first acceleration toward the target the run starts
    with: a setpoint that arrived before the first state (the reference node), not the configured step."""
    c, s0 = Config(bumpless_order=3), state()
    targets = (s0.V + 50.0, s0.h - 500.0)
    gen = components.make_reference(c)
    components.start_reference(gen, c, s0, targets)
    assert (gen.V_cmd, gen.h_cmd) == targets
    assert gen.x[reference.X_ENGAGEMENT + 2] == -c.h_wn ** 2 * (targets[1] - s0.h)


def test_saturated_update_does_not_push_the_command_further() -> None:
    """At the upper limit, the part of P_hat' that raises u is removed (the rest stays), and u is
    recovered with the update applied."""
    phi, phi_f = np.array([2.0, -1.0, 0.5]), np.array([0.1, 0.05, 0.02])
    a, b = first_order_lag(20.0, DT)

    def module(saturation: int) -> tuple[float, np.ndarray]:
        """One step from e_f = 0.3 (the error that makes the free update raise u): ``u`` and ``P_hat``."""
        x = np.zeros(module_size(3))
        x[0], x[1:4] = 0.3, phi_f
        u, _, _ = module_step(x, 0.5, 2.0, 20.0, a, b, DT, -0.5, phi, 0.0, saturation, np.empty(3))
        return u, x[4:]

    (u_free, step_free), (u_held, step_held) = module(0), module(1)
    assert -phi @ step_free > 0.0  # the free update raises u ...
    assert phi @ step_held == pytest.approx(0.0, abs=1e-15)  # ... the held one does not
    np.testing.assert_allclose(step_free - step_held, (phi @ step_free) / (phi @ phi) * phi, atol=1e-15)
    assert u_held == pytest.approx(u_free + float(phi_f @ (step_free - step_held)) / DT)
    _, step_lower = module(-1)  # at the lower limit, raising u is welcome: unchanged
    np.testing.assert_array_equal(step_lower, step_free)


def overshoot(record, step: float, name: str) -> float:
    """How far the vehicle went beyond its target, as a fraction of the step."""
    x = record[signals.TOPIC_STATE][name]
    beyond = (x - x[0] - step) * math.copysign(1.0, step)
    return max(0.0, float(np.max(beyond))) / abs(step)


@pytest.mark.parametrize('values', [
    pytest.param({'V_step': -100.0, 'h_step': -1000.0, 'uncertainty_case': 'minus40'}, id='reversed-steps'),
    # G2's hardest point: descending at alpha 0; before the engagement transient and the doubled r_Q it
    # tumbled (Q = 30 deg/s at 4.8 s) and ended 0.52 m short of h_cmd in the other cases
    pytest.param({'gamma0': -0.01, 'theta0': -0.01, 'uncertainty_case': 'moment_low_lift_high'},
                 id='descending-alpha-0-moment-low'),
])
def test_runs_the_paper_law_loses_now_converge(values: dict) -> None:
    """A reversed step (beta at its lower limit for ~100 s) and an off-trim start: both lost by the
    paper's law (windup, or a step of -gamma0 in gamma_c), both converge with the additions."""
    values = {**values, 'duration': 200.0}
    record = simulate(values)
    m = metrics.compute(record, values)
    assert m['converged'] and m['max_abs_alpha_deg'] < 10.0 and m['max_abs_Q_deg_s'] < 10.0
    assert overshoot(record, values.get('V_step', 100.0), 'V') < 0.05
    assert overshoot(record, values.get('h_step', 1000.0), 'h') < 0.05
    assert m['V_overshoot_pct'] < 5.0 and m['h_overshoot_pct'] < 5.0
    assert m['peak_abs_V_error'] < 2.0 and m['peak_abs_h_error'] < (50.0 if 'gamma0' in values else 30.0)  # G2, G1
    paper = {**values, 'paper_literal': True}
    assert not metrics.compute(simulate(paper), paper)['converged']


def test_normalised_adaptation_schedules_r_on_the_dynamic_pressure() -> None:
    """r_Q f (q_ref / qbar)^2, r_gamma qbar / q_ref and k_gamma qbar / q_ref: at the paper's start r_Q f
    (f = adaptation_r_Q_factor) and the tuned r_gamma, k_gamma; at h0 = 36 km (qbar 0.71 of it) r_Q f about
    twice, r_gamma and k_gamma 0.71 times; r_V only ever lower (h0 = 31 km: qbar 1.41 times)."""
    for h0 in (31000.0, 33528.0, 36000.0):
        ratio = math.exp(-(h0 - 33528.0) / 7315.2)  # qbar / q_ref at the same speed
        values = {'h0': h0}
        controller = components.make_controller(Config.of(values))
        assert isinstance(controller, IIController)
        s0 = components.make_plant(Config.of(values)).output()
        c = Config()
        qbar_s = c.adaptation_q_ref * ratio * 3603.0 * 0.3048**2
        r_V, r_gamma, k_gamma, r_Q = scheduled_gains(controller.p, qbar_s)
        assert r_Q == pytest.approx(c.r_Q * c.adaptation_r_Q_factor / ratio**2, rel=1e-4)
        assert r_gamma == pytest.approx(c.r_gamma * ratio, rel=1e-4)
        assert k_gamma == pytest.approx(c.k_gamma * ratio, rel=1e-4)
        assert r_V == pytest.approx(c.r_V * min(1.0, 1.0 / ratio**2), rel=1e-4)  # capped
        assert s0.h == h0
    literal = components.make_controller(Config(h0=36000.0, paper_literal=True))
    assert isinstance(literal, IIController) and literal.options.q_ref == 0.0
    assert scheduled_gains(literal.p, 1e6) == (c.r_V, c.r_gamma, c.k_gamma, c.r_Q)


def test_low_dynamic_pressure_converges() -> None:
    """minus40 at h0 = 36 km: the paper's law leaves the envelope within 5 s (the estimator is too slow for the short
    period), and so does the shipped law without normalisation under the second-order engagement (the issue-10
    controller's, which asks the pull-up at t = 0); normalised, it converges."""
    values = {'h0': 36000.0, 'uncertainty_case': 'minus40', 'duration': 200.0}
    m = metrics.compute(simulate(values), values)
    assert m['converged'] and m['max_abs_alpha_deg'] < 10.0 and m['max_abs_Q_deg_s'] < 10.0
    for paper in ({'paper_literal': True}, {'normalised_adaptation': False, 'bumpless_order': 2, 'bumpless_wn': 0.07}):
        run = simulate({**values, **paper})
        assert run.meta['diverged'] and run[signals.TOPIC_STATE].t[-1] < 5.0, paper
