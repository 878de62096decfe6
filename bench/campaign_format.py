"""The results file of a campaign: JSON lines (json, orjson, msgspec) against Parquet (pyarrow), by measurement.

Takes one run's row from a ``campaign.json`` (``--row-from``), makes ``--runs`` rows of
it (each float nudged, so no two rows are alike), and for each format, in a fresh
process: appends them a chunk (``--chunk`` rows) at a time, as ``hsv campaign``
writes them, then reads the file back as the report does (every row's values, then
one metric's column over all runs). Reports the time to write and to read, the file's
size, and the process's peak RSS over the import of the format's library and the
reading. A format whose library is not installed is skipped.

    .venv/bin/python bench/campaign_format.py --row-from runs/campaign-x/campaign.json
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / 'results'
FORMATS = ('json', 'orjson', 'msgspec', 'parquet')


def rows(row: dict[str, Any], n: int) -> Any:
    for i in range(n):
        yield {k: (v * (1.0 + i * 1e-9) if isinstance(v, float) else v) for k, v in {**row, 'index': i}.items()}


def measure(fmt: str, row: dict[str, Any], n: int, chunk: int, path: Path) -> dict[str, float]:
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    if fmt == 'parquet':
        import pyarrow as pa  # type: ignore[import-not-found]
        import pyarrow.parquet as pq  # type: ignore[import-not-found]
    elif fmt == 'orjson':
        import orjson  # type: ignore[import-not-found]
    elif fmt == 'msgspec':
        import msgspec  # type: ignore[import-not-found]
    imported = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    import_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    batch: list[dict[str, Any]] = []
    if fmt == 'parquet':
        writer = None
        for r in rows(row, n):
            batch.append(r)
            if len(batch) == chunk:
                table = pa.Table.from_pylist(batch)
                writer = writer or pq.ParquetWriter(path, table.schema)
                writer.write_table(table)
                batch = []
        if batch:
            table = pa.Table.from_pylist(batch)
            writer = writer or pq.ParquetWriter(path, table.schema)
            writer.write_table(table)
        assert writer is not None
        writer.close()
    else:
        dumps: Any = {'json': lambda r: json.dumps(r).encode(), 'orjson': lambda r: orjson.dumps(r),
                 'msgspec': lambda r: msgspec.json.encode(r)}[fmt]
        with open(path, 'ab') as f:
            for r in rows(row, n):
                batch.append(r)
                if len(batch) == chunk:
                    f.write(b''.join(dumps(x) + b'\n' for x in batch))
                    f.flush()
                    batch = []
            f.write(b''.join(dumps(x) + b'\n' for x in batch))
    write_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    peak_metric = 'peak_abs_V_error'
    if fmt == 'parquet':
        pf = pq.ParquetFile(path)
        count = 0
        for group in range(pf.num_row_groups):
            count += len(pf.read_row_group(group).to_pylist())
        column = pq.read_table(path, columns=[peak_metric]).column(0).to_numpy()
    else:
        loads: Any = {'json': json.loads, 'orjson': lambda b: orjson.loads(b),
                 'msgspec': lambda b: msgspec.json.decode(b)}[fmt]
        count = 0
        values = []
        with open(path, 'rb') as f:
            for line in f:
                r = loads(line)
                count += 1
                values.append(r[peak_metric])
        column = values
    read_s = time.perf_counter() - t0
    assert count == n and len(column) == n
    return {'import_s': import_s, 'write_s': write_s, 'read_s': read_s, 'bytes': path.stat().st_size,
            'rss_before_import_mb': before, 'rss_after_import_mb': imported,
            'peak_rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--row-from', type=Path, required=True, help="a campaign.json: its first run's row")
    ap.add_argument('--runs', type=int, default=100_000)
    ap.add_argument('--chunk', type=int, default=50)
    ap.add_argument('--one', choices=FORMATS, help=argparse.SUPPRESS)  # the child process: one format
    ap.add_argument('--out', type=Path, help='result file (default bench/results/campaign-format-<date>-<host>.json)')
    args = ap.parse_args()
    row = json.loads(args.row_from.read_text())['runs'][0]
    if args.one:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(measure(args.one, row, args.runs, args.chunk, Path(tmp) / 'runs')))
        return
    started = datetime.now(UTC)
    results = {}
    for fmt in FORMATS:
        proc = subprocess.run([sys.executable, __file__, '--row-from', str(args.row_from), '--runs', str(args.runs),
                               '--chunk', str(args.chunk), '--one', fmt], capture_output=True, text=True)
        if proc.returncode != 0:
            print(f'{fmt}: skipped ({proc.stderr.strip().splitlines()[-1]})')
            continue
        results[fmt] = json.loads(proc.stdout)
        r = results[fmt]
        print(f'{fmt:8s} write {r["write_s"]:6.2f} s  read {r["read_s"]:6.2f} s  {r["bytes"] / 2**20:6.1f} MiB  '
              f'import +{r["rss_after_import_mb"] - r["rss_before_import_mb"]:.0f} MB ({r["import_s"]:.2f} s)  '
              f'peak RSS {r["peak_rss_mb"]:.0f} MB')
    path = args.out or RESULTS / f'campaign-format-{started:%Y-%m-%d-%H%M}-{os.uname().nodename}.json'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({'started_utc': started.isoformat(timespec='seconds'), 'machine': platform.platform(),
                                'python': platform.python_version(), 'runs': args.runs, 'chunk': args.chunk,
                                'row_keys': len(row), 'formats': results}, indent=1) + '\n')
    print(f'results: {path}')


if __name__ == '__main__':
    main()
