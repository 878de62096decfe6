"""The batch engine: many runs through the direct engine's compiled loop, in parallel threads.

Each run is :func:`hsv_ros.simulation.simulate` (one compiled loop, the same
function the direct engine runs), so a run's result is the direct engine's bit
for bit, whatever the batch, its order, the number of threads or of workers
(``tests/test_batch.py``). The loop releases the GIL (``nogil``): the runs of a
batch fly on ``threads`` threads of this process (default: one per core),
and a campaign spreads batches over Dask workers (:mod:`hsv_sil.campaign`).
A run that leaves its envelope stops with the direct engine's reason without
disturbing the others. A batch with a controller that has no compiled step (it flies
interpreted, holding the GIL) flies one run at a time: threads would only take turns.
Only the metrics are kept unless ``record`` asks for the traces; a thread's runs then write the same
trace arrays, and glibc is asked to keep freed memory (:func:`keep_freed_memory`): no page faults a
run. With ``oracle`` each run's metrics also measure its distance to the oracle controller's flight
of the same configuration (:func:`hsv_ros.control.oracle.twin`).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from threading import Lock
from typing import Any

from hsv_ros import metrics
from hsv_ros.configuration import Config
from hsv_ros.control.oracle import twin
from hsv_ros.control.registry import is_compiled
from hsv_ros.parameters import Values
from hsv_ros.run_record import RunRecord
from hsv_ros.simulation import simulate


@dataclass
class BatchRun:
    """One run's outcome: its metrics (:func:`hsv_ros.metrics.compute` keys, ``reason`` says why a run
    stopped) and, if asked, its record."""

    metrics: dict[str, Any]
    diverged: bool
    record: RunRecord | None = None


def fly_one(values: Mapping[str, Any] | Config, record: bool = False, oracle: RunRecord | None = None) -> BatchRun:
    """One run of a batch: the direct engine's record, its metrics (with the distance to ``oracle``, the
    oracle's run of the same flight, if given), the record kept if asked (else the run writes this thread's
    scratch traces: :func:`hsv_ros.simulation.simulate`)."""
    config = Config.of(values)
    rec = oracle if oracle is not None and config == twin(config) else simulate(config, scratch=not record)
    m = metrics.compute(rec, config, oracle)
    if record:
        rec.meta['engine'] = 'batch'
    return BatchRun(m, bool(rec.meta['diverged']), rec if record else None)


#: glibc's ``mallopt`` parameters (malloc.h) and the values the batch engine sets.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_TRIM_BYTES, _MMAP_BYTES = 256 << 20, 64 << 20


@functools.cache
def keep_freed_memory() -> bool:
    """Ask glibc to keep freed memory for the next run instead of giving it back to the system (once per process).

    A run's metrics make some 6 MB of temporaries (20 000-sample columns); by default glibc returns
    them to the kernel as they are freed (they are larger than its mmap threshold, or trimmed off the
    heap's top) and every next run faults each page in again: ~1400 page faults a 200 s run, ~6 us each
    on the development VM, half of the metrics' time (docs/campaigns.md, "How fast"). With a
    64 MB mmap threshold and a 256 MB trim threshold the pages stay mapped (the process keeps at most
    its peak). Not glibc (another libc, another system): nothing is changed.

    :return: whether the thresholds were set.
    """
    name = ctypes.util.find_library('c')
    try:
        mallopt = ctypes.CDLL(name).mallopt if name else None
    except (OSError, AttributeError):
        mallopt = None
    if mallopt is None:
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, _MMAP_BYTES)) and bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_BYTES))


def default_threads() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else (os.cpu_count() or 1)


def simulate_batch(runs: Sequence[Mapping[str, Any] | Config], record: bool = False,
                   progress: Callable[[float], None] | None = None, threads: int | None = None,
                   oracle: bool = False) -> list[BatchRun]:
    """Fly every run (parameter values over defaults) and return their outcomes in input order.

    :param record: also keep every signal of every sample (a :class:`RunRecord` per run).
    :param progress: called as runs finish with the fraction of the work done (simulated steps).
    :param threads: threads flying runs at once (default: one per core; 1: in this thread; 1 too when a
        run's controller has no compiled step).
    :param oracle: also fly each run's oracle twin (:func:`hsv_ros.control.oracle.twin`, one per
        group of runs that share it, in the group's task) and add the ``oracle_L2_*`` metrics.
    :raises ConfigError: a bad parameter value (checked for every run before any flies).
    """
    keep_freed_memory()
    configs = [Config.of(v) for v in runs]
    groups: dict[Values | int, list[int]] = {}
    for i, c in enumerate(configs):
        groups.setdefault(twin(c) if oracle else i, []).append(i)
    tasks = list(groups.items())
    work = [sum(configs[i].step_count for i in members) + (key.step_count if not isinstance(key, int) else 0)
            for key, members in tasks]
    total = sum(work) or 1
    done = [0]
    lock = Lock()
    out: list[BatchRun | None] = [None] * len(configs)

    def one(j: int) -> None:
        key, members = tasks[j]
        twin_record = simulate(key) if isinstance(key, Config) else None
        for i in members:
            out[i] = fly_one(configs[i], record, twin_record)
        if progress is not None:
            with lock:
                done[0] += work[j]
                progress(done[0] / total)

    n = max(1, min(threads or default_threads(), len(tasks)))
    if not all(is_compiled(c.controller) for c in configs):
        n = 1
    if n == 1:
        for j in range(len(tasks)):
            one(j)
    else:
        with ThreadPoolExecutor(n) as pool:
            list(pool.map(one, range(len(tasks))))
    return [r for r in out if r is not None]
