"""Per-run metrics of :func:`hsv_ros.metrics.compute`, accumulated sample by sample.

No time histories are kept: running peaks, sums and counts, the last sample
index below 98 % of each reference step, and a ring of the last
``FINAL_WINDOW`` seconds of errors (the final window ends at a run's last
sample, which for a run that stops early is only known when it stops).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from hsv_ros.metrics import CONVERGED_ALPHA_DEG, CONVERGED_H_ERROR, CONVERGED_V_ERROR, FINAL_WINDOW
from hsv_ros.parameters import Config

#: Rows of the state and reference arrays the metrics read.
_V, _H, _Q, _ALPHA, _DELTA_E, _BETA = 0, 1, 4, 5, 6, 7
_V_C, _H_C = 0, 2
SATURATION_TOL = 1e-9  #: as in :func:`hsv_ros.metrics.compute`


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
        self.V_step = np.array([float(p.V_step) for p in values])
        self.h_step = np.array([float(p.h_step) for p in values])
        self.samples = 0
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
        self.V_c0 = zeros.copy()
        self.h_c0 = zeros.copy()
        self.below_V = np.full(n, -1, dtype=np.int64)
        self.below_h = np.full(n, -1, dtype=np.int64)

    _PER_RUN = ('upper', 'lower', 'V_step', 'h_step', 'peak_V', 'peak_h', 'sq_V', 'sq_h', 'alpha', 'Q',
                'de_min', 'de_max', 'beta_min', 'beta_max', 'n_sat', 'n_upper', 'V_c0', 'h_c0',
                'below_V', 'below_h')

    def take(self, keep: np.ndarray) -> None:
        for name in self._PER_RUN:
            setattr(self, name, getattr(self, name)[keep])
        self.ring = self.ring[..., keep]

    def add(self, k: int, s: np.ndarray, ref: np.ndarray) -> None:
        """Sample ``k`` of every run still flying: state rows ``s``, reference rows ``ref``."""
        if k == 0:
            self.V_c0, self.h_c0 = ref[_V_C].copy(), ref[_H_C].copy()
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
        with np.errstate(divide='ignore', invalid='ignore'):
            self.below_V = np.where((ref[_V_C] - self.V_c0) / self.V_step < 0.98, k, self.below_V)
            self.below_h = np.where((ref[_H_C] - self.h_c0) / self.h_step < 0.98, k, self.below_h)
        self.samples = k + 1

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
        if step == 0:
            return 0.0
        if below < 0:
            return self._stamp(0)
        return self._stamp(below + 1) if below + 1 < samples else math.nan

    def result(self, i: int, samples: int, diverged: bool) -> dict[str, Any]:
        """Metrics of run ``i`` (its column now) after ``samples`` samples, keys as :func:`metrics.compute`."""
        if samples == 0:
            raise ValueError('a run without samples has no metrics')
        dt = self.dt
        slots = self._final_slots(samples)
        out = {
            'samples': samples,
            'duration_s': round(samples * dt, 9),
            'peak_abs_V_error': float(self.peak_V[i]),
            'final_abs_V_error': float(np.max(self.ring[0, slots, i])),
            'rms_V_error': math.sqrt(self.sq_V[i] / samples),
            'peak_abs_h_error': float(self.peak_h[i]),
            'final_abs_h_error': float(np.max(self.ring[1, slots, i])),
            'rms_h_error': math.sqrt(self.sq_h[i] / samples),
            'max_abs_alpha_deg': math.degrees(self.alpha[i]),
            'max_abs_Q_deg_s': math.degrees(self.Q[i]),
            'delta_e_min_deg': math.degrees(self.de_min[i]),
            'delta_e_max_deg': math.degrees(self.de_max[i]),
            'beta_min': float(self.beta_min[i]),
            'beta_max': float(self.beta_max[i]),
            'beta_saturated_s': float(self.n_sat[i]) * dt,
            'beta_upper_saturated_s': float(self.n_upper[i]) * dt,
            'V_c_98pct_s': self._settle(int(self.below_V[i]), float(self.V_step[i]), samples),
            'h_c_98pct_s': self._settle(int(self.below_h[i]), float(self.h_step[i]), samples),
        }
        out['completed'] = bool(samples >= self.expected and not diverged)
        out['converged'] = bool(
            out['completed'] and out['final_abs_V_error'] <= CONVERGED_V_ERROR
            and out['final_abs_h_error'] <= CONVERGED_H_ERROR
            and out['max_abs_alpha_deg'] <= CONVERGED_ALPHA_DEG)
        return out
