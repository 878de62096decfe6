"""The filtered I&I adaptive module shared by the three adaptive loops.

Each adaptive loop of Section 3 has the error dynamics

    e' = b (u + Phi^T P) - k e - c_phys,        b > 0 unknown, P unknown,

and the same construction (velocity: (4)-(19); FPA step 1: (20)-(34); FPA step
3: (43)-(55)). With the first-order filters (5)-(7) (pole ``lambda``)

    e_f' = -lambda e_f + e,   Phi_f' = -lambda Phi_f + Phi,   u_f' = -lambda u_f + u,

the estimate ``P_hat + delta`` with ``delta = r Phi_f e_f`` (the choice (17):
``d delta / d e_f = r Phi_f``), the filtered control (12)

    u_f = -Phi_f^T (P_hat + delta),

and the update law (15)/(30)/(51)

    P_hat' = r (k e_f + c) Phi_f - r e_f Phi_f'
           = r [(k e_f + c + lambda e_f) Phi_f - e_f Phi],

the estimation error ``Z = P_hat + delta - P`` obeys (18)/(33)/(54):
``Z' = -r b Phi_f Phi_f^T Z`` (+ the coupling term of step 1). Here ``c`` is the
coupling signal the update law compensates: 0 for the velocity loop and step 1,
``theta~_f`` for step 3 (the ``+ theta~_f`` of (51)).

The control actually applied follows from ``u = u_f' + lambda u_f``. Expanding
``u_f'`` with the filter equations and the update law (re-derived here):

    u = -Phi^T (P_hat + delta) - r (Phi_f^T Phi_f) [k e_f + c + (-lambda e_f + e)].

For the velocity loop (``c = 0``) this is the paper's (19). For step 1 the paper's
(34) prints ``Phi_gamma`` where the derivation gives ``Phi_gamma_f`` in the second
term (a typo); for step 3 the paper's (55) drops the ``c = theta~_f`` term that
the update law (51) carries. Both are corrected here.

Saturation-aware adaptation (an addition, off unless the caller passes a
saturation side; docs/design.md): while the loop's actuator sits at a limit, the
part of the update that would move ``u`` further into that limit is removed,

    P_hat' <- P_hat' - (Phi^T P_hat' / Phi^T Phi) Phi   when  s (-Phi^T P_hat') > 0,

``s = +1`` (upper limit) or ``-1`` (lower). ``-Phi^T P_hat'`` is the rate at which
the update moves the ``-Phi^T P_hat`` term of ``u``; the projection keeps every
component of the update orthogonal to ``Phi`` (learning that does not push the
command) and stops only the windup. ``u`` is recovered with the update actually
applied (``u_f' = ... - Phi_f^T P_hat'``), so ``u = u_f' + lambda u_f`` still holds.

Discretisation (control period ``T``, zero-order hold): the control uses the
states at ``t_k``; then the filters advance exactly under the hold
(:func:`~hsv_ros.filters.first_order_lag`'s ``a``, ``b``) and ``P_hat`` with one
explicit-Euler step of the update law.

A module of ``n`` parameters keeps ``1 + 2 n`` numbers in its controller's state
vector: ``e_f``, then ``Phi_f`` (``n``), then ``P_hat`` (``n``) (:func:`module_size`);
:func:`module_step` takes that slice and is compiled (:mod:`hsv_ros.jit`). No size or offset is passed
as a number: numba compiles a function anew for each constant integer argument its callers pass (three
loops, three copies of the step, ~3 s of a first compile).
"""
from __future__ import annotations

import numpy as np

from hsv_ros.jit import jit, local_array

#: The most parameters a module may have: its scratch vectors are on the stack (the compiled core makes
#: no heap arrays, :func:`hsv_ros.jit.jit`); the pitch-rate loop has seven.
MAX_PARAMETERS = 32


def module_size(n: int) -> int:
    """Entries of a module of ``n`` parameters in the state vector: ``e_f``, ``Phi_f``, ``P_hat``."""
    return 1 + 2 * n


@jit()
def dot(a: np.ndarray, b: np.ndarray) -> float:
    """``sum_i a[i] b[i]``, added in index order."""
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@jit()
def module_step(m: np.ndarray, k: float, r: float, lam: float, a: float, b: float, dt: float,
                e: float, phi: np.ndarray, c: float, saturation: int,
                estimate: np.ndarray) -> tuple[float, float, float]:
    """Control at ``t_k`` from error ``e``, regressor ``phi`` and coupling ``c``; then advance.

    :param m: the module's ``[e_f, Phi_f, P_hat]`` (its slice of the controller's state vector); ``n``, the
        number of parameters, is the length of ``phi``.
    :param k: error-dynamics gain ``k > 0``; ``r``: adaptation gain ``r > 0``; ``lam``: regressor-filter
        pole; ``a``, ``b``: that filter discretised; ``dt``: control period.
    :param saturation: ``+1``/``-1`` while the loop's actuator sits at its upper/lower
        limit (the sign of ``u`` that pushes into it), ``0`` otherwise or for the paper's law.
    :param estimate: receives ``P_hat + delta`` at ``t_k``.
    :return: ``(u, u_f, e_f)``: the recovered and the filtered stabilising signal, the filtered error at ``t_k``.
    """
    n = phi.shape[0]
    e_f = m[0]
    phi_f = m[1:1 + n]
    P_hat = m[1 + n:1 + 2 * n]
    for i in range(n):
        estimate[i] = P_hat[i] + r * e_f * phi_f[i]
    e_f_dot = -lam * e_f + e
    u = -dot(phi, estimate) - r * dot(phi_f, phi_f) * (k * e_f + c + e_f_dot)
    u_f = -dot(phi_f, estimate)
    if n > MAX_PARAMETERS:
        raise ValueError('module_step: more parameters than MAX_PARAMETERS')
    P_hat_dot = local_array(MAX_PARAMETERS)[:n]
    for i in range(n):
        P_hat_dot[i] = r * ((k * e_f + c + lam * e_f) * phi_f[i] - e_f * phi[i])
    if saturation != 0:
        toward = -dot(phi, P_hat_dot)
        if saturation * toward > 0.0:
            scale = toward / dot(phi, phi)
            removed = local_array(MAX_PARAMETERS)[:n]
            for i in range(n):
                removed[i] = scale * phi[i]
                P_hat_dot[i] = P_hat_dot[i] + removed[i]
            u -= dot(phi_f, removed)  # keeps u = u_f' + lambda u_f with the update applied
    for i in range(n):
        P_hat[i] = P_hat[i] + dt * P_hat_dot[i]
        phi_f[i] = a * phi_f[i] + b * phi[i]
    m[0] = a * e_f + b * e
    return u, u_f, e_f
