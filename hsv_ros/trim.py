"""Level-flight trim and linearisation of the vehicle model (1)-(2).

Trim: find ``alpha, beta, delta_e`` such that ``V' = gamma' = Q' = 0`` with
``gamma = Q = 0`` at a given ``V, h``. Linearisation: central-difference Jacobian
of (1) in the coordinates ``[V, gamma, h, alpha, Q]`` with the inputs held at trim.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from hsv_ros.vehicle import Vehicle


@dataclass(frozen=True)
class Trim:
    """A level-flight trim point."""

    V: float
    h: float
    alpha: float
    beta: float
    delta_e: float

    def state(self) -> list[float]:
        """Rigid-body state ``[V, gamma, h, theta, Q]`` at trim."""
        return [self.V, 0.0, self.h, self.alpha, 0.0]


def trim(vehicle: Vehicle, V: float, h: float, guess: tuple[float, float, float] = (0.03, 0.2, 0.0)) -> Trim:
    """Solve for level-flight trim at speed ``V`` (m/s) and altitude ``h`` (m).

    :raises RuntimeError: if the solver does not converge.
    """

    def residual(z: np.ndarray) -> list[float]:
        alpha, beta, delta_e = z
        d = vehicle.derivatives([V, 0.0, h, alpha, 0.0], delta_e, beta)
        return [d[0], d[1], d[4]]

    sol = root(residual, np.asarray(guess, dtype=float), method='hybr', options={'xtol': 1e-13})
    if np.max(np.abs(residual(sol.x))) > 1e-10:
        raise RuntimeError(f'trim did not converge at V={V}, h={h}: {sol.message}')
    alpha, beta, delta_e = (float(v) for v in sol.x)
    return Trim(V=V, h=h, alpha=alpha, beta=beta, delta_e=delta_e)


def linearise(vehicle: Vehicle, point: Trim) -> np.ndarray:
    """State matrix ``A = df/dx`` at ``point`` for ``x = [V, gamma, h, alpha, Q]``."""

    def f(z: np.ndarray) -> np.ndarray:
        v, gamma, h, alpha, q = z
        d = vehicle.derivatives([v, gamma, h, alpha + gamma, q], point.delta_e, point.beta)
        return np.array([d[0], d[1], d[2], d[3] - d[1], d[4]])

    z0 = np.array([point.V, 0.0, point.h, point.alpha, 0.0])
    steps = np.array([1e-3, 1e-7, 1e-2, 1e-7, 1e-7])
    a = np.empty((5, 5))
    for j, step in enumerate(steps):
        dz = np.zeros(5)
        dz[j] = step
        a[:, j] = (f(z0 + dz) - f(z0 - dz)) / (2.0 * step)
    return a
