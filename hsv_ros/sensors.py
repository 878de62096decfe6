"""Sensor model: what the other nodes see of the plant's true output ``y``.

Between the truth (:func:`hsv_ros.plant.output`) and ``/hsv/state`` each measured
signal ``s`` of ``V, h, gamma, theta, Q`` gets, in this order,

    m_s(t_k) = quantise(y_s(t_k) + b_s + d_s(t_k) + sigma_s w_s(k), q_s)

- ``b_s``: a constant bias;
- ``d_s``: first-order Gauss-Markov drift, ``d' = -d / tau + noise``, exactly discretised
  at the control period ``T``: ``d_k = phi d_{k-1} + sigma_d sqrt(1 - phi^2) xi_k`` with
  ``phi = exp(-T / tau)`` (stationary: ``E d = 0``, ``E d^2 = sigma_d^2``, autocorrelation
  ``exp(-|lag| / tau)``; Gelb, *Applied Optimal Estimation*, 1974, Table 3.8-1), started from
  its stationary distribution (``d_0 = sigma_d xi_0``);
- ``sigma_s w_s(k)``: white noise, one standard normal ``w_s(k)`` per period (a discrete
  sensor's sample noise; from a rate-noise density ``N`` it is ``N / sqrt(T)``, as PX4 SIH);
- ``quantise(x, q) = q floor(x / q + 1/2)`` (``q = 0``: none).

``alpha`` is derived from the measured ``theta`` and ``gamma`` (``alpha_m = theta_m - gamma_m``,
as a vehicle without an alpha vane has it); ``delta_e``, ``beta`` and ``beta_dot`` (actuator
outputs) pass unchanged. The sample delivered at ``t_k`` is the measurement of ``t_{k - D}``
(``D`` = ``sensor_delay_periods``; before ``t_D``, that of ``t_0``). With probability
``sensor_dropout`` a sample is lost: the sensor delivers its previous sample again (the
controller's input holds), so every stamp still carries a state.

Randomness is drawn outside the compiled code, before the run, from
``numpy.random.default_rng(sensor_seed)`` (:func:`draws`): one row per control period
(``w`` for the five signals, ``xi`` for the five drifts, a uniform for the dropout), so that
the direct engine, the batch engine and the plant node use the same numbers.
:func:`measure` is the compiled model, its parameters one vector (``S_*``) and its state
another (drifts and the delay line).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hsv_ros.jit import jit
from hsv_ros.parameters import PLANT, ParamSpec, table
from hsv_ros.plant import Y_ALPHA, Y_GAMMA, Y_H, Y_Q, Y_THETA, Y_V

if TYPE_CHECKING:
    from hsv_ros.parameters import Values

#: The measured signals (their names in /hsv/state) and their index in ``y``.
MEASURED = ('V', 'h', 'gamma', 'theta', 'Q')
_Y_INDEX = (Y_V, Y_H, Y_GAMMA, Y_THETA, Y_Q)
N_MEASURED = 5
N_OUTPUT = 9
#: Layout of the parameter vector: five entries (one per measured signal) from each start.
S_NOISE, S_BIAS, S_DRIFT, S_DRIFT_TAU, S_QUANT = 0, 5, 10, 15, 20
S_DELAY, S_DROPOUT, S_DT, S_ON = 25, 26, 27, 28
N_PARAMS = 29
#: Columns of a row of :func:`draws`.
W_WHITE, W_DRIFT, W_DROPOUT = 0, 5, 10
N_DRAWS = 11
#: Layout of the state vector: drifts, the last delivered sample, then the delay line (``D + 1`` rows).
X_DRIFT, X_LAST, X_LINE = 0, 5, 14


@jit()
def quantise(x: float, q: float) -> float:
    """``q floor(x / q + 1/2)``, the nearest multiple of ``q`` (``q = 0``: ``x``)."""
    if q == 0.0:
        return x
    return q * math.floor(x / q + 0.5)


@jit()
def drift_step(d: float, sigma: float, tau: float, dt: float, xi: float) -> float:
    """One period of the exactly discretised first-order Gauss-Markov drift (module docstring)."""
    phi = math.exp(-dt / tau)
    return phi * d + sigma * math.sqrt(1.0 - phi * phi) * xi


@jit()
def _index(j: int) -> int:
    """Index in ``y`` of measured signal ``j`` (the order of :data:`MEASURED`)."""
    return Y_V if j == 0 else Y_H if j == 1 else Y_GAMMA if j == 2 else Y_THETA if j == 3 else Y_Q


@jit('void(f8[::1], f8[::1], i8, f8[::1], f8[:, ::1], f8[::1])')
def measure(sp: np.ndarray, sx: np.ndarray, k: int, y: np.ndarray, rnd: np.ndarray, out: np.ndarray) -> None:
    """The sample delivered at ``t_k`` for the true output ``y(t_k)`` into ``out`` (module docstring).

    Call it once per period, ``k = 0, 1, 2, ...`` in order: it advances the drifts and the delay line.

    :param sp: parameters (``S_*``); ``sx``: state (:func:`state`); ``rnd``: :func:`draws`.
    """
    if sp[S_ON] == 0.0:
        for i in range(N_OUTPUT):
            out[i] = y[i]
        return
    delay = int(sp[S_DELAY])
    row = X_LINE + N_OUTPUT * (k % (delay + 1))
    for i in range(N_OUTPUT):
        sx[row + i] = y[i]
    for j in range(N_MEASURED):
        sigma_d = sp[S_DRIFT + j]
        if sigma_d > 0.0:
            xi = rnd[k, W_DRIFT + j]
            sx[X_DRIFT + j] = sigma_d * xi if k == 0 else drift_step(sx[X_DRIFT + j], sigma_d, sp[S_DRIFT_TAU + j],
                                                                     sp[S_DT], xi)
        i = _index(j)
        m = y[i] + sp[S_BIAS + j] + sx[X_DRIFT + j] + sp[S_NOISE + j] * rnd[k, W_WHITE + j]
        sx[row + i] = quantise(m, sp[S_QUANT + j])
    sx[row + Y_ALPHA] = sx[row + Y_THETA] - sx[row + Y_GAMMA]
    src = X_LINE + N_OUTPUT * ((k - delay) % (delay + 1)) if k >= delay else X_LINE
    if k > 0 and rnd[k, W_DROPOUT] < sp[S_DROPOUT]:
        src = X_LAST
    for i in range(N_OUTPUT):
        out[i] = sx[src + i]
    for i in range(N_OUTPUT):
        sx[X_LAST + i] = out[i]


@dataclass(frozen=True)
class SignalErrors:
    """The error magnitudes of one measured signal (its unit: m/s, m, rad or rad/s)."""

    noise: float = 0.0  #: white-noise standard deviation
    bias: float = 0.0  #: constant bias
    drift: float = 0.0  #: Gauss-Markov drift standard deviation
    drift_tau: float = 100.0  #: its correlation time, s
    quant: float = 0.0  #: quantisation step


#: Named profiles: errors per signal (:data:`MEASURED` order) and the delay in periods.
#: Where each magnitude comes from: docs/realism.md ("Sensor profiles").
PROFILES: dict[str, tuple[tuple[SignalErrors, ...], int]] = {
    'ideal': ((SignalErrors(),) * 5, 0),
    'ins_grade': ((SignalErrors(noise=0.1), SignalErrors(noise=1.0), SignalErrors(noise=3e-4),
                   SignalErrors(noise=3e-4), SignalErrors(noise=3e-4)), 0),
    'air_data_poor': ((SignalErrors(noise=2.0, bias=1.0, drift=1.0, drift_tau=60.0, quant=0.1),
                       SignalErrors(noise=10.0, bias=5.0, drift=10.0, drift_tau=60.0, quant=1.0),
                       SignalErrors(noise=1e-3, drift=3e-4, drift_tau=30.0),
                       SignalErrors(noise=3e-4, drift=5e-5, drift_tau=100.0),
                       SignalErrors(noise=3e-4)), 2),
}


def errors(c: Values) -> tuple[tuple[SignalErrors, ...], int]:
    """The configured errors per signal and delay: the profile's, each replaced by a non-zero
    ``sensor_<kind>_<signal>`` parameter (``sensor_delay_periods`` likewise), the noise and drift
    sigmas multiplied by ``sensor_noise_scale``."""
    base, delay = PROFILES[c.sensor_profile]
    out = []
    for name, e in zip(MEASURED, base):
        def pick(kind: str, value: float) -> float:
            own = float(getattr(c, f'sensor_{kind}_{name}'))
            return own if own != 0.0 else value
        out.append(SignalErrors(pick('noise', e.noise) * c.sensor_noise_scale, pick('bias', e.bias),
                                pick('drift', e.drift) * c.sensor_noise_scale, pick('drift_tau', e.drift_tau),
                                pick('quant', e.quant)))
    return tuple(out), c.sensor_delay_periods or delay


def parameters(c: Values) -> np.ndarray:
    """The parameter vector of :func:`measure` (``S_ON`` is 0 when nothing would change ``y``: the truth
    passes bit for bit)."""
    per_signal, delay = errors(c)
    sp = np.zeros(N_PARAMS)
    for j, e in enumerate(per_signal):
        sp[S_NOISE + j], sp[S_BIAS + j], sp[S_DRIFT + j] = e.noise, e.bias, e.drift
        sp[S_DRIFT_TAU + j], sp[S_QUANT + j] = e.drift_tau, e.quant
    sp[S_DELAY], sp[S_DROPOUT], sp[S_DT] = delay, c.sensor_dropout, c.control_period
    sp[S_ON] = 1.0 if (delay > 0 or c.sensor_dropout > 0 or any(
        e.noise or e.bias or e.drift or e.quant for e in per_signal)) else 0.0
    return sp


def is_on(sp: np.ndarray) -> bool:
    """The model changes what the nodes see (else ``/hsv/state`` is the truth)."""
    return bool(sp[S_ON] != 0.0)


def state(sp: np.ndarray) -> np.ndarray:
    """A fresh state vector of :func:`measure` for parameters ``sp``."""
    return np.zeros(X_LINE + N_OUTPUT * (int(sp[S_DELAY]) + 1))


def draws(c: Values, steps: int | None = None) -> np.ndarray:
    """The run's random numbers (one row per period, columns ``W_*``), from ``default_rng(sensor_seed)``:
    standard normals for the white noise and the drifts, a uniform in [0, 1) for the dropout. Empty when the
    model is off."""
    n = c.step_count + 1 if steps is None else steps
    if not is_on(parameters(c)):
        return np.zeros((0, N_DRAWS))
    rng = np.random.default_rng(c.sensor_seed)
    out = np.empty((n, N_DRAWS))
    out[:, :W_DROPOUT] = rng.standard_normal((n, W_DROPOUT))
    out[:, W_DROPOUT] = rng.random(n)
    return out


class Sensor:
    """The sensor model of a configuration with its state and random numbers: :meth:`measure` once a period."""

    def __init__(self, c: Values) -> None:
        self.p = parameters(c)
        self.x = state(self.p)
        self.rnd = draws(c)
        self.on = is_on(self.p)
        self._y = np.empty(N_OUTPUT)

    def measure(self, k: int, y: np.ndarray) -> np.ndarray:
        """The sample delivered at ``t_k`` for the true output ``y`` (a new array)."""
        if not self.on:
            return y.copy()
        measure(self.p, self.x, k, y, self.rnd, self._y)
        return self._y.copy()

    def first(self, y: np.ndarray) -> np.ndarray:
        """The sample of ``t_0`` for the true output ``y``, the state left as it is (what the reference
        node's bumpless start sees first; the direct engine starts its reference from it)."""
        if not self.on:
            return y.copy()
        measure(self.p, self.x.copy(), 0, y, self.rnd, self._y)
        return self._y.copy()


#: The parameters of the sensors: what the nodes see of the truth.
PARAMETERS = table('sensors', (
    ParamSpec(name='sensor_profile', default='ideal', section=PLANT,
              description='Sensor profile: ideal (the truth), ins_grade or air_data_poor (magnitudes in '
                          'docs/realism.md); a non-zero sensor_* parameter replaces its entry.',
              choices=('ideal', 'ins_grade', 'air_data_poor')),
    ParamSpec(name='sensor_noise_scale', default=1.0, section=PLANT,
              description='Sensor: every white-noise and drift sigma times this.',
              low=0.0),
    ParamSpec(name='sensor_delay_periods', default=0, section=PLANT,
              description='Sensor: the state delivered at t_k is that of t_(k-D) (whole control periods; 0: the '
                          "profile's).",
              low=0, high=1000000),
    ParamSpec(name='sensor_dropout', default=0.0, section=PLANT,
              description='Sensor: probability that a sample is lost (the previous one is delivered again).',
              low=0.0, high=1.0),
    ParamSpec(name='sensor_seed', default=0, section=PLANT,
              description='Sensor: seed of the noise, drift and dropout draws.',
              low=0, high=9223372036854775807),
    ParamSpec(name='sensor_noise_V', default=0.0, section=PLANT,
              description="Sensor: white-noise sigma of V (m/s); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_noise_h', default=0.0, section=PLANT,
              description="Sensor: white-noise sigma of h (m); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_noise_gamma', default=0.0, section=PLANT,
              description="Sensor: white-noise sigma of gamma (rad); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_noise_theta', default=0.0, section=PLANT,
              description="Sensor: white-noise sigma of theta (rad); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_noise_Q', default=0.0, section=PLANT,
              description="Sensor: white-noise sigma of Q (rad/s); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_bias_V', default=0.0, section=PLANT,
              description="Sensor: constant bias of V (m/s); 0: the profile's."),
    ParamSpec(name='sensor_bias_h', default=0.0, section=PLANT,
              description="Sensor: constant bias of h (m); 0: the profile's."),
    ParamSpec(name='sensor_bias_gamma', default=0.0, section=PLANT,
              description="Sensor: constant bias of gamma (rad); 0: the profile's."),
    ParamSpec(name='sensor_bias_theta', default=0.0, section=PLANT,
              description="Sensor: constant bias of theta (rad); 0: the profile's."),
    ParamSpec(name='sensor_bias_Q', default=0.0, section=PLANT,
              description="Sensor: constant bias of Q (rad/s); 0: the profile's."),
    ParamSpec(name='sensor_drift_V', default=0.0, section=PLANT,
              description="Sensor: Gauss-Markov sigma of V (m/s); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_drift_h', default=0.0, section=PLANT,
              description="Sensor: Gauss-Markov sigma of h (m); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_drift_gamma', default=0.0, section=PLANT,
              description="Sensor: Gauss-Markov sigma of gamma (rad); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_drift_theta', default=0.0, section=PLANT,
              description="Sensor: Gauss-Markov sigma of theta (rad); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_drift_Q', default=0.0, section=PLANT,
              description="Sensor: Gauss-Markov sigma of Q (rad/s); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_drift_tau_V', default=0.0, section=PLANT,
              description="Sensor: drift correlation time of V (s); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_drift_tau_h', default=0.0, section=PLANT,
              description="Sensor: drift correlation time of h (s); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_drift_tau_gamma', default=0.0, section=PLANT,
              description="Sensor: drift correlation time of gamma (s); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_drift_tau_theta', default=0.0, section=PLANT,
              description="Sensor: drift correlation time of theta (s); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_drift_tau_Q', default=0.0, section=PLANT,
              description="Sensor: drift correlation time of Q (s); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_quant_V', default=0.0, section=PLANT,
              description="Sensor: quantisation step of V (m/s); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_quant_h', default=0.0, section=PLANT,
              description="Sensor: quantisation step of h (m); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_quant_gamma', default=0.0, section=PLANT,
              description="Sensor: quantisation step of gamma (rad); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_quant_theta', default=0.0, section=PLANT,
              description="Sensor: quantisation step of theta (rad); 0: the profile's.",
              low=0.0),
    ParamSpec(name='sensor_quant_Q', default=0.0, section=PLANT,
              description="Sensor: quantisation step of Q (rad/s); 0: the profile's.",
              low=0.0),
))


def delay_within_the_run(config: Values) -> str:
    """The delay must leave the run a sample: ``sensor_delay_periods`` below its control periods."""
    if config.sensor_delay_periods >= config.step_count:
        return (f'sensor_delay_periods ({config.sensor_delay_periods}) must be < the run\'s {config.step_count} '
                'control periods')
    return ''


#: The checks of a whole configuration (:data:`hsv_ros.configuration.CHECKS`).
CHECKS = (delay_within_the_run,)
