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
(:class:`~hsv_ros.filters.FirstOrderLag`) and ``P_hat`` with one explicit-Euler
step of the update law.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hsv_ros.filters import FirstOrderLag


@dataclass(frozen=True)
class ModuleOutput:
    """One step of an adaptive module at ``t_k``."""

    u: float  #: recovered stabilising signal
    u_f: float  #: filtered stabilising signal ``-Phi_f^T (P_hat + delta)``
    e_f: float  #: filtered error at ``t_k``
    estimate: np.ndarray  #: ``P_hat + delta`` at ``t_k``


class IIModule:
    """Filtered I&I estimator and control module with explicit state.

    :param size: number of unknown parameters (length of ``Phi``).
    :param k: error-dynamics gain ``k > 0``.
    :param r: adaptation gain ``r > 0``.
    :param lam: regressor-filter pole ``lambda > 0``, rad/s.
    :param dt: control period, s.
    """

    def __init__(self, size: int, k: float, r: float, lam: float, dt: float) -> None:
        if not (k > 0 and r > 0):
            raise ValueError(f'I&I module gains must be positive (k={k}, r={r})')
        self.k, self.r, self.lam, self.dt = k, r, lam, dt
        self.lag = FirstOrderLag(lam, dt)
        self.e_f = 0.0
        self.phi_f = np.zeros(size)
        self.P_hat = np.zeros(size)

    def step(self, e: float, phi: np.ndarray, c: float = 0.0, saturation: int = 0) -> ModuleOutput:
        """Control at ``t_k`` from error ``e``, regressor ``phi`` and coupling ``c``; then advance.

        :param saturation: ``+1``/``-1`` while the loop's actuator sits at its upper/lower
            limit (the sign of ``u`` that pushes into it), ``0`` otherwise or for the paper's law.
        """
        k, r, lam = self.k, self.r, self.lam
        e_f, phi_f = self.e_f, self.phi_f
        estimate = self.P_hat + r * e_f * phi_f
        e_f_dot = -lam * e_f + e
        phi_f_sq = float(phi_f @ phi_f)
        u = -float(phi @ estimate) - r * phi_f_sq * (k * e_f + c + e_f_dot)
        u_f = -float(phi_f @ estimate)
        P_hat_dot = r * ((k * e_f + c + lam * e_f) * phi_f - e_f * phi)
        if saturation:
            toward = -float(phi @ P_hat_dot)
            if saturation * toward > 0.0:
                removed = (toward / float(phi @ phi)) * phi
                P_hat_dot = P_hat_dot + removed
                u -= float(phi_f @ removed)  # keeps u = u_f' + lambda u_f with the update applied
        self.P_hat = self.P_hat + self.dt * P_hat_dot
        self.e_f = self.lag.a * e_f + self.lag.b * e
        self.phi_f = self.lag.a * phi_f + self.lag.b * phi
        return ModuleOutput(u=u, u_f=u_f, e_f=e_f, estimate=estimate)
