"""Progress of a long run on a terminal: simulated time, cases done, speed.

Silent when stderr is not a terminal or when disabled (``--quiet``).
"""
from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """One status line, rewritten in place at most ``max_rate`` times a second."""

    def __init__(self, cases: int, duration: float, enabled: bool = True, stream: TextIO | None = None,
                 max_rate: float = 5.0) -> None:
        self.stream = stream or sys.stderr
        self.enabled = enabled and self.stream.isatty()
        self.cases, self.duration = cases, duration
        self.min_interval = 1.0 / max_rate
        self.index, self.case = 0, ''
        self.case_start = self.last = 0.0

    def start_case(self, index: int, case: str) -> None:
        self.index, self.case = index, case
        self.case_start = time.perf_counter()
        self.update(0.0, force=True)

    def update(self, t_sim: float, force: bool = False) -> None:
        """Report simulated time ``t_sim`` of the current case."""
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self.last < self.min_interval:
            return
        self.last = now
        wall = now - self.case_start
        speed = f'{t_sim / wall:6.1f}x real time' if wall > 0 and t_sim > 0 else ''
        self.stream.write(f'\r[{self.index}/{self.cases} done] {self.case:<22s} t = {t_sim:6.1f} / '
                          f'{self.duration:.0f} s  {speed}\x1b[K')
        self.stream.flush()

    def finish(self) -> None:
        if self.enabled:
            self.stream.write(f'\r[{self.cases}/{self.cases} done]\x1b[K\n')
            self.stream.flush()
