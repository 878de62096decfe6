"""The I&I controller's own estimators: the FPA observer, its innovation filter and the altitude observer.

Estimation, not the law (docs/design.md section 5, "An observer of the flight-path angle on the lift model", and
"Navigation", "Where the law's own observers stay"): :func:`observe` runs once a period, before the law's
equations, and hands them what they use in place of the measured state and the reference's ``gamma_c``.

FPA observer (an explicit-Euler step a period; ``e = gamma - gamma_hat``, the measured ``gamma``)::

    gamma_hat' = qbar S / (m V) C_La_hat (theta - gamma_hat) - (mu - V^2 r) cos(gamma_hat) / (V r^2) + b + l_1 e,
    b' = l_2 e,        l_1 = 2 w, l_2 = w^2, C_La_hat = gamma_observer_lift x C_La (nominal),

with the innovation filter ``e_f' = w_f (e - e_f)`` (``gamma_observer_innovation_wn``) correcting in place of
``e``. The law then sees ``gamma_hat`` and ``alpha = theta - gamma_hat``.

Altitude observer ``h_hat' = V sin(gamma_hat) + l_h (h - h_hat)`` (``h_observer_gain``): ``gamma_c``, ``gamma_c'``
of (3), made by the reference from the measured ``h`` and ``V sin(gamma)``, are moved to ``h_hat`` and
``V sin(gamma_hat)`` to first order (:func:`reference_at_observers`).

State (``O_*``, a slice of the controller's state): ``[gamma_hat, b, h_hat, e_f]``; parameters (a slice of the
controller's, ``Q_*``): ``[l_1, l_2, C_La_hat, l_h, k_h, k_i, a_f, b_f]``, ``(a_f, b_f)`` the innovation filter
under the hold (``a_f = -1``: none).
"""
from __future__ import annotations

import math

import numpy as np

from hsv_ros.jit import jit
from hsv_ros.plant import N_OUTPUT, Y_ALPHA, Y_GAMMA, Y_H, Y_THETA, Y_V
from hsv_ros.reference import R_GAMMA_C, R_GAMMA_C_DOT, R_H_GOVERNED
from hsv_ros.vehicle import MASS, MU, R_E, S, dynamic_pressure

#: The observers' state: ``gamma_hat``, the bias ``b`` of its model, ``h_hat``, the filtered innovation ``e_f``.
O_GAMMA_HAT, O_BIAS, O_H_HAT, O_INNOVATION_F = 0, 1, 2, 3
N_STATE = 4
#: Their parameters: the FPA observer's ``l_1`` (0: off), ``l_2``, ``C_La_hat``; the altitude observer's ``l_h``
#: (0: off) and the reference's ``k_h``, ``k_i``; the innovation filter's ``(a_f, b_f)``.
Q_L1, Q_L2, Q_LIFT, Q_LH, Q_K_H, Q_K_I, Q_FILTER = 0, 1, 2, 3, 4, 5, 6
N_PARAMS = 8


@jit('UniTuple(f8, 2)(f8, f8, f8, f8, f8, f8, f8, f8)')
def reference_at_observers(gamma_c: float, gamma_c_dot: float, dh: float, V: float, sin_gamma_hat: float,
                           sin_gamma: float, k_h: float, k_i: float) -> tuple[float, float]:
    """``(gamma_c, gamma_c')`` of (3) moved from the measured ``h``, ``V sin(gamma)`` (the reference's) to the
    altitude observer's ``h_hat = h + dh`` and ``V sin(gamma_hat)``, to first order in ``k_h dh``
    (docs/design.md section 5; ``d(-arctan s)/ds = -cos^2(gamma_c)``; ``k_i = 0`` while the altitude prefilter
    is governed, as the reference drops that term):

        gamma_c  - k_h cos^2(gamma_c) dh,
        gamma_c' - cos^2(gamma_c) [k_h V (sin gamma_hat - sin gamma) + k_i dh].
    """
    cos2 = math.cos(gamma_c) ** 2
    return (gamma_c - k_h * dh * cos2,
            gamma_c_dot - (k_h * V * (sin_gamma_hat - sin_gamma) + k_i * dh) * cos2)


@jit('UniTuple(f8, 2)(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8, b1, f8[::1])')
def observe(o: np.ndarray, q: np.ndarray, y: np.ndarray, ref: np.ndarray, c: np.ndarray, dt: float, started: bool,
            seen: np.ndarray) -> tuple[float, float]:
    """One period of the observers (module docstring) at the measured ``y`` and the reference ``ref``: what the
    law sees into ``seen`` (``y`` with ``gamma_hat`` and ``theta - gamma_hat``), and ``(gamma_c, gamma_c')`` it
    tracks (the reference's, or with the altitude observer at ``h_hat``); then advance ``o``. ``c``: the vehicle
    constants; ``started``: not the first period (else the observers start at the measurement)."""
    if not started:
        o[O_GAMMA_HAT], o[O_BIAS], o[O_H_HAT] = y[Y_GAMMA], 0.0, y[Y_H]
    gamma_hat = o[O_GAMMA_HAT]
    for i in range(N_OUTPUT):
        seen[i] = y[i]
    seen[Y_GAMMA] = gamma_hat
    seen[Y_ALPHA] = y[Y_THETA] - gamma_hat
    V, h = y[Y_V], y[Y_H]
    gamma_c, gamma_c_dot = ref[R_GAMMA_C], ref[R_GAMMA_C_DOT]
    if q[Q_LH] > 0.0:
        gamma_c, gamma_c_dot = reference_at_observers(
            gamma_c, gamma_c_dot, o[O_H_HAT] - h, V, math.sin(gamma_hat), math.sin(y[Y_GAMMA]), q[Q_K_H],
            0.0 if ref[R_H_GOVERNED] != 0.0 else q[Q_K_I])
        o[O_H_HAT] += dt * (V * math.sin(gamma_hat) + q[Q_LH] * (h - o[O_H_HAT]))
    innovation = y[Y_GAMMA] - gamma_hat
    if q[Q_FILTER] > 0.0:
        if not started:
            o[O_INNOVATION_F] = 0.0
        o[O_INNOVATION_F] = q[Q_FILTER] * o[O_INNOVATION_F] + q[Q_FILTER + 1] * innovation
        innovation = o[O_INNOVATION_F]
    r = c[R_E] + h
    qs_m = dynamic_pressure(V, h, c) * c[S] / c[MASS]
    model = qs_m / V * q[Q_LIFT] * (y[Y_THETA] - gamma_hat) - (c[MU] - V * V * r) * math.cos(gamma_hat) / (V * r * r)
    o[O_GAMMA_HAT] = gamma_hat + dt * (model + o[O_BIAS] + q[Q_L1] * innovation)
    o[O_BIAS] += dt * q[Q_L2] * innovation
    return gamma_c, gamma_c_dot
