"""Linear filters discretised exactly under a zero-order hold.

Every linear filter of the design (regressor filters (5)-(7), (21)-(24),
(36)-(38), (44)-(45), the second-order prefilter and the command filter on
``theta_c``) is ``x' = A x + B u`` with ``u`` held over one control period
``T``; its exact discretisation is ``x_{k+1} = Ad x_k + Bd u_k`` with
``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] T)``.

The discretisation runs once, in Python (:func:`zoh` and the constructors
below, which return ``(Ad, Bd)``); the compiled steps (:func:`advance`) read
``Ad`` row-major and ``Bd`` from the parameter vector of the piece that owns the
filter, and its state from that piece's state vector.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from hsv_ros.jit import jit, local_array

#: The highest filter order :func:`advance` keeps its scratch vector on the stack for (the command filter's 3).
MAX_ORDER = 4


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x' = A x + B u``.

    Remembered per ``(A, B, T)``: the runs of a campaign share their filters, and ``expm``
    costs 0.1-15 ms a call here (more than a whole 200 s run of the compiled loop on a busy machine).

    :param b: shape ``(n,)`` for a single input (then ``Bd`` has that shape too) or ``(n, m)``.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ad, bd = _zoh(a.tobytes(), a.shape, b.tobytes(), b.shape, float(dt))
    return ad.copy(), bd.copy()


@functools.lru_cache(maxsize=4096)
def _zoh(a_bytes: bytes, a_shape: tuple[int, ...], b_bytes: bytes, b_shape: tuple[int, ...],
         dt: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.linalg import expm  # here: scipy.linalg costs a quarter of a second to import
    a = np.frombuffer(a_bytes).reshape(a_shape)
    b = np.frombuffer(b_bytes).reshape(b_shape)
    n = a.shape[0]
    b2 = b.reshape(n, -1)
    m = np.zeros((n + b2.shape[1], n + b2.shape[1]))
    m[:n, :n] = a
    m[:n, n:] = b2
    e = expm(m * dt)
    return e[:n, :n], e[:n, n:].reshape(b.shape)


def first_order_lag(lam: float, dt: float) -> tuple[float, float]:
    """``x' = -lambda x + u`` discretised: ``x <- a x + b u``; returns ``(a, b)``.

    :param lam: filter pole ``lambda > 0``, rad/s.
    :param dt: control period, s.
    """
    if not (lam > 0 and dt > 0):
        raise ValueError(f'first-order filter needs lambda > 0 and dt > 0 (got {lam}, {dt})')
    return math.exp(-lam * dt), -math.expm1(-lam * dt) / lam


def second_order_model(wn: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of ``y'' = -2 zeta wn y' - wn^2 (y - u)`` with state ``[y, y']``."""
    if not (wn > 0 and zeta > 0):
        raise ValueError(f'second-order filter needs wn > 0 and zeta > 0 (got {wn}, {zeta})')
    return np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]]), np.array([0.0, wn * wn])


def second_order(wn: float, zeta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad, Bd)`` of ``y'' = -2 zeta wn y' - wn^2 (y - u)``; state ``[y, y']``."""
    return zoh(*second_order_model(wn, zeta), dt)


def binomial_third_order(wn: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Ad, Bd)`` of ``Y/U = wn^3 / (s + wn)^3``; state ``[y, y', y'']`` (a command filter)."""
    if not wn > 0:
        raise ValueError(f'command filter needs wn > 0 (got {wn})')
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-wn**3, -3.0 * wn**2, -3.0 * wn]])
    return zoh(a, np.array([0.0, 0.0, wn**3]), dt)


@jit(inline=True)
def advance(x: np.ndarray, ad: np.ndarray, bd: np.ndarray, u: float) -> None:
    """``x <- Ad x + Bd u`` in place (``x`` of ``n <= MAX_ORDER`` states, ``ad`` the ``n x n`` matrix row-major)."""
    n = x.shape[0]
    if n > MAX_ORDER:
        raise ValueError('filters.advance: more states than MAX_ORDER')
    new = local_array(MAX_ORDER)[:n]
    for i in range(n):
        acc = ad[i * n] * x[0]
        for j in range(1, n):
            acc += ad[i * n + j] * x[j]
        new[i] = acc + bd[i] * u
    for i in range(n):  # an element loop: a slice assignment compiles numba's shape-mismatch message (~2 s)
        x[i] = new[i]
