"""The I&I controller's estimators (hsv_ros/control/observers.py), tested apart from the law."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from hsv_ros.configuration import Config
from hsv_ros.control import controller, layout, observers
from hsv_ros.plant import Y_ALPHA, Y_BETA, Y_GAMMA, Y_H, Y_THETA, Y_V
from hsv_ros.reference import R_GAMMA_C, R_GAMMA_C_DOT, R_H_GOVERNED
from hsv_ros.vehicle import MASS, MU, NOMINAL, R_E, S, VehicleConstants, dynamic_pressure

C = VehicleConstants().array()
DT = 0.01


def params(w: float = 0.4, lift: float = 0.7, l_h: float = 1.0, w_f: float = 3.0, k_h: float = 0.003,
           k_i: float = 1e-4) -> np.ndarray:
    """The observers' parameter vector as the controller builds it (a slice of its own)."""
    c = Config.of({'gamma_observer_wn': w, 'gamma_observer_lift': lift, 'h_observer_gain': l_h,
                   'gamma_observer_innovation_wn': w_f, 'k_h': k_h, 'k_i': k_i})
    p = controller.IIController.from_config(c).p
    return np.ascontiguousarray(p[layout.P_GAMMA_OBSERVER:layout.P_RATE_AWARE])


def flight(V: float = 4590.3, h: float = 33528.0, gamma: float = 0.002, theta: float = 0.05) -> np.ndarray:
    y = np.zeros(9)
    y[Y_V], y[Y_H], y[Y_GAMMA], y[Y_THETA], y[Y_ALPHA], y[Y_BETA] = V, h, gamma, theta, theta - gamma, 0.2
    return y


def test_the_parameters_are_the_controllers_slice():
    q = params()
    assert q.shape == (observers.N_PARAMS,)
    assert q[observers.Q_L1] == 0.8 and q[observers.Q_L2] == pytest.approx(0.16)
    assert q[observers.Q_LIFT] == pytest.approx(0.7 * NOMINAL.C_La)
    assert q[observers.Q_LH] == 1.0 and q[observers.Q_K_H] == 0.003 and q[observers.Q_K_I] == 1e-4
    assert controller.X_LAST_COMMAND - controller.X_GAMMA_HAT == observers.N_STATE


def test_one_period_is_the_equations_of_the_module_docstring():
    """A known answer: one period from a started state, against the docstring's equations written out here."""
    q, y = params(), flight()
    ref = np.zeros(8)
    ref[R_GAMMA_C], ref[R_GAMMA_C_DOT] = 0.0015, 1e-5
    o = np.array([0.0018, 2e-5, 33540.0, 1e-4])
    seen = np.empty(9)
    gamma_c, gamma_c_dot = observers.observe(o, q, y, ref, C, DT, True, seen)
    g_hat, b, h_hat, e_f = 0.0018, 2e-5, 33540.0, 1e-4
    assert seen[Y_GAMMA] == g_hat and seen[Y_ALPHA] == y[Y_THETA] - g_hat and seen[Y_V] == y[Y_V]
    dh, cos2 = h_hat - y[Y_H], math.cos(0.0015) ** 2
    assert gamma_c == pytest.approx(0.0015 - 0.003 * dh * cos2, rel=1e-14)
    assert gamma_c_dot == pytest.approx(1e-5 - (0.003 * y[Y_V] * (math.sin(g_hat) - math.sin(y[Y_GAMMA]))
                                                + 1e-4 * dh) * cos2, rel=1e-12)
    a_f = math.exp(-3.0 * DT)  # the innovation filter under the hold
    e_f_next = a_f * e_f + (1.0 - a_f) * (y[Y_GAMMA] - g_hat)
    V, h = y[Y_V], y[Y_H]
    r = C[R_E] + h
    lift = dynamic_pressure(V, h, C) * C[S] / (C[MASS] * V) * 0.7 * NOMINAL.C_La * (y[Y_THETA] - g_hat)
    model = lift - (C[MU] - V * V * r) * math.cos(g_hat) / (V * r * r)
    assert o[observers.O_INNOVATION_F] == pytest.approx(e_f_next, rel=1e-12)
    assert o[observers.O_GAMMA_HAT] == pytest.approx(g_hat + DT * (model + b + 0.8 * e_f_next), rel=1e-12)
    assert o[observers.O_BIAS] == pytest.approx(b + DT * 0.16 * e_f_next, rel=1e-12)
    assert o[observers.O_H_HAT] == pytest.approx(h_hat + DT * (V * math.sin(g_hat) + 1.0 * (h - h_hat)), rel=1e-14)


def test_a_governed_altitude_drops_the_integral_term_and_no_altitude_observer_passes_the_reference():
    y, ref = flight(), np.zeros(8)
    ref[R_GAMMA_C], ref[R_GAMMA_C_DOT], ref[R_H_GOVERNED] = 0.0015, 1e-5, 1.0
    o, seen = np.array([y[Y_GAMMA], 0.0, y[Y_H] + 10.0, 0.0]), np.empty(9)
    _, governed = observers.observe(o, params(), y, ref, C, DT, True, seen)
    assert governed == pytest.approx(1e-5, rel=1e-12)  # gamma_hat = gamma: only k_i dh moved it, and k_i is dropped
    o = np.array([y[Y_GAMMA] + 1e-4, 0.0, y[Y_H] + 10.0, 0.0])
    assert observers.observe(o, params(l_h=0.0), y, ref, C, DT, True, seen) == (0.0015, 1e-5)
    assert o[observers.O_H_HAT] == y[Y_H] + 10.0  # not advanced


def test_the_first_period_starts_at_the_measurement():
    y, ref, seen = flight(), np.zeros(8), np.empty(9)
    o = np.full(observers.N_STATE, 7.0)
    observers.observe(o, params(), y, ref, C, DT, False, seen)
    assert seen[Y_GAMMA] == y[Y_GAMMA] and seen[Y_ALPHA] == y[Y_ALPHA]
    assert o[observers.O_INNOVATION_F] == 0.0 and o[observers.O_BIAS] == 0.0  # e = 0 at the start


def test_frozen_flight_converges_as_the_closed_form_of_its_error_dynamics():
    """Held flight (V, h, theta, gamma fixed), no innovation filter: z = gamma_hat - gamma and beta = b - b* obey
    z' = -(a + l1) z + beta, beta' = -l2 z (a = qbar S C_La_hat / (m V)) from z = 0, beta = -b*: exp(A t) against
    the step at 1 kHz, and z settles (no steady error for a constant model error)."""
    dt, w = 1e-3, 0.4
    q, y = params(w_f=0.0, l_h=0.0), flight()
    V, h, gamma, theta = y[Y_V], y[Y_H], y[Y_GAMMA], y[Y_THETA]
    a = dynamic_pressure(V, h, C) * C[S] / (C[MASS] * V) * q[observers.Q_LIFT]
    r = C[R_E] + h
    b_star = (C[MU] - V * V * r) * math.cos(gamma) / (V * r * r) - a * (theta - gamma)
    transition = expm(np.array([[-(a + 2 * w), 1.0], [-w * w, 0.0]]) * dt)
    o, seen, ref = np.zeros(observers.N_STATE), np.empty(9), np.zeros(8)
    state, z, exact = np.array([0.0, -b_star]), [], []
    for k in range(20000):
        observers.observe(o, q, y, ref, C, dt, k > 0, seen)
        state = transition @ state
        z.append(o[observers.O_GAMMA_HAT] - gamma)
        exact.append(state[0])
    z, exact = np.array(z), np.array(exact)
    assert np.max(np.abs(exact)) > 1e-5
    assert np.max(np.abs(z - exact)) < 2e-3 * np.max(np.abs(exact))
    assert abs(z[-1]) < 0.1 * np.max(np.abs(exact))
