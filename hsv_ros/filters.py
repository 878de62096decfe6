"""Linear filters discretised exactly under a zero-order hold.

Every linear filter of the design (regressor filters (5)-(7), (21)-(24),
(36)-(38), (44)-(45), the second-order prefilter and the command filter on
``theta_c``) is ``x' = A x + B u`` with ``u`` held over one control period
``T``; its exact discretisation is ``x_{k+1} = Ad x_k + Bd u_k`` with
``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] T)``.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x' = A x + B u``.

    :param b: shape ``(n,)`` for a single input (then ``Bd`` has that shape too) or ``(n, m)``.
    """
    n = a.shape[0]
    b2 = b.reshape(n, -1)
    m = np.zeros((n + b2.shape[1], n + b2.shape[1]))
    m[:n, :n] = a
    m[:n, n:] = b2
    e = expm(m * dt)
    return e[:n, :n], e[:n, n:].reshape(b.shape)


class FirstOrderLag:
    """``x' = -lambda x + u`` for a scalar or vector ``x``: ``x <- a x + b u``.

    :param lam: filter pole ``lambda > 0``, rad/s.
    :param dt: control period, s.
    """

    def __init__(self, lam: float, dt: float) -> None:
        if not (lam > 0 and dt > 0):
            raise ValueError(f'first-order filter needs lambda > 0 and dt > 0 (got {lam}, {dt})')
        self.a = math.exp(-lam * dt)
        self.b = -math.expm1(-lam * dt) / lam


class StateSpaceFilter:
    """A single-input linear filter with state ``x`` (derivatives of the output)."""

    def __init__(self, a: np.ndarray, b: np.ndarray, dt: float) -> None:
        self.ad, self.bd = zoh(np.asarray(a, float), np.asarray(b, float), dt)
        self.x = np.zeros(len(b))

    def reset(self, value: float) -> None:
        """Rest at ``value``: output ``value``, all derivatives zero."""
        self.x = np.zeros_like(self.x)
        self.x[0] = value

    def advance(self, u: float) -> None:
        """Move to the next sample with input ``u`` held."""
        self.x = self.ad @ self.x + self.bd * u


def second_order_model(wn: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of ``y'' = -2 zeta wn y' - wn^2 (y - u)`` with state ``[y, y']``."""
    if not (wn > 0 and zeta > 0):
        raise ValueError(f'second-order filter needs wn > 0 and zeta > 0 (got {wn}, {zeta})')
    return np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]]), np.array([0.0, wn * wn])


def second_order(wn: float, zeta: float, dt: float) -> StateSpaceFilter:
    """``y'' = -2 zeta wn y' - wn^2 (y - u)``; state ``[y, y']``."""
    return StateSpaceFilter(*second_order_model(wn, zeta), dt)


def binomial_third_order(wn: float, dt: float) -> StateSpaceFilter:
    """``Y/U = wn^3 / (s + wn)^3``; state ``[y, y', y'']`` (a command filter)."""
    if not wn > 0:
        raise ValueError(f'command filter needs wn > 0 (got {wn})')
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-wn**3, -3.0 * wn**2, -3.0 * wn]])
    return StateSpaceFilter(a, np.array([0.0, 0.0, wn**3]), dt)
