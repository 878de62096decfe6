"""Which stamps of a periodic stream were seen, in memory that does not grow with the run.

A recorder of a 30-minute run at 100 Hz sees 180 000 stamps per topic; keeping each
one costs about 110 bytes (what the recorder's memory grew by, per message). A
:class:`StampSet` keeps runs of consecutive stamps as intervals instead: a complete
stream is one interval, whatever its length, and each hole costs one more.
"""
from __future__ import annotations

import bisect


class StampSet:
    """Distinct stamps ``k * period_ns`` seen (``k >= 0``), as sorted disjoint intervals of ``k``.

    :param period_ns: the stream's period; a stamp off that grid (or negative) is only counted.
    :ivar messages: every stamp added, repeats and off-grid ones included.
    :ivar distinct: distinct on-grid stamps.
    :ivar off_grid: stamps not a non-negative multiple of the period.
    """

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.messages = 0
        self.distinct = 0
        self.off_grid = 0
        self._lo: list[int] = []  # interval starts, ascending
        self._hi: list[int] = []  # interval ends (inclusive)

    def add(self, ns: int) -> None:
        self.messages += 1
        k, rest = divmod(ns, self.period_ns)
        if rest or k < 0:
            self.off_grid += 1
            return
        hi = self._hi
        if hi and k == hi[-1] + 1:  # the usual case: the next stamp
            hi[-1] = k
            self.distinct += 1
            self._merge(len(hi) - 1)
            return
        lo = self._lo
        i = bisect.bisect_right(lo, k) - 1  # the interval starting at or before k
        if i >= 0 and k <= hi[i]:
            return  # seen already
        self.distinct += 1
        if i >= 0 and k == hi[i] + 1:
            hi[i] = k
            self._merge(i)
        elif i + 1 < len(lo) and k == lo[i + 1] - 1:
            lo[i + 1] = k
        else:
            lo.insert(i + 1, k)
            hi.insert(i + 1, k)

    def _merge(self, i: int) -> None:
        """Join interval ``i`` with the next one if they now touch."""
        if i + 1 < len(self._lo) and self._hi[i] + 1 == self._lo[i + 1]:
            self._hi[i] = self._hi.pop(i + 1)
            del self._lo[i + 1]

    @property
    def first(self) -> int:
        """Index ``k`` of the earliest on-grid stamp, ``-1`` if none."""
        return self._lo[0] if self._lo else -1

    @property
    def last(self) -> int:
        """Index ``k`` of the latest on-grid stamp, ``-1`` if none."""
        return self._hi[-1] if self._hi else -1

    def missing(self, last: int | None = None) -> int:
        """On-grid stamps not seen from ``k = 0`` to ``last`` (default: the latest seen)."""
        last = self.last if last is None else last
        return last + 1 - sum(min(h, last) - lo + 1 for lo, h in zip(self._lo, self._hi) if lo <= last)

    def intervals(self) -> int:
        """Intervals kept: the memory in use, two integers each."""
        return len(self._lo)


__all__ = ['StampSet']
