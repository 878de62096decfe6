"""Reference generator: second-order prefilters and the altitude-to-FPA law (3).

The raw step targets ``V_cmd``, ``h_cmd`` pass through second-order prefilters
that give ``V_c, V_c'`` and ``h_c, h_c'``. The FPA command is (3):

    gamma_c = -arctan(k_h e_h + k_i I),   e_h = h - h_c,   I = ∫ e_h dt,

and its analytic derivative, with ``e_h' = V sin(gamma) - h_c'``:

    gamma_c' = -(k_h e_h' + k_i e_h) / (1 + (k_h e_h + k_i I)^2).

The integral ``I`` is advanced with the rectangle rule (the value at ``t_k`` uses
errors up to ``t_{k-1}``), consistent with the zero-order hold of the loop.

Two additions to the paper, each off in :class:`ReferenceOptions` by default
(docs/design.md derives them):

- bumpless start: the generator starts from the vehicle's state, not at rest:
  ``h_c(0) = h0``, ``h_c'(0) = V0 sin(gamma0)`` and ``I(0) = -tan(gamma0) / k_i``, so
  that (3) gives ``gamma_c(0) = gamma0`` and ``gamma_c'(0) = 0``: engaging in
  non-level flight is no step in ``gamma_c``. ``V_c(0) = V0``; ``V_c'(0) = 0``
  because ``V'`` needs the (unknown) aerodynamics. The initial climb rate is not
  handed to the altitude prefilter (its slow mode, ``zeta wn = 0.045`` 1/s, would
  still hold 0.24 m of a 46 m/s start at 200 s) but to an engagement transient of
  its own, ``h_c = h_f + e`` with ``e'' = -2 w e' - w^2 e``, ``e(0) = 0``,
  ``e'(0) = V0 sin(gamma0)`` (critically damped at ``w = bumpless_wn``): the
  bumpless-transfer idea of a mismatch at engagement that decays on its own
  time scale, not the command's (Graebe and Ahlen, "Dynamic transfer among
  alternative controllers and its relation to antiwindup controller design",
  IEEE TCST 4(1), 1996). The prefilter starts at rest at ``h0`` as in the paper.
- reference governor (:mod:`hsv_ros.governor`): while the engine (elevator) sits
  at a limit and the vehicle lags the velocity (altitude) reference in the
  direction the limit forbids, that prefilter waits for the vehicle, and the
  integral of (3) stops (conditional integration) while the altitude one waits.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hsv_ros.actuators import ActuatorLimits
from hsv_ros.filters import second_order
from hsv_ros.governor import GovernedPrefilter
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
class ReferenceOptions:
    """The additions to the paper's generator; the defaults are the paper's (all off)."""

    bumpless_start: bool = False
    governor: bool = False
    governor_gain: float = 1.0  #: CRM feedback l while governed, 1/s
    bumpless_wn: float = 0.07  #: engagement transient's frequency (critically damped), rad/s
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)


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
    V_governed: float = 0.0  #: 1 while the velocity prefilter waits for the vehicle, else 0
    h_governed: float = 0.0  #: 1 while the altitude prefilter waits for the vehicle, else 0


class ReferenceGenerator:
    """Prefilters plus (3), stepped once per control period with explicit state."""

    def __init__(self, params: ReferenceParams, dt: float, options: ReferenceOptions = ReferenceOptions()) -> None:
        self.params = params
        self.options = options
        self.dt = dt
        self.V_filter = GovernedPrefilter(params.V_wn, params.V_zeta, options.governor_gain, dt)
        self.h_filter = GovernedPrefilter(params.h_wn, params.h_zeta, options.governor_gain, dt)
        self.engagement = second_order(options.bumpless_wn, 1.0, dt)  #: ``[e, e']``, zero-input
        self.V_cmd = 0.0
        self.h_cmd = 0.0
        self.integral = 0.0

    def reset(self, s0: PlantState) -> None:
        """Start at the vehicle's state ``s0``; targets equal to its ``V``, ``h``.

        The paper's start: prefilters at rest at ``V0``, ``h0`` and ``I = 0``. With
        ``bumpless_start``: the engagement transient at ``[0, V0 sin(gamma0)]`` (so
        ``h_c' = V0 sin(gamma0)``) and ``I = -tan(gamma0) / k_i``.
        """
        bumpless = self.options.bumpless_start
        self.V_filter.reset(s0.V)
        self.h_filter.reset(s0.h)
        self.engagement.x = np.array([0.0, s0.V * math.sin(s0.gamma) if bumpless else 0.0])
        self.V_cmd, self.h_cmd = s0.V, s0.h
        self.integral = -math.tan(s0.gamma) / self.params.k_i if bumpless else 0.0

    def set_targets(self, V_cmd: float, h_cmd: float) -> None:
        """New raw step targets (before the prefilter)."""
        self.V_cmd, self.h_cmd = V_cmd, h_cmd

    def _governed(self, state: PlantState) -> tuple[bool, bool]:
        """Whether the velocity and the altitude prefilter wait for the vehicle at this step."""
        if not self.options.governor:
            return False, False
        engine, elevator = self.options.limits.saturation(state.delta_e, state.beta)
        V_lag = self.V_filter.filter.x[0] - state.V
        h_lag = self.h_filter.filter.x[0] + self.engagement.x[0] - state.h
        return engine * V_lag > 0.0, elevator * h_lag > 0.0

    def step(self, state: PlantState) -> Reference:
        """Reference at ``state.t``, then advance the prefilters and the integral."""
        p = self.params
        V_gov, h_gov = self._governed(state)
        V_c, V_c_dot = self.V_filter.output(state.V, V_gov)
        e, e_dot = (float(v) for v in self.engagement.x)
        h_f, h_f_dot = self.h_filter.output(state.h - e, h_gov)  # the prefilter waits for h less e
        h_c, h_c_dot = h_f + e, h_f_dot + e_dot
        e_h = state.h - h_c
        e_h_dot = state.V * math.sin(state.gamma) - h_c_dot
        s = p.k_h * e_h + p.k_i * self.integral
        gamma_c = -math.atan(s)
        gamma_c_dot = -(p.k_h * e_h_dot + p.k_i * (0.0 if h_gov else e_h)) / (1.0 + s * s)
        ref = Reference(state.t, V_c, V_c_dot, h_c, h_c_dot, gamma_c, gamma_c_dot, float(V_gov), float(h_gov))
        if not h_gov:
            self.integral += self.dt * e_h
        self.V_filter.advance(self.V_cmd, state.V, V_gov)
        self.h_filter.advance(self.h_cmd, state.h - e, h_gov)
        self.engagement.advance(0.0)
        return ref
