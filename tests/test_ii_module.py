"""The I&I construction: recovered control identity and estimator error dynamics (18)."""
import dataclasses

import numpy as np
import pytest
from scipy.linalg import expm

from hsv_ros import signals
from hsv_ros.control import ii_module
from hsv_ros.control.ii_module import IIModule
from hsv_ros.simulation import simulate

LAM = 20.0
PAIRS = (('u_V', 'u_Vf'), ('u_gamma', 'u_gamma_f'), ('u_Q', 'u_Qf'))


def _identity_errors(case='minus40'):
    """max |u - (u_f' + lambda u_f)| / max |u| per module along a 1 kHz closed-loop run."""
    # constant gains: with normalised_adaptation r and k vary with qbar, and (19), (34), (55) gain terms in r', k'
    rec = simulate({'duration': 10.0, 'control_rate_hz': 1000.0, 'plant_substeps': 1, 'uncertainty_case': case,
                    'normalised_adaptation': False})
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


def test_identity_detects_the_papers_eq55(monkeypatch):
    """Dropping the theta~_f term from u_Q (the paper's printed (55)) breaks the identity."""
    step = IIModule.step

    def printed_55(self, e, phi, c=0.0, saturation=0):
        phi_f = self.phi_f
        out = step(self, e, phi, c, saturation)
        return dataclasses.replace(out, u=out.u + self.r * float(phi_f @ phi_f) * c)

    monkeypatch.setattr(ii_module.IIModule, 'step', printed_55)
    assert _identity_errors()['u_Q'] > 1e-2


def test_estimation_error_follows_eq18_with_frozen_regressor():
    """e' = b (u + Phi^T P) - k e with constant Phi: Z = P_hat + delta - P obeys Z' = -r b Phi_f Phi_f^T Z."""
    dt, k, r, b = 1e-4, 0.5, 40.0, 2.0  # decay rate r b |Phi_f|^2 = 2.8 1/s
    phi = np.array([3.0, -1.0, 2.0])
    P = np.array([0.7, -0.2, 1.5])
    module = IIModule(3, k, r, LAM, dt)
    module.phi_f = phi / LAM  # filter at its steady state: Phi_f frozen
    z0 = module.P_hat - P
    phi_f = module.phi_f
    e = -b * float(phi_f @ z0)  # initial error that makes the decaying term of (9) vanish
    t_end = 2.0
    steps = round(t_end / dt)
    for _ in range(steps):
        out = module.step(e, phi)
        # Plant (4) integrated exactly over one period with u held.
        e_inf = b * (out.u + float(phi @ P)) / k
        e = e_inf + (e - e_inf) * np.exp(-k * dt)
    z = module.P_hat + r * module.phi_f * module.e_f - P
    z_expected = expm(-r * b * np.outer(phi_f, phi_f) * t_end) @ z0
    np.testing.assert_allclose(z, z_expected, atol=2e-3 * np.linalg.norm(z0))
    # The error along Phi_f decayed; the orthogonal part is unobservable and stays.
    assert abs(phi_f @ z) < 0.05 * abs(phi_f @ z0)


def test_module_refuses_non_positive_gains():
    with pytest.raises(ValueError):
        IIModule(2, 0.0, 1.0, LAM, 0.01)
    with pytest.raises(ValueError):
        IIModule(2, 1.0, 1.0, -1.0, 0.01)


def test_printed_eq34_loses_control_and_the_corrected_form_does_not(monkeypatch):
    """(34) as printed uses Phi_gamma where the derivation gives Phi_gamma_f: flown, it leaves the envelope."""
    values = {'duration': 20.0, 'paper_literal': True}
    corrected = simulate(values)
    step = IIModule.step

    def printed_34(self, e, phi, c=0.0, saturation=0):
        if len(phi) != 1:
            return step(self, e, phi, c, saturation)
        phi_f = self.phi_f
        out = step(self, e, phi, c, saturation)
        tail = self.k * out.e_f - self.lam * out.e_f + e
        return dataclasses.replace(out, u=out.u + self.r * (float(phi_f @ phi_f) - float(phi @ phi)) * tail)

    monkeypatch.setattr(ii_module.IIModule, 'step', printed_34)
    printed = simulate(values)
    alpha = lambda rec: np.degrees(np.max(np.abs(rec[signals.TOPIC_STATE]['alpha'])))  # noqa: E731
    assert alpha(corrected) < 5.0 and not corrected.meta['diverged']
    assert printed.meta['diverged'] and printed.meta['reason'].startswith('left the envelope: alpha = ')
