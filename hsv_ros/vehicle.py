"""Winged-cone longitudinal vehicle: data, forces and equations of motion (1)-(2).

SI units throughout; angles in rad. The configuration data are those of Xu,
Mirmirani and Ioannou (2004), as collected in ``shared/MODEL.md``. The equations
are the round-Earth form of the paper's (1): gravity ``mu / r^2`` and the
centrifugal term ``V^2 / r`` with ``r = R_E + h`` (the paper prints ``gamma^2``
for ``r^2`` in the first line, a typo).

The rigid-body state is ``x = [V, gamma, h, theta, Q]``; the angle of attack is
``alpha = theta - gamma``. The compiled functions (:mod:`hsv_ros.jit`) take the
constants and the coefficients as float64 vectors in the order of the fields of
:class:`VehicleConstants` and :class:`Coefficients` (indices below, named as the
fields); the dataclasses build them (:meth:`VehicleConstants.array`,
:meth:`Coefficients.array`).
"""
from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields, replace

import numpy as np

from hsv_ros.jit import jit

SLUG = 14.5939029  # kg
FOOT = 0.3048  # m

#: Index of each rigid-body state in ``x``.
V, GAMMA, H, THETA, Q = range(5)
#: Index of each constant in the constants vector ``c``.
MASS, IYY, S, CBAR, MU, R_E, RHO0, H_SCALE = range(8)
#: Index of each coefficient in the coefficients vector ``k``.
(C_La, C_Da2, C_Da, C_D0, C_Tb, C_T0_hi, C_Tb_hi, C_Ma2, C_Ma, C_M0,
 C_MQa2, C_MQa, C_MQ0, c_e) = range(14)


@dataclass(frozen=True)
class VehicleConstants:
    """Mass, geometry and environment, all known to the controller."""

    mass: float = 9375.0 * SLUG  #: kg
    Iyy: float = 7.0e6 * SLUG * FOOT**2  #: kg m^2
    S: float = 3603.0 * FOOT**2  #: reference area, m^2
    cbar: float = 80.0 * FOOT  #: mean aerodynamic chord, m
    mu: float = 1.39e16 * FOOT**3  #: the model's gravitational parameter, m^3/s^2
    R_E: float = 20903500.0 * FOOT  #: Earth radius, m
    rho0: float = 0.00238 * SLUG / FOOT**3  #: sea-level density, kg/m^3
    h_scale: float = 24000.0 * FOOT  #: density scale height, m

    def array(self) -> np.ndarray:
        """The constants vector ``c`` of the compiled functions."""
        return np.array(astuple(self), dtype=float)

    def dynamic_pressure(self, V: float, h: float) -> float:
        """``qbar = rho(h) V^2 / 2``, Pa (:func:`dynamic_pressure`)."""
        return float(dynamic_pressure(V, h, self.array()))


@jit('f8(f8, f8[::1])')
def density(h: float, c: np.ndarray) -> float:
    """Exponential atmosphere ``rho(h) = rho0 exp(-h / h_scale)``, kg/m^3."""
    return c[RHO0] * math.exp(-h / c[H_SCALE])  # type: ignore[no-any-return]


@jit('f8(f8, f8, f8[::1])')
def dynamic_pressure(V: float, h: float, c: np.ndarray) -> float:
    """``qbar = rho(h) V^2 / 2``, Pa."""
    return 0.5 * density(h, c) * V * V


@dataclass(frozen=True)
class Coefficients:
    """Aerodynamic and propulsion coefficients of (2) (alpha in rad, Q in rad/s).

    ``C_T`` is the true piecewise thrust coefficient: ``C_Tb * beta`` below
    ``beta = 1`` and ``C_T0_hi + C_Tb_hi * beta`` above (continuous at 1).
    """

    C_La: float = 0.6203
    C_Da2: float = 0.6450
    C_Da: float = 0.0043378
    C_D0: float = 0.003772
    C_Tb: float = 0.02576
    C_T0_hi: float = 0.0224
    C_Tb_hi: float = 0.00336
    C_Ma2: float = -0.035
    C_Ma: float = 0.036617
    C_M0: float = 5.3261e-6
    C_MQa2: float = -6.796
    C_MQa: float = 0.3015
    C_MQ0: float = -0.2289
    c_e: float = 0.0292

    def scaled(self, factors: dict[str, float]) -> Coefficients:
        """A copy with each named coefficient multiplied by its factor."""
        names = {f.name for f in fields(self)}
        unknown = set(factors) - names
        if unknown:
            raise ValueError(f'unknown coefficient(s): {sorted(unknown)}')
        return replace(self, **{k: getattr(self, k) * f for k, f in factors.items()})

    def array(self) -> np.ndarray:
        """The coefficients vector ``k`` of the compiled functions."""
        return np.array(astuple(self), dtype=float)


NOMINAL = Coefficients()


@jit()
def thrust_coefficient(k: np.ndarray, beta: float) -> float:
    """Piecewise ``C_T(beta)`` of (2)."""
    if beta < 1.0:
        return k[C_Tb] * beta  # type: ignore[no-any-return]
    return k[C_T0_hi] + k[C_Tb_hi] * beta  # type: ignore[no-any-return]


@jit()
def lift_coefficient(k: np.ndarray, alpha: float) -> float:
    """``C_L = C_La alpha`` of (2)."""
    return k[C_La] * alpha  # type: ignore[no-any-return]


@jit()
def drag_coefficient(k: np.ndarray, alpha: float) -> float:
    """``C_D = C_Da2 alpha^2 + C_Da alpha + C_D0`` of (2)."""
    return (k[C_Da2] * alpha + k[C_Da]) * alpha + k[C_D0]  # type: ignore[no-any-return]


@jit()
def moment_coefficient(k: np.ndarray, alpha: float, Q: float, V: float, delta_e: float, cbar: float) -> float:
    """Total pitching-moment coefficient ``C_M(alpha) + C_M(Q) + C_M(delta_e)`` of (2)."""
    cm_alpha = (k[C_Ma2] * alpha + k[C_Ma]) * alpha + k[C_M0]
    cm_q = cbar / (2.0 * V) * Q * ((k[C_MQa2] * alpha + k[C_MQa]) * alpha + k[C_MQ0])
    return cm_alpha + cm_q + k[c_e] * (delta_e - alpha)  # type: ignore[no-any-return]


@jit('void(f8[::1], f8[::1], f8[::1], f8, f8, f8, f8, f8[::1])', inline=True)
def derivatives(x: np.ndarray, c: np.ndarray, k: np.ndarray, delta_e: float, beta: float, wind_w: float,
                thrust_factor: float, out: np.ndarray) -> None:
    """Right-hand side of (1) into ``out[:5]``: ``[V', gamma', h', theta', Q']``.

    :param x: rigid-body state ``[V, gamma, h, theta, Q]`` (more entries are ignored).
    :param c: constants vector; ``k``: coefficients vector.
    :param delta_e: elevator deflection the vehicle feels, rad.
    :param beta: fuel equivalence ratio (actuator output).
    :param wind_w: vertical wind, m/s (up > 0): the aerodynamic angle of attack is
        ``theta - gamma + w / V`` (small-angle form, as MIL-HDBK-1797's ``alpha_g = w_g / V``);
        forces stay in the inertial flight path's axes.
    :param thrust_factor: ``C_T`` times this (an engine fault; 1 healthy).
    """
    v, gamma, h, theta, q = x[V], x[GAMMA], x[H], x[THETA], x[Q]
    alpha = theta - gamma
    if wind_w != 0.0:
        alpha = alpha + wind_w / v
    r = c[R_E] + h
    qbar_s = dynamic_pressure(v, h, c) * c[S]
    lift = qbar_s * lift_coefficient(k, alpha)
    drag = qbar_s * drag_coefficient(k, alpha)
    thrust = qbar_s * thrust_coefficient(k, beta) * thrust_factor
    moment = qbar_s * c[CBAR] * moment_coefficient(k, alpha, q, v, delta_e, c[CBAR])
    sin_g, cos_g = math.sin(gamma), math.cos(gamma)
    out[V] = (thrust * math.cos(alpha) - drag) / c[MASS] - c[MU] * sin_g / (r * r)
    out[GAMMA] = (lift + thrust * math.sin(alpha)) / (c[MASS] * v) - (c[MU] - v * v * r) * cos_g / (v * r * r)
    out[H] = v * sin_g
    out[THETA] = q
    out[Q] = moment / c[IYY]


@dataclass(frozen=True)
class Vehicle:
    """The winged-cone vehicle: constants plus (possibly perturbed) coefficients."""

    constants: VehicleConstants = VehicleConstants()
    coefficients: Coefficients = NOMINAL

    def derivatives(self, x: list[float] | tuple[float, ...], delta_e: float, beta: float) -> list[float]:
        """Right-hand side of (1) (:func:`derivatives`): ``[V', gamma', h', theta', Q']``."""
        out = np.empty(5)
        derivatives(np.asarray(x, dtype=float), self.constants.array(), self.coefficients.array(), delta_e, beta,
                    0.0, 1.0, out)
        return [float(v) for v in out]
