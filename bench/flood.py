"""Flood: how many malformed messages a second on every topic an authenticated run takes and stays exact.

For each ``--rates`` value and each engine, starts ``tests/flooder.py`` (one process a topic, 11 topics, pre-made
malformed bytes: the flood ``tests/test_flood.py`` flies under at 1000 a second) on a domain of its own, flies an
authenticated run with the recorder under it, as ``hsv sil`` does, and reports for each: whether it ended (within
``--timeout`` s), without an abort, bit for bit equal to the direct engine, its recording complete; its wall time;
what the flooders sent a second (their own counts) and what the recorder refused a second (``hsv_recording``). A run
that fails is reported with why and the next rates are still flown. Writes
``bench/results/flood-<date>-<host>.json``.

    .venv/bin/python bench/flood.py                                  # 1000, 3000 and 10 000 a second, both engines
    .venv/bin/python bench/flood.py --rates 2000 --engines processes
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hsv_ros.ros.bag import BagReader
from hsv_ros.ros.domain import lease
from hsv_ros.simulation import simulate
from hsv_sil.processes import node_env
from hsv_sil.testing import assert_records_equal

ROOT = Path(__file__).resolve().parent.parent
FLOODER = ROOT / 'tests' / 'flooder.py'
RESULTS = Path(__file__).resolve().parent / 'results'
sys.path.insert(0, str(FLOODER.parent))
from flooder import RUN, not_recorded, sent_rates  # noqa: E402  (the flood's own module, in tests/)


def refused_a_second(stats: dict[str, str]) -> dict[str, float]:
    """Messages a second the recorder did not record, a topic, over its own time (``recorded_s``)."""
    from hsv_recorder_node.node import WALL_KEY

    wall = float(stats[WALL_KEY])
    return {topic: not_recorded(line) / wall for topic, line in stats.items() if topic.startswith('/')}


def fly(engine: str, rate: int, timeout: float, keep: Path | None = None) -> dict[str, Any]:
    """One authenticated run under a flood of ``rate`` a topic a second (in this process's main thread)."""
    from hsv_sil.suite import run

    direct = simulate(RUN)
    with lease() as held, tempfile.TemporaryDirectory(prefix='hsv_flood_') as tmp_name:
        tmp = Path(tmp_name)
        log = tmp / 'flooder.log'
        with open(log, 'wb') as out:
            flooder = subprocess.Popen([sys.executable, str(FLOODER), '--rate', str(rate), '--seconds', str(timeout)],
                                       env=node_env(held.domain_id), stdout=out, stderr=subprocess.STDOUT,
                                       start_new_session=True)
        row: dict[str, Any] = {'engine': engine, 'rate': rate}
        try:
            deadline = time.monotonic() + 60.0
            while 'flooding' not in log.read_text() and time.monotonic() < deadline:
                time.sleep(0.05)
            start = time.monotonic()
            record = run(engine, RUN, record_path=tmp / 'run.mcap', domain_id=held.domain_id,
                         authenticate=True, allow_runtime_changes=False)
            row['wall_s'] = time.monotonic() - start
            aborted = record.meta.get('aborted')
            try:
                assert record.meta['steps'] == direct.meta['steps'], f'{record.meta["steps"]} steps'
                assert_records_equal(record, direct, 'the direct engine')
                exact, differs = True, None
            except AssertionError as exc:
                exact, differs = False, str(exc)
            with BagReader(tmp / 'run.mcap') as bag:
                stats = dict(bag.metadata['hsv_recording'])
            row.update(aborted=aborted, bit_for_bit=exact, complete=stats['complete'] == 'true',
                       refused_a_second=refused_a_second(stats))
            row['ok'] = aborted is None and exact and row['complete']
            if not row['ok']:
                gaps = '; '.join(f'{t}: {line[:80]}' for t, line in stats.items()
                                 if t.startswith('/') and 'missing' in line and ' 0 missing' not in line)
                row['why'] = aborted or (f'not bit for bit: {differs}' if not exact
                                         else f'recording incomplete: {gaps}')
        except Exception as exc:  # a failed run is a result
            row.update(ok=False, why=f'{type(exc).__name__}: {exc}'.splitlines()[0])
        finally:
            os.killpg(flooder.pid, signal.SIGTERM)
            try:
                flooder.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(flooder.pid, signal.SIGKILL)
                flooder.wait()
            row['sent_a_second'] = sent_rates(log.read_text())
            if keep is not None and not row['ok']:
                keep.mkdir(parents=True, exist_ok=True)
                for kept in tmp.iterdir():
                    shutil.copy(kept, keep / f'{engine}-{rate}-{kept.name}')
    return row


def flight(engine: str, rate: int, timeout: float, keep: Path | None) -> dict[str, Any]:
    """:func:`fly` in a process of its own, killed with its flooders when it takes more than ``timeout`` s."""
    proc = subprocess.Popen([sys.executable, __file__, '--fly', engine, str(rate), '--timeout', str(timeout),
                             *(['--keep', str(keep)] if keep is not None else [])],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout + 120.0)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return {'engine': engine, 'rate': rate, 'ok': False, 'why': f'not ended within {timeout:g} s',
                'sent_a_second': {}}
    lines = out.strip().splitlines()
    if proc.returncode != 0 or not lines:
        return {'engine': engine, 'rate': rate, 'ok': False, 'why': f'exit {proc.returncode}', 'sent_a_second': {}}
    return dict(json.loads(lines[-1]))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rates', type=int, nargs='+', default=[1000, 3000, 10000],
                        help='messages a second on each of the 11 topics (default 1000 3000 10000)')
    parser.add_argument('--engines', nargs='+', choices=['inproc', 'processes'], default=['inproc', 'processes'])
    parser.add_argument('--timeout', type=float, default=300.0, help='s a run may take (default 300)')
    parser.add_argument('--out', type=Path, help='JSON file (default bench/results/flood-<date>-<host>.json)')
    parser.add_argument('--keep', type=Path, help='copy a failed flight\'s recording and flooder log into this folder')
    parser.add_argument('--fly', nargs=2, metavar=('ENGINE', 'RATE'), help=argparse.SUPPRESS)  # one flight
    args = parser.parse_args()
    if args.fly:
        print(json.dumps(fly(args.fly[0], int(args.fly[1]), args.timeout, args.keep)))
        return 0
    started = datetime.now(UTC)
    out = args.out or RESULTS / f'flood-{started:%Y-%m-%d-%H%M}-{socket.gethostname()}.json'
    head = {'date': started.isoformat(timespec='seconds'), 'host': socket.gethostname(), 'cpus': os.cpu_count(),
             'load_average_before': os.getloadavg(), 'command': ' '.join(['bench/flood.py', *sys.argv[1:]])}
    rows: list[dict[str, Any]] = []
    for rate in args.rates:
        for engine in args.engines:
            row = flight(engine, rate, args.timeout, args.keep)
            rows.append(row)
            out.write_text(json.dumps({**head, 'load_average_after': os.getloadavg(), 'runs': rows}, indent=1) + '\n')
            sent = row['sent_a_second']
            took = {t: r for t, r in row.get('refused_a_second', {}).items() if t in sent}
            print(f'{engine:9} {rate:6}/s: {"ok" if row["ok"] else "FAILED: " + row["why"]}'
                  + (f', {row["wall_s"]:.1f} s' if 'wall_s' in row else '')
                  + (f'; sent {min(sent.values()):.0f}-{max(sent.values()):.0f}/s a topic' if sent else '')
                  + (f', the recorder refused {min(took.values()):.0f}-{max(took.values()):.0f}/s' if took else ''),
                  flush=True)
    print(f'wrote {out}')
    return 0 if all(r['ok'] for r in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
