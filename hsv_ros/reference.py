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
  With ``bumpless_order`` 3 the transient is ``(d/dt + w)^3 e = 0`` from
  ``[0, V0 sin(gamma0), -h_f''(0)]``, ``h_f''(0) = h_wn^2 (h_cmd - h0)``: the reference
  then also starts with no acceleration (docs/design.md section 5).
- reference governor (:mod:`hsv_ros.governor`): while the engine (elevator) sits
  at a limit and the vehicle lags the velocity (altitude) reference in the
  direction the limit forbids, that prefilter waits for the vehicle, and the
  integral of (3) stops (conditional integration) while the altitude one waits.

The step is compiled (:func:`step`, :mod:`hsv_ros.jit`) over a state vector
(prefilter states, the engagement transient, the targets and the integral; the
``X_*`` indices) and a parameter vector (gains, switches, limits and the
discretised filters; the ``P_*`` offsets); :class:`ReferenceGenerator` is the
thin shell that builds them and reads the result.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from hsv_ros import governor
from hsv_ros.actuators import ActuatorLimits, saturation_elevator, saturation_engine
from hsv_ros.filters import advance, binomial_third_order, second_order
from hsv_ros.jit import jit, ready
from hsv_ros.parameters import REFERENCE, ParamSpec, require_positive, table
from hsv_ros.plant import Y_BETA, Y_DELTA_E, Y_GAMMA, Y_H, Y_V, PlantState

#: State vector: the velocity and altitude prefilters ``[y_c, x_2]``, the engagement transient
#: ``[e, e', e'']`` (``e''`` a state of the third-order transient only), the raw targets and the integral of (3).
X_V_FILTER, X_H_FILTER, X_ENGAGEMENT, X_V_CMD, X_H_CMD, X_INTEGRAL = 0, 2, 4, 7, 8, 9
N_STATE = 10
#: Parameter vector: gains of (3), the governor switch and gain, the period, the actuator limits
#: (:meth:`~hsv_ros.actuators.ActuatorLimits.array`), the two prefilters
#: (:func:`~hsv_ros.governor.prefilter_parameters`), the engagement transient's order ``n`` and its
#: ``Ad`` (``n x n``, row-major), ``Bd`` (``n``) in room for the third order.
P_K_H, P_K_I, P_GOVERNOR, P_GOVERNOR_GAIN, P_DT, P_LIMITS = 0, 1, 2, 3, 4, 5
P_V_FILTER = 8
P_H_FILTER = P_V_FILTER + governor.N_PARAMS
P_ENGAGEMENT_ORDER = P_H_FILTER + governor.N_PARAMS
P_H_WN2 = P_ENGAGEMENT_ORDER + 1  #: the altitude prefilter's ``wn^2``: its acceleration at rest is ``wn^2 (h_cmd - h)``
P_ENGAGEMENT = P_H_WN2 + 1
N_PARAMS = P_ENGAGEMENT + 12
#: Index of each signal in the published reference (the order of :data:`hsv_ros.signals.REFERENCE`).
R_V_C, R_V_C_DOT, R_H_C, R_H_C_DOT, R_GAMMA_C, R_GAMMA_C_DOT, R_V_GOVERNED, R_H_GOVERNED = range(8)
N_REFERENCE = 8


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
    bumpless_order: int = 2  #: engagement transient's order: 2, or 3 (no pull-up asked at engagement)
    limits: ActuatorLimits = field(default_factory=ActuatorLimits)


class Reference(NamedTuple):
    """What the reference generator publishes on ``/hsv/reference`` (a named tuple, as
    :class:`~hsv_ros.plant.PlantState`)."""

    t: float
    V_c: float
    V_c_dot: float
    h_c: float
    h_c_dot: float
    gamma_c: float
    gamma_c_dot: float
    V_governed: float = 0.0  #: 1 while the velocity prefilter waits for the vehicle, else 0
    h_governed: float = 0.0  #: 1 while the altitude prefilter waits for the vehicle, else 0

    def array(self) -> np.ndarray:
        """The reference vector (signal order of ``/hsv/reference``)."""
        return np.array([self.V_c, self.V_c_dot, self.h_c, self.h_c_dot, self.gamma_c, self.gamma_c_dot,
                         self.V_governed, self.h_governed])


def parameters(params: ReferenceParams, dt: float, options: ReferenceOptions) -> np.ndarray:
    """The parameter vector of :func:`step`."""
    filters = [governor.prefilter_parameters(wn, zeta, options.governor_gain, dt)
               for wn, zeta in ((params.V_wn, params.V_zeta), (params.h_wn, params.h_zeta))]
    n = options.bumpless_order
    if n not in (2, 3):
        raise ValueError(f'bumpless_order must be 2 or 3 (got {n})')
    engagement = np.zeros(12)
    ad, bd = (second_order(options.bumpless_wn, 1.0, dt) if n == 2 else binomial_third_order(options.bumpless_wn, dt))
    engagement[:n * n], engagement[n * n:n * n + n] = ad.ravel(), bd
    return np.concatenate([[params.k_h, params.k_i, float(options.governor), options.governor_gain, dt],
                           options.limits.array(), *filters, [float(n), params.h_wn ** 2], engagement])


@jit()
def governed(x: np.ndarray, p: np.ndarray, y: np.ndarray) -> tuple[bool, bool]:
    """Whether the velocity and the altitude prefilter wait for the vehicle at this step."""
    if p[P_GOVERNOR] == 0.0:
        return False, False
    limits = p[P_LIMITS:P_V_FILTER]
    engine, elevator = saturation_engine(y[Y_BETA], limits), saturation_elevator(y[Y_DELTA_E], limits)
    V_lag = x[X_V_FILTER] - y[Y_V]
    h_lag = x[X_H_FILTER] + x[X_ENGAGEMENT] - y[Y_H]
    return engine * V_lag > 0.0, elevator * h_lag > 0.0


@jit('void(f8[::1], f8[::1], f8[::1], f8[::1])')
def step(x: np.ndarray, p: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """Reference at the state ``y`` (``/hsv/state`` order) into ``out``; then advance ``x``."""
    k_h, k_i, gain = p[P_K_H], p[P_K_I], p[P_GOVERNOR_GAIN]
    V, h, gamma = y[Y_V], y[Y_H], y[Y_GAMMA]
    V_gov, h_gov = governed(x, p, y)
    V_filter, h_filter = x[X_V_FILTER:X_H_FILTER], x[X_H_FILTER:X_ENGAGEMENT]
    V_c, V_c_dot = governor.prefilter_output(V_filter, gain, V, V_gov)
    e, e_dot = x[X_ENGAGEMENT], x[X_ENGAGEMENT + 1]
    h_f, h_f_dot = governor.prefilter_output(h_filter, gain, h - e, h_gov)  # the prefilter waits for h less e
    h_c, h_c_dot = h_f + e, h_f_dot + e_dot
    e_h = h - h_c
    e_h_dot = V * math.sin(gamma) - h_c_dot
    s = k_h * e_h + k_i * x[X_INTEGRAL]
    out[R_V_C], out[R_V_C_DOT], out[R_H_C], out[R_H_C_DOT] = V_c, V_c_dot, h_c, h_c_dot
    out[R_GAMMA_C] = -math.atan(s)
    out[R_GAMMA_C_DOT] = -(k_h * e_h_dot + k_i * (0.0 if h_gov else e_h)) / (1.0 + s * s)
    out[R_V_GOVERNED], out[R_H_GOVERNED] = 1.0 if V_gov else 0.0, 1.0 if h_gov else 0.0
    if not h_gov:
        x[X_INTEGRAL] += p[P_DT] * e_h
    governor.prefilter_advance(V_filter, p[P_V_FILTER:P_H_FILTER], x[X_V_CMD], V, V_gov)
    governor.prefilter_advance(h_filter, p[P_H_FILTER:P_ENGAGEMENT_ORDER], x[X_H_CMD], h - e, h_gov)
    n = int(p[P_ENGAGEMENT_ORDER])
    advance(x[X_ENGAGEMENT:X_ENGAGEMENT + n], p[P_ENGAGEMENT:P_ENGAGEMENT + n * n],
            p[P_ENGAGEMENT + n * n:P_ENGAGEMENT + n * n + n], 0.0)


def start(x: np.ndarray, p: np.ndarray, y: np.ndarray, bumpless: bool, V_cmd: float, h_cmd: float) -> None:
    """Start at the vehicle's output ``y`` with the raw targets ``V_cmd``, ``h_cmd``.

    The paper's start: prefilters at rest at ``V0``, ``h0`` and ``I = 0``. With
    ``bumpless``: the engagement transient at ``[0, V0 sin(gamma0)]`` (so
    ``h_c' = V0 sin(gamma0)``) and ``I = -tan(gamma0) / k_i``.
    """
    V0, h0, gamma0 = float(y[Y_V]), float(y[Y_H]), float(y[Y_GAMMA])
    x[:] = 0.0
    x[X_V_FILTER], x[X_H_FILTER] = V0, h0
    x[X_ENGAGEMENT + 1] = V0 * math.sin(gamma0) if bumpless else 0.0
    if bumpless and p[P_ENGAGEMENT_ORDER] == 3.0:
        x[X_ENGAGEMENT + 2] = -p[P_H_WN2] * (h_cmd - h0)  # h_c''(0) = h_f''(0) + e''(0) = 0
    x[X_V_CMD], x[X_H_CMD] = V_cmd, h_cmd
    x[X_INTEGRAL] = -math.tan(gamma0) / p[P_K_I] if bumpless else 0.0


class ReferenceGenerator:
    """Prefilters plus (3), stepped once per control period: the shell of :func:`step`."""

    def __init__(self, params: ReferenceParams, dt: float, options: ReferenceOptions = ReferenceOptions()) -> None:
        self.params = params
        self.options = options
        self.dt = dt
        self.p = parameters(params, dt, options)
        self.x = np.zeros(N_STATE)
        self._out = np.empty(N_REFERENCE)
        ready(step)  # compiled (or loaded) now, not at the first period of a node

    @property
    def V_cmd(self) -> float:
        return float(self.x[X_V_CMD])

    @property
    def h_cmd(self) -> float:
        return float(self.x[X_H_CMD])

    def reset(self, s0: PlantState, targets: tuple[float, float] | None = None) -> None:
        """Start at the vehicle's state ``s0`` with the raw targets ``(V_cmd, h_cmd)``, by default its
        ``V``, ``h`` (:func:`start`)."""
        V_cmd, h_cmd = targets if targets is not None else (s0.V, s0.h)
        start(self.x, self.p, s0.array(), self.options.bumpless_start, V_cmd, h_cmd)

    def set_targets(self, V_cmd: float, h_cmd: float) -> None:
        """New raw step targets (before the prefilter)."""
        self.x[X_V_CMD], self.x[X_H_CMD] = V_cmd, h_cmd

    def step(self, state: PlantState) -> Reference:
        """Reference at ``state.t``, then advance the prefilters and the integral."""
        step(self.x, self.p, state.array(), self._out)
        return Reference(state.t, *self._out.tolist())


#: The parameters of the reference: the prefilter, (3) and the bumpless start.
PARAMETERS = table('reference', (
    ParamSpec(name='k_h', default=0.00011437, section=REFERENCE,
              description='Altitude gain k_h of (3) (1/m).',
              positive=True),
    ParamSpec(name='k_i', default=2.6687e-05, section=REFERENCE,
              description='Integral gain k_i of (3) (1/(m s)).',
              positive=True),
    ParamSpec(name='V_wn', default=0.1, section=REFERENCE,
              description='Velocity prefilter natural frequency (rad/s).',
              positive=True),
    ParamSpec(name='V_zeta', default=0.9, section=REFERENCE,
              description='Velocity prefilter damping ratio.',
              positive=True),
    ParamSpec(name='h_wn', default=0.05, section=REFERENCE,
              description='Altitude prefilter natural frequency (rad/s).',
              positive=True),
    ParamSpec(name='h_zeta', default=0.9, section=REFERENCE,
              description='Altitude prefilter damping ratio.',
              positive=True),
    ParamSpec(name='bumpless_start', default=True, section=REFERENCE,
              description="Start the reference from the vehicle's state: h_c' = V0 sin(gamma0), gamma_c(0) = gamma0"
                          ' (docs/design.md).'),
    ParamSpec(name='bumpless_wn', default=0.08, section=REFERENCE,
              description="Bumpless start: frequency of the engagement transient that carries h_c'(0) = V0 "
                          'sin(gamma0) away, critically damped (rad/s).',
              positive=True),
    ParamSpec(name='bumpless_order', default=3, section=REFERENCE,
              description="Bumpless start: order of the engagement transient, 2 (e'' = -2 w e' - w^2 e) or 3 ((s + "
                          "w)^3, e''(0) = 0: no pull-up asked at engagement) (docs/design.md).",
              low=2, high=3),
    ParamSpec(name='V_step', default=100.0, section=REFERENCE,
              description='Velocity step command relative to the initial velocity (m/s).',
              low=-1000.0, high=1000.0),
    ParamSpec(name='h_step', default=1000.0, section=REFERENCE,
              description='Altitude step command relative to the initial altitude (m).',
              low=-10000.0, high=10000.0),
))
