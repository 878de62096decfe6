"""LogHistogram: the plant's free-run latency statistics in constant memory."""
from __future__ import annotations

import math
import random

import numpy as np

from hsv_ros.histogram import LogHistogram


def test_quantiles_within_half_a_bin_and_exact_count_and_max() -> None:
    rng = random.Random(3)
    values = [rng.lognormvariate(math.log(5e-4), 0.8) for _ in range(20000)]
    h = LogHistogram()
    for v in values:
        h.add(v)
    assert h.count == len(values) and h.max == max(values)
    for q in (0.5, 0.99):
        exact = float(np.quantile(values, q))
        assert abs(h.quantile(q) / exact - 1) < 0.005, q
    assert len(h.bins) == 4501  # 1 us .. 1000 s, whatever the number of values


def test_empty_and_out_of_range() -> None:
    h = LogHistogram()
    assert math.isnan(h.quantile(0.5)) and math.isnan(h.max)
    h.add(0.0)
    h.add(1e9)
    assert h.count == 2 and h.max == 1e9 and h.quantile(0.0) <= 1e-6 * 1.01
