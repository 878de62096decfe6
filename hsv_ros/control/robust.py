"""Robust modifications of the filtered I&I estimator (issue 22; derived in docs/design.md, "Robust adaptation").

The paper's estimator (:mod:`~hsv_ros.control.ii_module`) uses the estimate
``theta = P_hat + delta``, ``delta = r Phi_f e_f`` (17)/(32)/(53). A measured
signal's noise reaches ``theta`` through ``e_f`` with gain ``r |Phi_f|``, and
reaches the recovered control (19)/(34)/(55) through its term
``r |Phi_f|^2 e_f'``, ``e_f' = -lambda e_f + e``, which carries the *unfiltered*
error ``e``. Three modifications act on the estimator, each a parameter:

Dead zone on the filtered error (width ``w >= 0``; Ioannou and Sun, *Robust
Adaptive Control*, 1996, eq. 8.5.79, continuous dead zone). With

    D(e_f) = e_f - w   (e_f > w),   e_f + w   (e_f < -w),   0 otherwise;   D' = 1 outside, 0 inside,

the I&I choice (17) becomes ``delta = r Phi_f D(e_f)`` (``d delta / d e_f = r D' Phi_f``),
the update law (15) with that ``delta``

    P_hat' = r D' (k e_f + c) Phi_f - r D(e_f) Phi_f'
           = r [(D' (k e_f + c) + lambda D) Phi_f - D Phi],

and the error dynamics (18) ``Z' = -r b D' Phi_f Phi_f^T Z``: outside the band the
paper's (18), inside it ``Z`` is frozen; ``|Z|`` never grows. The estimate
``theta = P_hat + delta`` stops moving (``theta' = 0``) while ``|e_f| <= w``, and
``u`` loses its ``r |Phi_f|^2 e`` term there: noise of a size the band holds does
not enter the estimate or the control. ``w = 0`` is the paper's law.

Projection of the estimate on a box ``[low, high]`` (KKK 1995 App. E; Ioannou and
Sun sec. 4.4, 8.5; :mod:`~hsv_ros.control.projection`). The estimate the control
uses is ``theta``, not ``P_hat``; with the unprojected rate ``theta' = P_hat' + delta'``
(``delta' = r (D Phi_f' + D' e_f' Phi_f)``), component ``i`` of ``P_hat'`` is changed
so that ``theta_i' = 0`` whenever ``theta_i`` is on or beyond a face and ``theta_i'``
points out. Since the true ``P`` lies in the box, ``Z_i (theta_i'_proj - theta_i') <= 0``:
``d|Z|^2/dt`` is never larger than (18)'s. On the ±40 % box of
:func:`~hsv_ros.control.truth.parameter_box`.

Switching sigma-modification toward the box (Ioannou and Sun Thm 8.5.2, with the
switching set ``|theta| <= M0`` replaced by the box): ``P_hat' -= sigma (theta - clip(theta))``,
a leakage that is zero inside the box and pulls an estimate back from outside it.
``(theta_i - P_i)(theta_i - clip_i) >= 0`` for ``P`` in the box: it, too, keeps ``|Z|``
from growing beyond (18). ``sigma = 0`` is the paper's law.

The control is recovered from ``u = u_f' + lambda u_f`` with the update actually
applied: ``u = -Phi^T theta - Phi_f^T theta'``, which is (19)/(34)/(55) when every
modification is off (``theta' = r Phi_f (k e_f + c + e_f')``).
"""
from __future__ import annotations

import numpy as np

from hsv_ros.control.ii_module import MAX_PARAMETERS, dot
from hsv_ros.jit import jit, local_array


@jit()
def dead_zone(e: float, w: float) -> float:
    """``D(e)``: the continuous dead zone of width ``w`` (``e`` itself for ``w = 0``)."""
    if e > w:
        return e - w
    if e < -w:
        return e + w
    return 0.0


@jit()
def robust_module_step(m: np.ndarray, k: float, r: float, lam: float, a: float, b: float, dt: float, e: float,
                       phi: np.ndarray, c: float, saturation: int, estimate: np.ndarray, width: float,
                       low: np.ndarray, high: np.ndarray, project: bool, sigma: float) -> tuple[float, float, float]:
    """:func:`~hsv_ros.control.ii_module.module_step` with the dead zone ``width``, the projection of the
    estimate on ``[low, high]`` (``project``) and the sigma-modification ``sigma`` (module docstring).

    :return: ``(u, u_f, e_f)`` as :func:`~hsv_ros.control.ii_module.module_step`.
    """
    n = phi.shape[0]
    e_f = m[0]
    phi_f = m[1:1 + n]
    P_hat = m[1 + n:1 + 2 * n]
    d = dead_zone(e_f, width)
    gate = 1.0 if (width == 0.0 or abs(e_f) > width) else 0.0
    for i in range(n):
        estimate[i] = P_hat[i] + r * d * phi_f[i]
    e_f_dot = -lam * e_f + e
    if n > MAX_PARAMETERS:
        raise ValueError('robust_module_step: more parameters than MAX_PARAMETERS')
    P_hat_dot, delta_dot = local_array(MAX_PARAMETERS)[:n], local_array(MAX_PARAMETERS)[:n]
    for i in range(n):
        P_hat_dot[i] = r * ((gate * (k * e_f + c) + lam * d) * phi_f[i] - d * phi[i])
        delta_dot[i] = r * (d * (phi[i] - lam * phi_f[i]) + gate * e_f_dot * phi_f[i])
    if saturation != 0:
        toward = -dot(phi, P_hat_dot)
        if saturation * toward > 0.0:
            scale = toward / dot(phi, phi)
            for i in range(n):
                P_hat_dot[i] = P_hat_dot[i] + scale * phi[i]
    if sigma != 0.0:
        for i in range(n):
            t = estimate[i]
            outside = t - high[i] if t > high[i] else t - low[i] if t < low[i] else 0.0
            P_hat_dot[i] = P_hat_dot[i] - sigma * outside
    if project:
        for i in range(n):
            rate = P_hat_dot[i] + delta_dot[i]
            if (estimate[i] >= high[i] and rate > 0.0) or (estimate[i] <= low[i] and rate < 0.0):
                P_hat_dot[i] = P_hat_dot[i] - rate
    u = -dot(phi, estimate)
    for i in range(n):
        u -= phi_f[i] * (P_hat_dot[i] + delta_dot[i])
    u_f = -dot(phi_f, estimate)
    for i in range(n):
        P_hat[i] = P_hat[i] + dt * P_hat_dot[i]
        phi_f[i] = a * phi_f[i] + b * phi[i]
    m[0] = a * e_f + b * e
    return u, u_f, e_f
