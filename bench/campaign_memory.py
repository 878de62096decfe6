"""A campaign's peak memory against its number of runs: ``hsv campaign`` of N random cases, N = 1000, 10 000, 100 000.

Each campaign is one fresh ``hsv campaign --cases random0-<N-1> --duration <s>`` process
(in process, one thread per core: the default), at ``nice -n 19`` when ``--nice`` (the
machine is shared); its peak resident memory is the kernel's ``ru_maxrss`` of that
process (``os.wait4``), and every ``--every`` s its RSS and peak so far are sampled with
the runs on disk. Ctrl-C stops the campaign in flight and writes what it reached (the
folder, with ``--keep``, continues with ``hsv campaign --resume``). Prints a table and writes
``bench/results/campaign-memory-<date>-<host>.json``.

    .venv/bin/python bench/campaign_memory.py --nice                   # 1000, 10 000, 100 000 runs of 50 s
    .venv/bin/python bench/campaign_memory.py --runs 1000 --duration 5  # a quick look
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / 'results'
TARGET = 1.5  #: peak RSS of the largest campaign at most this times the smallest's


def _status(pid: int) -> dict[str, int]:
    """VmRSS and VmHWM (its peak) of a process, in kB."""
    out = {}
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        name, _, value = line.partition(':')
        if name in ('VmRSS', 'VmHWM'):
            out[name] = int(value.split()[0])
    return out


def campaign(runs: int, duration: float, out: Path, nice: bool, every: float, extra: list[str]) -> dict[str, Any]:
    """Fly one campaign in a fresh process: its peak RSS (MB), wall time (s) and, every ``every`` s, its RSS
    against the runs on disk (stopped with SIGINT, say at a deadline: what it reached, ``finished`` false)."""
    command = [sys.executable, '-m', 'hsv_sil.cli', 'campaign', '--cases', f'random0-{runs - 1}',
               '--duration', str(duration), '--out', str(out), '--quiet', *extra]
    start = time.perf_counter()
    proc = subprocess.Popen(['nice', '-n', '19', *command] if nice else command, stdout=subprocess.DEVNULL)
    trace = []
    finished = True
    ended = None
    try:
        while ended is None:
            try:
                status = _status(proc.pid)
                done = (out / 'runs.jsonl').read_bytes().count(b'\n') if (out / 'runs.jsonl').exists() else 0
                trace.append([round(time.perf_counter() - start, 1), done, status.get('VmRSS', 0) / 1024,
                              status.get('VmHWM', 0) / 1024])
            except (FileNotFoundError, ProcessLookupError):
                pass  # it has just exited
            next_sample = time.perf_counter() + every
            while ended is None and time.perf_counter() < next_sample:
                time.sleep(0.05)
                pid, status_code, usage = os.wait4(proc.pid, os.WNOHANG)  # not Popen.poll: it would reap the usage
                if pid:
                    ended = status_code, usage
    except KeyboardInterrupt:
        finished = False
        proc.send_signal(signal.SIGINT)
        _, status_code, usage = os.wait4(proc.pid, 0)
        ended = status_code, usage
    status_code, usage = ended
    wall = time.perf_counter() - start
    code = os.waitstatus_to_exitcode(status_code)
    if finished and code != 0:
        raise SystemExit(f'bench/campaign_memory.py: {" ".join(command)} exited with {code}')
    sizes = {p.name: p.stat().st_size for p in out.iterdir() if p.is_file()}
    return {'runs': runs, 'finished': finished, 'peak_rss_mb': usage.ru_maxrss / 1024, 'wall_s': wall,
            'file_bytes': sizes, 'trace_s_runs_rss_mb_peak_mb': trace}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, nargs='+', default=[1000, 10_000, 100_000])
    ap.add_argument('--duration', type=float, default=50.0)
    ap.add_argument('--nice', action='store_true', help='run each campaign at nice -n 19')
    ap.add_argument('--every', type=float, default=5.0, help='s between RSS samples (default 5)')
    ap.add_argument('--keep', type=Path, help='fly the campaigns into this folder (default: a temporary one)')
    ap.add_argument('--out', type=Path, help='result file (default bench/results/campaign-memory-<date>-<host>.json)')
    ap.add_argument('extra', nargs='*', help='more hsv campaign options (after --)')
    args = ap.parse_args()
    started = datetime.now(UTC)
    rows = []
    for runs in args.runs:
        with tempfile.TemporaryDirectory() as tmp:
            folder = (args.keep or Path(tmp)) / f'campaign-{runs}'
            rows.append(campaign(runs, args.duration, folder, args.nice, args.every, args.extra))
        print(f'{runs:>7} runs of {args.duration:g} s: peak RSS {rows[-1]["peak_rss_mb"]:.0f} MB, '
              f'{rows[-1]["wall_s"]:.0f} s' + ('' if rows[-1]['finished'] else ' (stopped before its end)'),
              flush=True)
        if not rows[-1]['finished']:
            break
    ratio = rows[-1]['peak_rss_mb'] / rows[0]['peak_rss_mb']
    print(f'largest / smallest: {ratio:.2f} (target <= {TARGET:g})')
    path = args.out or RESULTS / f'campaign-memory-{started:%Y-%m-%d-%H%M}-{socket.gethostname()}.json'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({
        'started_utc': started.isoformat(timespec='seconds'), 'machine': platform.platform(), 'cpus': os.cpu_count(),
        'command': ' '.join(['bench/campaign_memory.py', *sys.argv[1:]]), 'duration_s': args.duration,
        'nice_19': args.nice, 'campaigns': rows, 'largest_over_smallest': ratio, 'target': TARGET}, indent=1) + '\n')
    print(f'results: {path}')


if __name__ == '__main__':
    main()
