"""Fly a campaign's runs in chunks: in this process, on an embedded Dask LocalCluster, or on a cluster.

A chunk is a list of runs flown by one engine call (:func:`fly_chunk`); :func:`fly`
hands each chunk's results back as it is flown (the command writes them to disk),
and on Dask each chunk is one task, so a worker that dies loses nothing: the
scheduler runs its chunks again elsewhere, and each chunk's results come back
once. A run's result does not depend on which chunk or worker flew it
(``tests/test_batch.py``, ``tests/test_campaign.py``).
"""
from __future__ import annotations

import hashlib
import itertools
import logging
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

from hsv_ros.parameters import ConfigError

ENGINES = ('batch', 'direct')
DEFAULT_CHUNK = 50  #: runs per chunk at most: a chunk costs a Dask round trip, a run ~0.05 s of a core
#: runs per chunk in process: each chunk's rows go to disk when it is flown; its threads wait for its last
#: run (on two cores about one run in a thousand lost)
IN_PROCESS_CHUNK = 1000
IN_FLIGHT = 4  #: chunks submitted ahead a Dask worker: enough to keep it busy, few enough to hold little
RETRIES = 3  #: times a chunk that raised is tried again (a lost worker counts against Dask's allowed-failures)
PROGRESS_TOPIC = 'hsv-campaign-progress'
REPORTS_PER_CHUNK = 50  #: progress events a chunk sends the client while it flies

Progress = Callable[[float], None]


K = TypeVar('K')
T = TypeVar('T')


def fly_chunk(base: dict[str, Any], overrides: Sequence[dict[str, Any]], engine: str,
              progress: Progress | None = None, threads: int | None = None,
              oracle: bool = False) -> list[dict[str, Any]]:
    """The metrics (:func:`hsv_ros.metrics.compute` keys) of each run ``{**base, **overrides[i]}``.

    :param engine: ``batch`` (threads) or ``direct`` (one run at a time); the same compiled loop.
    :param progress: called with the fraction of this chunk done (as runs finish).
    :param threads: batch engine: threads flying the chunk's runs at once (default: one per core).
    :param oracle: add each run's distance to its oracle twin (:func:`hsv_ros.batch.simulate_batch`).
    """
    from hsv_ros.batch import simulate_batch
    runs = [{**base, **o} for o in overrides]
    from hsv_ros.configuration import Config
    from hsv_ros.control.registry import is_compiled
    from hsv_ros.simulation import note_not_compiled
    default = Config().controller
    for name in {r.get('controller', default) for r in runs}:
        if not is_compiled(name):
            note_not_compiled(name, said=True)  # the client said it once for the campaign (cli.py)
    return [r.metrics for r in simulate_batch(runs, progress=progress, threads=1 if engine == 'direct' else threads,
                                              oracle=oracle)]


def fly_chunk_on_worker(base: dict[str, Any], overrides: Sequence[dict[str, Any]], engine: str,
                        tag: str, oracle: bool = False) -> list[dict[str, Any]]:
    """:func:`fly_chunk` as a Dask task that tells the client how far it got (``tag``, fraction done)."""
    from distributed import get_worker
    worker = get_worker()
    last = [0.0]

    def report(fraction: float) -> None:
        if fraction - last[0] >= 1.0 / REPORTS_PER_CHUNK:
            last[0] = fraction
            worker.log_event(PROGRESS_TOPIC, (tag, fraction))

    return fly_chunk(base, overrides, engine, report, threads=worker.state.nthreads, oracle=oracle)


def batches(items: Iterable[T], size: int) -> Iterator[list[T]]:
    """``items`` in lists of ``size`` (the last shorter), taken as they are asked for."""
    it = iter(items)
    while batch := list(itertools.islice(it, size)):
        yield batch


def default_chunk_size(n_runs: int, workers: int, engine: str) -> int:
    """About four chunks a worker (progress, balance, a lost worker loses little), at most
    :data:`DEFAULT_CHUNK` runs each; both engines fly the same compiled loop."""
    return max(1, min(DEFAULT_CHUNK, math.ceil(n_runs / max(1, 4 * workers))))


def code_fingerprint() -> str:
    """A hash of the source files a worker runs (the core and this package): workers must fly the
    same code as the client."""
    import hsv_ros
    h = hashlib.sha256()
    for package in (Path(hsv_ros.__file__).parent, Path(__file__).resolve().parents[1]):
        for path in sorted(package.rglob('*.py')):
            h.update(f'{package.name}/{path.relative_to(package)}'.encode() + b'\0' + path.read_bytes() + b'\0')
    return h.hexdigest()[:16]


class ClusterError(ConfigError):
    """A Dask cluster that cannot fly the campaign (unreachable, no workers, other code)."""


@contextmanager
def dask_client(scheduler: str | None, jobs: int) -> Iterator[Any]:
    """A ``distributed.Client``: on an embedded LocalCluster of ``jobs`` worker processes bound to
    localhost, or connected to ``scheduler`` (``tcp://HOST:PORT``)."""
    from distributed import Client, LocalCluster
    if scheduler is None:
        with LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, host='127.0.0.1',
                          dashboard_address='127.0.0.1:0', silence_logs=logging.ERROR) as cluster, \
                Client(cluster) as client:
            yield client
        return
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f'cannot reach the Dask scheduler at {scheduler}: {exc}') from None
    with client:
        yield client


def check_workers(client: Any) -> int:
    """Number of workers, each checked to run this hsv_ros. :raises ClusterError: otherwise."""
    mine = code_fingerprint()
    theirs = client.run(code_fingerprint)
    if not theirs:
        raise ClusterError(f'the Dask cluster at {client.scheduler.address} has no workers')
    other = sorted(w for w, f in theirs.items() if f != mine)
    if other:
        raise ClusterError(f'worker(s) {", ".join(other)} run other hsv_ros sources than this client '
                           f'(fingerprint {mine}); install this revision on them')
    return len(theirs)


def fly(base: dict[str, Any], parts: Iterable[tuple[K, list[dict[str, Any]]]], engine: str, client: Any | None,
        progress: Callable[[float], None], oracle: bool = False) -> Iterator[tuple[K, list[dict[str, Any]]]]:
    """Fly each part (a chunk: a key and its runs' overrides of ``base``) here (``client`` None) or as
    a Dask task, and yield each key with its runs' metrics as the part is flown: in order here, in the
    order they finish on Dask, each part once (a part whose worker died is flown again elsewhere and
    yielded once). Parts are taken from ``parts`` as they are needed: here one at a time, on Dask
    :data:`IN_FLIGHT` a worker, so that neither the parts nor their results pile up.

    :param progress: called with the number of runs done so far by this call (fractional: chunks
        report as they fly).
    :param oracle: add each run's distance to its oracle twin (flown in the same chunk).
    """
    if client is None:
        done = 0
        for key, part in parts:
            yield key, fly_chunk(base, part, engine, lambda f: progress(done + f * len(part)), oracle=oracle)
            done += len(part)
            progress(done)
        return
    yield from _fly_on_dask(base, iter(parts), engine, client, progress, oracle)


def _fly_on_dask(base: dict[str, Any], parts: Iterator[tuple[K, list[dict[str, Any]]]], engine: str, client: Any,
                 progress: Callable[[float], None], oracle: bool) -> Iterator[tuple[K, list[dict[str, Any]]]]:
    import threading
    import uuid

    from distributed import as_completed
    campaign = uuid.uuid4().hex[:8]
    flying: dict[int, tuple[K, int, float]] = {}  # part number: key, runs, fraction its worker last reported
    done = [0]  # runs of the parts yielded
    lock = threading.Lock()

    def advance(i: int, f: float) -> None:
        with lock:
            if i in flying:  # a chunk's last event may arrive after its result
                key, n, _ = flying[i]
                flying[i] = key, n, f
                progress(done[0] + sum(n * f for _, n, f in flying.values()))

    def on_event(event: tuple[float, tuple[str, float]]) -> None:
        tag, f = event[1]
        mine, _, index = tag.rpartition('-')
        if mine == campaign:
            advance(int(index), f)

    numbers = itertools.count()
    pending = as_completed()
    futures: dict[Any, int] = {}

    def submit() -> None:
        taken = next(parts, None)
        if taken is None:
            return
        key, part = taken
        i = next(numbers)
        with lock:
            flying[i] = key, len(part), 0.0
        future = client.submit(fly_chunk_on_worker, base, part, engine, f'{campaign}-{i}', oracle,
                               key=f'hsv-chunk-{campaign}-{i}', retries=RETRIES, pure=False)
        futures[future] = i
        pending.add(future)

    client.subscribe_topic(PROGRESS_TOPIC, on_event)
    try:
        for _ in range(IN_FLIGHT * max(1, len(client.scheduler_info()['workers']))):
            submit()
        for future in pending:
            i = futures.pop(future)
            metrics = future.result()
            future.release()
            with lock:
                key, n, _ = flying.pop(i)
                done[0] += n
            progress(done[0] + sum(n * f for _, n, f in flying.values()))
            yield key, metrics
            submit()
    finally:
        client.unsubscribe_topic(PROGRESS_TOPIC)
