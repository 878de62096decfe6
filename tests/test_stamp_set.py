"""StampSet: the recorder's stamp statistics, exact and in memory that does not grow with the run."""
from __future__ import annotations

import random
import tracemalloc

from hsv_ros.stamp_set import StampSet

P = 10_000_000


def test_counts_like_a_set_in_any_order() -> None:
    rng = random.Random(7)
    stamps = [k for k in range(2000) if rng.random() < 0.9]
    sent = stamps + rng.sample(stamps, 300)  # repeats
    rng.shuffle(sent)
    s = StampSet(P)
    for k in sent:
        s.add(k * P)
    s.add(P // 2)  # off the grid
    s.add(-P)
    assert s.messages == len(sent) + 2 and s.off_grid == 2
    assert s.distinct == len(set(stamps)) and s.last == max(stamps)
    assert s.missing() == max(stamps) + 1 - len(set(stamps))
    assert s.missing(3000) == 3001 - len(set(stamps))
    assert s.missing(10) == sum(1 for k in range(11) if k not in set(stamps))


def test_the_first_stamps_missing_are_counted_from_zero() -> None:
    s = StampSet(P)
    for k in range(50, 100):
        s.add(k * P)
    assert s.missing() == 50 and s.intervals() == 1


def test_a_million_messages_in_flat_memory() -> None:
    s = StampSet(P)
    for k in range(1_000_000):
        s.add(k * P)
        if k % 3 == 0:
            s.add(k * P)  # a re-sent one
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for k in range(1_000_000, 1_010_000):
            s.add(k * P)
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert s.distinct == 1_010_000 and s.missing() == 0 and s.intervals() == 1
    assert grown < 1000  # bytes, for 10 000 more messages
