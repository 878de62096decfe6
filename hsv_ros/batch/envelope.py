"""Envelope protection (:mod:`hsv_ros.envelope`) for a batch of runs.

Each step, every run's state is compared with its limits at once, with the
scalar check's expressions (``|degrees(alpha)| > alpha_max`` etc.); the runs
that look outside are then judged by :meth:`hsv_ros.envelope.Envelope.departure`
itself, which also words the reason. A comparison that flags a run the scalar
check lets fly (a finite state whose sum overflows) costs a look, never a verdict.
"""
from __future__ import annotations

import numpy as np

from hsv_ros.envelope import Envelope
from hsv_ros.plant import PlantState


class BatchEnvelope:
    """Each run's :class:`~hsv_ros.envelope.Envelope`, one column per run."""

    def __init__(self, envelopes: list[Envelope]) -> None:
        self.envelopes = envelopes
        self.alpha_max_deg = np.array([e.alpha_max_deg for e in envelopes])
        self.Q_max_deg_s = np.array([e.Q_max_deg_s for e in envelopes])
        self.V_min = np.array([e.V_min for e in envelopes])
        self.V_max = np.array([e.V_max for e in envelopes])
        self.h_min = np.array([e.h_min for e in envelopes])
        self.h_max = np.array([e.h_max for e in envelopes])

    def take(self, keep: np.ndarray) -> None:
        self.envelopes = [e for e, k in zip(self.envelopes, keep) if k]
        for name in ('alpha_max_deg', 'Q_max_deg_s', 'V_min', 'V_max', 'h_min', 'h_max'):
            setattr(self, name, getattr(self, name)[keep])

    def departures(self, s: np.ndarray, t: float) -> dict[int, str]:
        """``{column: reason}`` of the runs whose state (rows in :data:`hsv_ros.signals.STATE` order)
        is outside their envelope at time ``t``."""
        v, h, q, alpha = s[0], s[1], s[4], s[5]
        suspect = ~np.isfinite(s.sum(axis=0))
        suspect |= np.degrees(np.abs(alpha)) > self.alpha_max_deg
        suspect |= np.degrees(np.abs(q)) > self.Q_max_deg_s
        suspect |= (v < self.V_min) | (v > self.V_max)  # a NaN is caught above
        suspect |= (h < self.h_min) | (h > self.h_max)
        out = {}
        for c in np.nonzero(suspect)[0]:
            reason = self.envelopes[c].departure(PlantState(t, *(float(v) for v in s[:, c])))
            if reason is not None:
                out[int(c)] = reason
        return out
