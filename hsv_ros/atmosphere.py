"""The air the plant flies in beyond the standard exponential atmosphere: dispersion, a gust, turbulence.

- Density dispersion: the plant's ``rho0`` and scale height times ``density_factor`` and
  ``scale_height_factor`` (:func:`constants`); the controller keeps the nominal atmosphere.
- A 1-cosine vertical gust (MIL-F-8785C sec. 3.7.2.3, the discrete gust with ``d_m = L / 2``):
  ``w(x) = (A / 2) (1 - cos(2 pi x / L))`` for ``0 <= x <= L``, ``x = V0 (t - t_onset)`` the
  distance flown into it (at the initial speed: V changes by about 2 % over a run).
- Dryden vertical turbulence (MIL-F-8785C sec. 3.7.2.1, MIL-HDBK-1797 sec. 4.9.1), the
  spectrum ``Phi_w(Omega) = sigma_w^2 (L_w / pi) (1 + 3 (L_w Omega)^2) / (1 + (L_w Omega)^2)^2``
  of the spatial frequency ``Omega``, i.e. the shaping filter
  ``H_w(s) = sigma_w sqrt(L_w / (pi V)) (1 + sqrt(3) (L_w / V) s) / (1 + (L_w / V) s)^2``
  at the vehicle's speed ``V`` (``V0``) and altitude (``L_w`` = 1750 ft above 2000 ft), whose
  autocorrelation is ``R_w(xi) = sigma_w^2 exp(-xi / L_w) (1 - xi / (2 L_w))``, ``xi = V tau``.
  The filter is discretised exactly at the control period (the sampled sequence has the
  continuous process's covariance at every lag, :func:`dryden`), driven by seeded standard
  normals (``default_rng(turbulence_seed)``) and started from its stationary distribution.

Both winds add up to one vertical wind per period (:func:`vertical_wind`), generated before the
run so that every engine flies the same numbers; it enters the plant as ``alpha += w / V``
(:func:`hsv_ros.vehicle.derivatives`), held over each period (:mod:`hsv_ros.environment`).
"""
from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from hsv_ros.parameters import PLANT, ParamSpec, table
from hsv_ros.vehicle import VehicleConstants

if TYPE_CHECKING:
    from hsv_ros.parameters import Values


def constants(c: Values) -> VehicleConstants:
    """The plant's constants with the dispersed density."""
    nominal = VehicleConstants()
    if c.density_factor == 1.0 and c.scale_height_factor == 1.0:
        return nominal
    return replace(nominal, rho0=nominal.rho0 * c.density_factor, h_scale=nominal.h_scale * c.scale_height_factor)


def one_minus_cosine(t: np.ndarray, amplitude: float, onset: float, length: float, speed: float) -> np.ndarray:
    """The 1-cosine gust at the times ``t`` (module docstring), m/s."""
    x = speed * (t - onset)
    inside = (x >= 0.0) & (x <= length)
    return np.where(inside, 0.5 * amplitude * (1.0 - np.cos(2.0 * math.pi * x / length)), 0.0)


def dryden_filter(sigma: float, length: float, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of a state-space form of ``H_w`` (module docstring) for a unit-intensity white noise.

    ``H_w(s) = K (1 + a s) / (1 + b s)^2`` with ``b = L / V``, ``a = sqrt(3) b``, ``K = sigma sqrt(L / (pi V))``:
    controllable canonical form of ``(K / b^2) (a s + 1) / (s^2 + (2 / b) s + 1 / b^2)``. :func:`dryden` scales
    its white noise so that the output variance is ``sigma^2``, whatever the spectral convention.
    """
    b = length / speed
    a = math.sqrt(3.0) * b
    k = sigma * math.sqrt(length / (math.pi * speed))
    A = np.array([[0.0, 1.0], [-1.0 / b**2, -2.0 / b]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[k / b**2, k * a / b**2]])
    return A, B, C


def dryden(sigma: float, length: float, speed: float, dt: float, n: int, seed: int) -> np.ndarray:
    """``n`` samples, ``dt`` apart, of Dryden vertical turbulence (m/s), exactly discretised.

    The white-noise intensity ``q`` makes the stationary variance ``C P C^T = sigma^2`` (``P`` from the
    continuous Lyapunov equation ``A P + P A^T + q B B^T = 0``); the discrete transition is ``exp(A dt)``
    and the process-noise covariance ``Q_d = int_0^dt exp(A s) q B B^T exp(A^T s) ds`` (Van Loan, IEEE TAC
    23(3), 1978), so the samples have the continuous process's covariance at every lag.
    """
    if sigma == 0.0 or n == 0:
        return np.zeros(n)
    import scipy.linalg  # here: a quarter of a second to import, for runs with turbulence only
    A, B, C = dryden_filter(sigma, length, speed)
    P1 = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    q = sigma**2 / float((C @ P1 @ C.T)[0, 0])
    m = np.zeros((4, 4))
    m[:2, :2], m[:2, 2:], m[2:, 2:] = -A * dt, q * (B @ B.T) * dt, A.T * dt
    e = scipy.linalg.expm(m)
    phi = e[2:, 2:].T
    qd = phi @ e[:2, 2:]
    chol_d = np.linalg.cholesky(0.5 * (qd + qd.T))
    chol_0 = np.linalg.cholesky(q * P1)
    rng = np.random.default_rng(seed)
    xi = rng.standard_normal((n, 2))
    x = chol_0 @ xi[0]
    out = np.empty(n)
    c = C[0]
    for k in range(n):
        out[k] = c @ x
        if k + 1 < n:
            x = phi @ x + chol_d @ xi[k + 1]
    return out


def dryden_autocorrelation(lag_s: np.ndarray, sigma: float, length: float, speed: float) -> np.ndarray:
    """``R_w(V tau) = sigma^2 exp(-xi / L) (1 - xi / (2 L))``, ``xi = V |tau|`` (module docstring)."""
    xi = speed * np.abs(lag_s)
    return sigma**2 * np.exp(-xi / length) * (1.0 - xi / (2.0 * length))  # type: ignore[no-any-return]


def dryden_spectrum(omega: np.ndarray, sigma: float, length: float, speed: float) -> np.ndarray:
    """One-sided PSD of ``w`` in time, ``Phi_w(omega / V) / V`` ((m/s)^2 per rad/s; its integral over
    ``omega >= 0`` is ``sigma^2``)."""
    big_omega = omega / speed
    lo = length * big_omega
    return sigma**2 * (length / math.pi) * (1.0 + 3.0 * lo**2) / (1.0 + lo**2) ** 2 / speed


def vertical_wind(c: Values, steps: int | None = None) -> np.ndarray:
    """The vertical wind of every period of a run (gust plus turbulence), empty in still air."""
    n = c.step_count + 1 if steps is None else steps
    if c.gust_amplitude == 0.0 and c.turbulence_sigma_w == 0.0:
        return np.zeros(0)
    t = np.arange(n) * (c.control_period_ns * 1e-9)
    w = one_minus_cosine(t, c.gust_amplitude, c.gust_onset, c.gust_length, c.V0)
    turbulence = dryden(c.turbulence_sigma_w, c.turbulence_length, c.V0, c.control_period, n, c.turbulence_seed)
    return np.asarray(w + turbulence, dtype=float)


#: The parameters of the atmosphere: density dispersion, the 1-cosine gust, Dryden turbulence.
PARAMETERS = table('atmosphere', (
    ParamSpec(name='density_factor', default=1.0, section=PLANT,
              description="Atmosphere: the plant's sea-level density rho0 times this.",
              positive=True),
    ParamSpec(name='scale_height_factor', default=1.0, section=PLANT,
              description="Atmosphere: the plant's density scale height times this.",
              positive=True),
    ParamSpec(name='gust_amplitude', default=0.0, section=PLANT,
              description='Atmosphere: peak vertical wind of a 1-cosine gust (m/s, up > 0).'),
    ParamSpec(name='gust_onset', default=0.0, section=PLANT,
              description='Atmosphere: when the 1-cosine gust begins (s).',
              low=0.0),
    ParamSpec(name='gust_length', default=4590.3, section=PLANT,
              description='Atmosphere: length of the 1-cosine gust (m), flown at V0.',
              positive=True),
    ParamSpec(name='turbulence_sigma_w', default=0.0, section=PLANT,
              description='Atmosphere: Dryden vertical turbulence intensity sigma_w (m/s).',
              low=0.0),
    ParamSpec(name='turbulence_length', default=533.4, section=PLANT,
              description='Atmosphere: Dryden vertical scale length L_w (m; MIL-F-8785C above 2000 ft: 1750 ft).',
              positive=True),
    ParamSpec(name='turbulence_seed', default=0, section=PLANT,
              description="Atmosphere: seed of the turbulence's white noise.",
              low=0, high=9223372036854775807),
))
