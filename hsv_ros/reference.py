"""Reference generator: second-order prefilters and the altitude-to-FPA law (3).

The raw step targets ``V_cmd``, ``h_cmd`` pass through second-order prefilters
that give ``V_c, V_c'`` and ``h_c, h_c'``. The FPA command is (3):

    gamma_c = -arctan(k_h e_h + k_i I),   e_h = h - h_c,   I = ∫ e_h dt,

and its analytic derivative, with ``e_h' = V sin(gamma) - h_c'``:

    gamma_c' = -(k_h e_h' + k_i e_h) / (1 + (k_h e_h + k_i I)^2).

The integral ``I`` is advanced with the rectangle rule (the value at ``t_k`` uses
errors up to ``t_{k-1}``), consistent with the zero-order hold of the loop.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from hsv_ros.filters import second_order
from hsv_ros.parameters import require_positive
from hsv_ros.plant import PlantState


@dataclass(frozen=True)
class ReferenceParams:
    """Gains of (3) and prefilter settings."""

    k_h: float = 1.1437e-4  #: 1/m
    k_i: float = 2.6687e-5  #: 1/(m s)
    V_wn: float = 0.1  #: velocity prefilter natural frequency, rad/s
    V_zeta: float = 0.9
    h_wn: float = 0.05  #: altitude prefilter natural frequency, rad/s
    h_zeta: float = 0.9

    def __post_init__(self) -> None:
        require_positive(self, 'reference')


@dataclass(frozen=True)
class Reference:
    """What the reference generator publishes on ``/hsv/reference``."""

    t: float
    V_c: float
    V_c_dot: float
    h_c: float
    h_c_dot: float
    gamma_c: float
    gamma_c_dot: float


class ReferenceGenerator:
    """Prefilters plus (3), stepped once per control period with explicit state."""

    def __init__(self, params: ReferenceParams, dt: float) -> None:
        self.params = params
        self.dt = dt
        self.V_filter = second_order(params.V_wn, params.V_zeta, dt)
        self.h_filter = second_order(params.h_wn, params.h_zeta, dt)
        self.V_cmd = 0.0
        self.h_cmd = 0.0
        self.integral = 0.0

    def reset(self, V0: float, h0: float) -> None:
        """Prefilters at rest at the initial ``V0``, ``h0``; targets equal to them."""
        self.V_filter.reset(V0)
        self.h_filter.reset(h0)
        self.V_cmd, self.h_cmd = V0, h0
        self.integral = 0.0

    def set_targets(self, V_cmd: float, h_cmd: float) -> None:
        """New raw step targets (before the prefilter)."""
        self.V_cmd, self.h_cmd = V_cmd, h_cmd

    def step(self, state: PlantState) -> Reference:
        """Reference at ``state.t``, then advance the prefilters and the integral."""
        p = self.params
        V_c, V_c_dot = self.V_filter.x
        h_c, h_c_dot = self.h_filter.x
        e_h = state.h - h_c
        e_h_dot = state.V * math.sin(state.gamma) - h_c_dot
        s = p.k_h * e_h + p.k_i * self.integral
        gamma_c = -math.atan(s)
        gamma_c_dot = -(p.k_h * e_h_dot + p.k_i * e_h) / (1.0 + s * s)
        ref = Reference(state.t, float(V_c), float(V_c_dot), float(h_c), float(h_c_dot), gamma_c, gamma_c_dot)
        self.integral += self.dt * e_h
        self.V_filter.advance(self.V_cmd)
        self.h_filter.advance(self.h_cmd)
        return ref
