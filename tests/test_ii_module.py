"""The I&I construction: recovered control identity and estimator error dynamics (18)."""
import numpy as np
import pytest
from scipy.linalg import expm

from hsv_ros import signals
from hsv_ros.control import controller
from hsv_ros.control.ii_module import dot, module_size, module_step
from hsv_ros.control.registry import register
from hsv_ros.filters import first_order_lag
from hsv_ros.jit import jit, variant
from hsv_ros.simulation import simulate

LAM = 20.0
PAIRS = (('u_V', 'u_Vf'), ('u_gamma', 'u_gamma_f'), ('u_Q', 'u_Qf'))
STEP_SIGNATURE = 'void(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1])'


@jit()
def printed_55(m, k, r, lam, a, b, dt, e, phi, c, saturation, estimate):
    """The module step with (55) as printed: the coupling term ``theta~_f`` dropped from ``u``."""
    phi_f = m[1:1 + phi.shape[0]]
    phi_f_sq = dot(phi_f, phi_f)
    u, u_f, e_f = module_step(m, k, r, lam, a, b, dt, e, phi, c, saturation, estimate)
    return u + r * phi_f_sq * c, u_f, e_f


@jit()
def printed_34(m, k, r, lam, a, b, dt, e, phi, c, saturation, estimate):
    """The FPA module (``n = 1``) with (34) as printed: ``Phi_gamma`` where the derivation gives ``Phi_gamma_f``."""
    phi_f = m[1:1 + phi.shape[0]]
    phi_f_sq = dot(phi_f, phi_f)
    u, u_f, e_f = module_step(m, k, r, lam, a, b, dt, e, phi, c, saturation, estimate)
    if phi.shape[0] != 1:
        return u, u_f, e_f
    return u + r * (phi_f_sq - dot(phi, phi)) * (k * e_f - lam * e_f + e), u_f, e_f


class Printed55(controller.IIController):
    STEP = variant(controller.step, STEP_SIGNATURE, module_step=printed_55)


class Printed34(controller.IIController):
    STEP = variant(controller.step, STEP_SIGNATURE, module_step=printed_34)


register('ii_printed_55', Printed55)
register('ii_printed_34', Printed34)


def _identity_errors(case='minus40', name='ii'):
    """max |u - (u_f' + lambda u_f)| / max |u| per module along a 1 kHz closed-loop run."""
    from test_robust import ISSUE10
    # constant gains: with normalised_adaptation r and k vary with qbar, and (19), (34), (55) gain terms in r', k';
    # and the paper's module step: the defaults' FPA observer and rate-aware adaptation select the robust step,
    # which ii_printed_55 does not patch (the issue-10 controller, whose trajectory the bounds below were set on)
    rec = simulate({'duration': 10.0, 'control_rate_hz': 1000.0, 'plant_substeps': 1, 'uncertainty_case': case,
                    'normalised_adaptation': False, 'controller': name, **ISSUE10})
    internals, dt = rec[signals.TOPIC_INTERNALS], 1e-3
    out = {}
    for u_name, uf_name in PAIRS:
        u, u_f = internals[u_name][1:-1], internals[uf_name]
        rhs = (u_f[2:] - u_f[:-2]) / (2 * dt) + LAM * u_f[1:-1]
        out[u_name] = np.max(np.abs(u - rhs)) / np.max(np.abs(u))
    return out


@pytest.mark.parametrize('case', ['nominal', 'minus40'])
def test_recovered_control_is_derivative_of_filtered_control(case):
    """(19), (34), (55) as re-derived: u = d(u_f)/dt + lambda u_f for each module."""
    errors = _identity_errors(case)
    for name, err in errors.items():
        assert err < 4e-3, (name, err)


def test_identity_detects_the_papers_eq55():
    """Dropping the theta~_f term from u_Q (the paper's printed (55)) breaks the identity."""
    assert _identity_errors(name='ii_printed_55')['u_Q'] > 1e-2


def test_estimation_error_follows_eq18_with_frozen_regressor():
    """e' = b (u + Phi^T P) - k e with constant Phi: Z = P_hat + delta - P obeys Z' = -r b Phi_f Phi_f^T Z."""
    dt, k, r, b = 1e-4, 0.5, 40.0, 2.0  # decay rate r b |Phi_f|^2 = 2.8 1/s
    phi = np.array([3.0, -1.0, 2.0])
    P = np.array([0.7, -0.2, 1.5])
    n = len(phi)
    x = np.zeros(module_size(n))
    x[1:1 + n] = phi / LAM  # filter at its steady state: Phi_f frozen
    phi_f = x[1:1 + n].copy()
    z0 = x[1 + n:] - P
    e = -b * float(phi_f @ z0)  # initial error that makes the decaying term of (9) vanish
    lag_a, lag_b = first_order_lag(LAM, dt)
    estimate = np.empty(n)
    t_end = 2.0
    for _ in range(round(t_end / dt)):
        u, _, _ = module_step(x, k, r, LAM, lag_a, lag_b, dt, e, phi, 0.0, 0, estimate)
        # Plant (4) integrated exactly over one period with u held.
        e_inf = b * (u + float(phi @ P)) / k
        e = e_inf + (e - e_inf) * np.exp(-k * dt)
    z = x[1 + n:] + r * x[1:1 + n] * x[0] - P
    z_expected = expm(-r * b * np.outer(phi_f, phi_f) * t_end) @ z0
    np.testing.assert_allclose(z, z_expected, atol=2e-3 * np.linalg.norm(z0))
    # The error along Phi_f decayed; the orthogonal part is unobservable and stays.
    assert abs(phi_f @ z) < 0.05 * abs(phi_f @ z0)


def test_the_controller_refuses_non_positive_gains():
    with pytest.raises(ValueError, match='lam'):
        controller.ControllerParams(lam=0.0)
    with pytest.raises(ValueError, match='k_V'):
        controller.IIController(controller.ControllerParams(), 0.01).set_gains(k_V=-1.0)


def test_printed_eq34_loses_control_and_the_corrected_form_does_not():
    """(34) as printed uses Phi_gamma where the derivation gives Phi_gamma_f: flown, it leaves the envelope."""
    values = {'duration': 20.0, 'paper_literal': True}
    corrected = simulate(values)
    printed = simulate({**values, 'controller': 'ii_printed_34'})
    alpha = lambda rec: np.degrees(np.max(np.abs(rec[signals.TOPIC_STATE]['alpha'])))  # noqa: E731
    assert alpha(corrected) < 5.0 and not corrected.meta['diverged']
    assert printed.meta['diverged'] and printed.meta['reason'].startswith('left the envelope: alpha = ')


def test_a_module_of_the_most_parameters_gives_the_interpreted_numbers_and_a_larger_one_is_refused() -> None:
    """A user's module of ``MAX_PARAMETERS`` parameters fills its stack scratch vectors exactly (the compiled
    step equals the interpreted one); one more is refused, compiled and interpreted, not a stack overrun."""
    import numpy as np

    from hsv_ros.control import ii_module
    from hsv_ros.control.robust import robust_module_step
    from hsv_ros.jit import interpreted

    rng = np.random.default_rng(3)
    for n, fits in ((ii_module.MAX_PARAMETERS, True), (ii_module.MAX_PARAMETERS + 1, False)):
        x0 = rng.uniform(-1, 1, ii_module.module_size(n))
        phi = rng.uniform(-1, 1, n)
        out = []
        for step in (ii_module.module_step, interpreted(ii_module.module_step)):
            x, estimate = x0.copy(), np.zeros(n)
            if not fits:
                with pytest.raises(ValueError, match='more parameters than MAX_PARAMETERS'):
                    step(x, 0.5, 2.0, 20.0, 0.8, 0.01, 0.01, 0.3, phi, 0.1, 0, estimate)
                continue
            u = step(x, 0.5, 2.0, 20.0, 0.8, 0.01, 0.01, 0.3, phi, 0.1, 1, estimate)
            out.append((u, x, estimate))
        if fits:
            np.testing.assert_allclose(out[0][0], out[1][0], rtol=1e-12)
            np.testing.assert_allclose(out[0][1], out[1][1], rtol=1e-12)
            np.testing.assert_allclose(out[0][2], out[1][2], rtol=1e-12)
        box = np.full(n, 10.0)  # the robust step's guard, interpreted (compiled from Python it is one more compile)
        args = (x0.copy(), 0.5, 2.0, 20.0, 0.8, 0.01, 0.01, 0.3, phi, 0.1, 1, np.zeros(n), 0.01, -box, box, True, 0.1)
        if fits:
            interpreted(robust_module_step)(*args)
        else:
            with pytest.raises(ValueError, match='more parameters than MAX_PARAMETERS'):
                interpreted(robust_module_step)(*args)
