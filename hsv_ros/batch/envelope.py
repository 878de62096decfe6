"""Envelope protection (:mod:`hsv_ros.envelope`) for a batch of runs.

Each step, every run's state is compared with its limits at once, with the
scalar check's arithmetic (``|degrees(alpha)| > alpha_max`` etc.); the runs
that look outside are then judged by :meth:`hsv_ros.envelope.Envelope.departure`
itself, which also words the reason. A comparison that flags a run the scalar
check lets fly (a finite state whose sum overflows) costs a look, never a verdict.
"""
from __future__ import annotations

import math

import numpy as np

from hsv_ros.envelope import Envelope
from hsv_ros.plant import PlantState


class BatchEnvelope:
    """Each run's :class:`~hsv_ros.envelope.Envelope`, one column per run."""

    def __init__(self, envelopes: list[Envelope]) -> None:
        self.envelopes = envelopes
        # Rows V, h, Q (deg/s), alpha (deg) of the state, scaled as Envelope.departure compares them:
        # |x| > limit as x < -limit or x > limit (negation is exact).
        self.low = np.array([[e.V_min, e.h_min, -e.Q_max_deg_s, -e.alpha_max_deg] for e in envelopes]).T.copy()
        self.high = np.array([[e.V_max, e.h_max, e.Q_max_deg_s, e.alpha_max_deg] for e in envelopes]).T.copy()

    def take(self, keep: np.ndarray) -> None:
        self.envelopes = [e for e, k in zip(self.envelopes, keep) if k]
        self.low, self.high = self.low[:, keep], self.high[:, keep]

    def departures(self, s: np.ndarray, t: float) -> dict[int, str]:
        """``{column: reason}`` of the runs whose state (rows in :data:`hsv_ros.signals.STATE` order)
        is outside their envelope at time ``t``."""
        x = s[_CHECKED] * _SCALE  # math.degrees is x * (180 / pi), as np.degrees
        outside = (x < self.low) | (x > self.high)
        finite = np.isfinite(s.sum(axis=0))
        if not outside.any() and finite.all():
            return {}
        out = {}
        for c in np.nonzero(outside.any(axis=0) | ~finite)[0]:
            reason = self.envelopes[c].departure(PlantState(t, *(float(v) for v in s[:, c])))
            if reason is not None:
                out[int(c)] = reason
        return out


#: Rows V, h, Q, alpha of the state and their scale to the units of the limits.
_CHECKED = [0, 1, 4, 5]
_SCALE = np.array([1.0, 1.0, 180.0 / math.pi, 180.0 / math.pi])[:, None]
