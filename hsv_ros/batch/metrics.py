"""Per-run metrics of :func:`hsv_ros.metrics.compute`, accumulated sample by sample.

No time histories are kept: running peaks, sums and counts, the last sample
index below 98 % of each step (references and vehicle), and a ring of the last
``FINAL_WINDOW`` seconds of errors (the final window ends at a run's last
sample, which for a run that stops early is only known when it stops).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from hsv_ros.actuators import AT_LIMIT
from hsv_ros.metrics import FINAL_WINDOW, overshoot_pct, verdict
from hsv_ros.parameters import Config

#: Rows of the state and reference arrays the metrics read.
_V, _H, _Q, _ALPHA, _DELTA_E, _BETA = 0, 1, 4, 5, 6, 7
_V_C, _H_C, _V_GOVERNED, _H_GOVERNED = 0, 2, 6, 7
SATURATION_TOL = AT_LIMIT  #: as in :func:`hsv_ros.metrics.compute`
#: The signals whose time to 98 % of their step is kept: ``V_c``, ``h_c``, ``V``, ``h``.
_SETTLING = ('V_c_98pct_s', 'h_c_98pct_s', 'V_98pct_s', 'h_98pct_s')


class OnlineMetrics:
    """Accumulates the metrics of a batch of runs; :meth:`result` gives one run's dict.

    :param values: each run's configuration.
    :param period_ns: control period in integer nanoseconds (stamps ``k * period_ns * 1e-9``).
    """

    def __init__(self, values: list[Config], period_ns: int) -> None:
        n = len(values)
        p0 = values[0]
        self.dt = p0.control_period
        self.period_ns = period_ns
        self.expected = p0.step_count
        self.window = math.ceil(FINAL_WINDOW / self.dt) + 2
        self._slots: dict[int, list[int]] = {}
        self.ring = np.zeros((2, self.window, n))
        self.upper = np.array([p.beta_max - SATURATION_TOL for p in values])
        self.lower = np.array([p.beta_min + SATURATION_TOL for p in values])
        self.de_limit = np.array([math.radians(p.elevator_limit_deg) - SATURATION_TOL for p in values])
        #: Steps of ``V_c``, ``h_c``, ``V``, ``h`` (rows as :data:`_SETTLING`).
        self.steps = np.array([[float(p.V_step) for p in values], [float(p.h_step) for p in values]] * 2)
        self.V_cmd = np.array([p.V0 + p.V_step for p in values])
        self.h_cmd = np.array([p.h0 + p.h_step for p in values])
        zeros = np.zeros(n)
        self.peak_V = zeros.copy()
        self.peak_h = zeros.copy()
        self.sq_V = zeros.copy()
        self.sq_h = zeros.copy()
        self.alpha = zeros.copy()
        self.Q = zeros.copy()
        self.de_min = np.full(n, np.inf)
        self.de_max = np.full(n, -np.inf)
        self.beta_min = np.full(n, np.inf)
        self.beta_max = np.full(n, -np.inf)
        self.n_sat = np.zeros(n, dtype=np.int64)
        self.n_upper = np.zeros(n, dtype=np.int64)
        self.n_de_sat = np.zeros(n, dtype=np.int64)
        self.n_governed = np.zeros(n, dtype=np.int64)
        self.above = np.full((2, n), -np.inf)  #: max of V - V_cmd, h - h_cmd
        self.below_cmd = np.full((2, n), np.inf)  #: min of V - V_cmd, h - h_cmd
        self.last_V = np.full(n, np.nan)
        self.last_h = np.full(n, np.nan)
        self.first = np.zeros((4, n))  #: the settling signals at sample 0
        self.below = np.full((4, n), -1, dtype=np.int64)  #: last sample below 98 % of the step

    _PER_RUN = ('upper', 'lower', 'de_limit', 'V_cmd', 'h_cmd', 'peak_V', 'peak_h', 'sq_V', 'sq_h', 'alpha', 'Q',
                'de_min', 'de_max', 'beta_min', 'beta_max', 'n_sat', 'n_upper', 'n_de_sat', 'n_governed',
                'last_V', 'last_h')

    def take(self, keep: np.ndarray) -> None:
        for name in self._PER_RUN:
            setattr(self, name, getattr(self, name)[keep])
        self.ring = self.ring[..., keep]
        self.steps, self.first, self.below = self.steps[:, keep], self.first[:, keep], self.below[:, keep]
        self.above, self.below_cmd = self.above[:, keep], self.below_cmd[:, keep]

    def add(self, k: int, s: np.ndarray, ref: np.ndarray) -> None:
        """Sample ``k`` of every run still flying: state rows ``s``, reference rows ``ref``."""
        settling = np.array([ref[_V_C], ref[_H_C], s[_V], s[_H]])
        if k == 0:
            self.first = settling
        e_V = s[_V] - ref[_V_C]
        e_h = s[_H] - ref[_H_C]
        abs_V, abs_h = np.abs(e_V), np.abs(e_h)
        slot = k % self.window
        self.ring[0, slot] = abs_V
        self.ring[1, slot] = abs_h
        self.peak_V = np.maximum(self.peak_V, abs_V)
        self.peak_h = np.maximum(self.peak_h, abs_h)
        self.sq_V = self.sq_V + e_V * e_V
        self.sq_h = self.sq_h + e_h * e_h
        self.alpha = np.maximum(self.alpha, np.abs(s[_ALPHA]))
        self.Q = np.maximum(self.Q, np.abs(s[_Q]))
        de, beta = s[_DELTA_E], s[_BETA]
        self.de_min = np.minimum(self.de_min, de)
        self.de_max = np.maximum(self.de_max, de)
        self.beta_min = np.minimum(self.beta_min, beta)
        self.beta_max = np.maximum(self.beta_max, beta)
        at_upper = beta >= self.upper
        self.n_upper += at_upper
        self.n_sat += at_upper | (beta <= self.lower)
        self.n_de_sat += np.abs(de) >= self.de_limit
        self.n_governed += ref[_V_GOVERNED:_H_GOVERNED + 1].any(axis=0)
        self.last_V, self.last_h = s[_V], s[_H]
        beyond = np.array([s[_V] - self.V_cmd, s[_H] - self.h_cmd])
        self.above = np.maximum(self.above, beyond)
        self.below_cmd = np.minimum(self.below_cmd, beyond)
        with np.errstate(divide='ignore', invalid='ignore'):
            self.below = np.where((settling - self.first) / self.steps < 0.98, k, self.below)

    def _stamp(self, k: int) -> float:
        return k * self.period_ns * 1e-9

    def _final_slots(self, samples: int) -> list[int]:
        """Ring slots of the samples ``t >= t_last - FINAL_WINDOW`` of a run of ``samples`` samples."""
        if samples not in self._slots:
            last = self._stamp(samples - 1)
            first = max(0, samples - self.window)
            self._slots[samples] = [k % self.window for k in range(first, samples)
                                    if self._stamp(k) >= last - FINAL_WINDOW]
        return self._slots[samples]

    def _settle(self, below: int, step: float, samples: int) -> float:
        if not samples:
            return math.nan
        if step == 0:
            return 0.0
        if below < 0:
            return self._stamp(0)
        return self._stamp(below + 1) if below + 1 < samples else math.nan

    def result(self, i: int, samples: int, diverged: bool, reason: str | None = None) -> dict[str, Any]:
        """Metrics of run ``i`` (its column now) after ``samples`` samples, keys as :func:`metrics.compute`.

        :param reason: why the run stopped (:mod:`hsv_ros.envelope`), ``None`` if it did not.
        """
        dt = self.dt
        flown = samples > 0

        def of(value: float) -> float:
            return float(value) if flown else math.nan

        slots = self._final_slots(samples) if flown else []
        out: dict[str, Any] = {
            'samples': samples,
            'duration_s': round(samples * dt, 9),
            'peak_abs_V_error': of(self.peak_V[i]),
            'final_abs_V_error': float(np.max(self.ring[0, slots, i])) if flown else math.nan,
            'rms_V_error': math.sqrt(self.sq_V[i] / samples) if flown else math.nan,
            'peak_abs_h_error': of(self.peak_h[i]),
            'final_abs_h_error': float(np.max(self.ring[1, slots, i])) if flown else math.nan,
            'rms_h_error': math.sqrt(self.sq_h[i] / samples) if flown else math.nan,
            'max_abs_alpha_deg': math.degrees(of(self.alpha[i])),
            'max_abs_Q_deg_s': math.degrees(of(self.Q[i])),
            'delta_e_min_deg': math.degrees(of(self.de_min[i])),
            'delta_e_max_deg': math.degrees(of(self.de_max[i])),
            'beta_min': of(self.beta_min[i]),
            'beta_max': of(self.beta_max[i]),
            'beta_saturated_s': float(self.n_sat[i]) * dt,
            'beta_upper_saturated_s': float(self.n_upper[i]) * dt,
            'delta_e_saturated_s': float(self.n_de_sat[i]) * dt,
            'governor_active_s': float(self.n_governed[i]) * dt,
            'final_abs_V_cmd_error': abs(of(self.last_V[i]) - float(self.V_cmd[i])),
            'final_abs_h_cmd_error': abs(of(self.last_h[i]) - float(self.h_cmd[i])),
        }
        for row, name in enumerate(_SETTLING):
            out[name] = self._settle(int(self.below[row, i]), float(self.steps[row, i]), samples)
        for k, name in enumerate(('V_overshoot_pct', 'h_overshoot_pct')):
            out[name] = overshoot_pct(of(self.above[k, i]), of(self.below_cmd[k, i]), float(self.steps[k, i]))
        out['reason'] = reason
        out.update(verdict(out, bool(flown and samples >= self.expected and not diverged)))
        return out
