"""Fly a campaign's runs in chunks: in this process, on an embedded Dask LocalCluster, or on a cluster.

A chunk is a list of runs flown by one engine call (:func:`fly_chunk`); on Dask
each chunk is one task, so a worker that dies loses nothing: the scheduler runs
its chunks again elsewhere. A run's result does not depend on which chunk or
worker flew it (``tests/test_batch.py``, ``tests/test_campaign.py``).
"""
from __future__ import annotations

import hashlib
import logging
import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hsv_ros.parameters import ConfigError

ENGINES = ('batch', 'direct')
DEFAULT_CHUNK = 50  #: runs per chunk at most: a chunk costs a Dask round trip, a run ~0.05 s of a core
RETRIES = 3  #: times a chunk that raised is tried again (a lost worker counts against Dask's allowed-failures)
PROGRESS_TOPIC = 'hsv-campaign-progress'
REPORTS_PER_CHUNK = 50  #: progress events a chunk sends the client while it flies

Progress = Callable[[float], None]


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


def chunks(n: int, size: int) -> list[range]:
    return [range(i, min(n, i + size)) for i in range(0, n, size)]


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


def fly(base: dict[str, Any], runs: Sequence[dict[str, Any]], engine: str, chunk_size: int, client: Any | None,
        progress: Callable[[float], None], oracle: bool = False) -> list[dict[str, Any]]:
    """Metrics of every run (``runs[i]`` over ``base``), in order; chunks flown here (``client`` None)
    or as Dask tasks.

    :param progress: called with the number of runs done so far (fractional: chunks report as they fly).
    :param oracle: add each run's distance to its oracle twin (flown in the same chunk).
    """
    parts = [[runs[j] for j in part] for part in chunks(len(runs), chunk_size)]
    flown = _fly_here(base, parts, engine, progress, oracle) if client is None else _fly_on_dask(
        base, parts, engine, client, progress, oracle)
    return [m for part in flown for m in part]


def _fly_here(base: dict[str, Any], parts: list[list[dict[str, Any]]], engine: str,
              progress: Callable[[float], None], oracle: bool) -> list[list[dict[str, Any]]]:
    out: list[list[dict[str, Any]]] = []
    for part in parts:
        done = sum(len(p) for p in out)
        out.append(fly_chunk(base, part, engine, lambda f: progress(done + f * len(part)), oracle=oracle))
        progress(done + len(part))
    return out


def _fly_on_dask(base: dict[str, Any], parts: list[list[dict[str, Any]]], engine: str, client: Any,
                 progress: Callable[[float], None], oracle: bool) -> list[list[dict[str, Any]]]:
    import threading
    import uuid

    from distributed import as_completed
    campaign = uuid.uuid4().hex[:8]
    fraction = [0.0] * len(parts)  # of each chunk, as its worker last reported
    lock = threading.Lock()

    def advance(i: int, f: float) -> None:
        with lock:
            if fraction[i] < 1.0:  # a chunk's last event may arrive after its result
                fraction[i] = f
                progress(sum(f * len(p) for f, p in zip(fraction, parts)))

    def on_event(event: tuple[float, tuple[str, float]]) -> None:
        tag, f = event[1]
        mine, _, index = tag.rpartition('-')
        if mine == campaign:
            advance(int(index), f)

    results: list[list[dict[str, Any]]] = [[] for _ in parts]
    client.subscribe_topic(PROGRESS_TOPIC, on_event)
    try:
        futures = {client.submit(fly_chunk_on_worker, base, part, engine, f'{campaign}-{i}', oracle,
                                 key=f'hsv-chunk-{campaign}-{i}', retries=RETRIES, pure=False): i
                   for i, part in enumerate(parts)}
        for future in as_completed(futures):
            i = futures[future]
            results[i] = future.result()
            advance(i, 1.0)
    finally:
        client.unsubscribe_topic(PROGRESS_TOPIC)
    return results
