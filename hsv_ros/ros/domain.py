"""ROS domain ids for isolated runs: each run its own, so parallel runs cannot cross-talk."""
from __future__ import annotations

import itertools
import os

#: Domains handed out; 0 (everybody's default) is left alone.
FIRST, LAST = 1, 101

_counter = itertools.count()


def pick_domain_id() -> int:
    """A domain id in ``FIRST..LAST`` from the process id and a per-process counter.

    Consecutive calls in one process give different ids (until the range wraps), and
    processes started one after the other start at different places.
    """
    span = LAST - FIRST + 1
    return FIRST + (os.getpid() * 7 + next(_counter)) % span
