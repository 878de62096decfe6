"""Winged-cone longitudinal vehicle: data, forces and equations of motion (1)-(2).

SI units throughout; angles in rad. The configuration data are those of Xu,
Mirmirani and Ioannou (2004), as collected in ``shared/MODEL.md``. The equations
are the round-Earth form of the paper's (1): gravity ``mu / r^2`` and the
centrifugal term ``V^2 / r`` with ``r = R_E + h`` (the paper prints ``gamma^2``
for ``r^2`` in the first line, a typo).

The rigid-body state is ``x = [V, gamma, h, theta, Q]``; the angle of attack is
``alpha = theta - gamma``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

SLUG = 14.5939029  # kg
FOOT = 0.3048  # m

#: Index of each rigid-body state in ``x``.
V, GAMMA, H, THETA, Q = range(5)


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

    def density(self, h: float) -> float:
        """Exponential atmosphere ``rho(h) = rho0 exp(-h / h_scale)``, kg/m^3."""
        return self.rho0 * math.exp(-h / self.h_scale)

    def dynamic_pressure(self, V: float, h: float) -> float:
        """``qbar = rho(h) V^2 / 2``, Pa."""
        return 0.5 * self.density(h) * V * V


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

    def C_T(self, beta: float) -> float:
        """Piecewise thrust coefficient."""
        if beta < 1.0:
            return self.C_Tb * beta
        return self.C_T0_hi + self.C_Tb_hi * beta

    def C_L(self, alpha: float) -> float:
        return self.C_La * alpha

    def C_D(self, alpha: float) -> float:
        return (self.C_Da2 * alpha + self.C_Da) * alpha + self.C_D0

    def C_M(self, alpha: float, Q: float, V: float, delta_e: float, cbar: float) -> float:
        """Total pitching-moment coefficient ``C_M(alpha) + C_M(Q) + C_M(delta_e)``."""
        cm_alpha = (self.C_Ma2 * alpha + self.C_Ma) * alpha + self.C_M0
        cm_q = cbar / (2.0 * V) * Q * ((self.C_MQa2 * alpha + self.C_MQa) * alpha + self.C_MQ0)
        return cm_alpha + cm_q + self.c_e * (delta_e - alpha)


NOMINAL = Coefficients()


@dataclass(frozen=True)
class Vehicle:
    """The winged-cone vehicle: constants plus (possibly perturbed) coefficients."""

    constants: VehicleConstants = VehicleConstants()
    coefficients: Coefficients = NOMINAL

    def derivatives(self, x: list[float] | tuple[float, ...], delta_e: float, beta: float) -> list[float]:
        """Right-hand side of (1): ``[V', gamma', h', theta', Q']``.

        :param x: rigid-body state ``[V, gamma, h, theta, Q]``.
        :param delta_e: elevator deflection (actuator output), rad.
        :param beta: fuel equivalence ratio (actuator output).
        """
        c, k = self.constants, self.coefficients
        v, gamma, h, theta, q = x
        alpha = theta - gamma
        r = c.R_E + h
        qbar_s = c.dynamic_pressure(v, h) * c.S
        lift = qbar_s * k.C_L(alpha)
        drag = qbar_s * k.C_D(alpha)
        thrust = qbar_s * k.C_T(beta)
        moment = qbar_s * c.cbar * k.C_M(alpha, q, v, delta_e, c.cbar)
        sin_g, cos_g = math.sin(gamma), math.cos(gamma)
        return [
            (thrust * math.cos(alpha) - drag) / c.mass - c.mu * sin_g / (r * r),
            (lift + thrust * math.sin(alpha)) / (c.mass * v) - (c.mu - v * v * r) * cos_g / (v * r * r),
            v * sin_g,
            q,
            moment / c.Iyy,
        ]
