"""Quantiles of a long stream of positive values in constant memory: a logarithmic histogram.

A free run at 100 Hz for an hour measures 360 000 command latencies; keeping them
all grows a node by about 32 bytes each. Counting them in logarithmic bins keeps
the median and the 99th percentile to a relative error of half a bin (0.23 % with
500 bins a decade) whatever the run's length; count and maximum stay exact.
"""
from __future__ import annotations

import math


class LogHistogram:
    """Counts of values in ``[low, high]`` (clamped) in ``bins_per_decade`` logarithmic bins a decade.

    :ivar count: values added.
    :ivar max: the largest value added (exact), ``nan`` before any.
    """

    def __init__(self, low: float = 1e-6, high: float = 1e3, bins_per_decade: int = 500) -> None:
        self.low = low
        self.per_decade = bins_per_decade
        self.bins = [0] * (math.ceil(math.log10(high / low) * bins_per_decade) + 1)
        self.count = 0
        self.max = math.nan

    def add(self, value: float) -> None:
        i = 0 if value <= self.low else math.floor(math.log10(value / self.low) * self.per_decade)
        self.bins[min(i, len(self.bins) - 1)] += 1
        self.count += 1
        self.max = value if not value <= self.max else self.max  # nan-safe: the first value replaces nan

    def quantile(self, q: float) -> float:
        """The value below which a fraction ``q`` of the values lie (a bin's geometric middle); ``nan`` if empty."""
        if not self.count:
            return math.nan
        rank = q * (self.count - 1)
        seen = 0
        for i, n in enumerate(self.bins):
            seen += n
            if seen > rank:
                return min(self.low * 10 ** ((i + 0.5) / self.per_decade), self.max)
        return self.max


__all__ = ['LogHistogram']
