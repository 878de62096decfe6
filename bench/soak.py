"""Soak: every node's resident memory over a long free run, and its growth per hour.

Starts reference, controller, recorder and a free-running plant as processes (as a
deployment runs them), samples each process's RSS (``/proc/<pid>/status``) every
``--every`` seconds, and fits a line to the samples after a warm-up (the first
``--warmup`` seconds: imports, DDS buffers, the first chunk). Prints a table and
writes ``bench/results/soak-<date>-<host>.json``.

    .venv/bin/python bench/soak.py                # 30 minutes at 1x real time
    .venv/bin/python bench/soak.py --minutes 3 --rate 10   # 30 simulated minutes in 3
"""
from __future__ import annotations

import argparse
import json
import socket
import subprocess
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np
import yaml

from hsv_ros import configuration
from hsv_ros.parameters import CONTROLLER, PLANT, RECORDER, REFERENCE
from hsv_ros.ros.domain import lease
from hsv_sil.processes import node_command, node_env

RESULTS = Path(__file__).resolve().parent / 'results'


def rss_bytes(pid: int) -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f'no VmRSS for process {pid}')


def growth_per_hour(t: np.ndarray, rss: np.ndarray) -> float:
    """Slope of the least-squares line through ``(t, rss)``, in bytes per hour."""
    return float(np.polyfit(t, rss, 1)[0] * 3600.0) if len(t) >= 2 else float('nan')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=30.0, help='wall-clock length of the run (default 30)')
    parser.add_argument('--rate', type=float, default=1.0, help='real_time_factor of the free run (default 1)')
    parser.add_argument('--every', type=float, default=5.0, help='s between RSS samples (default 5)')
    parser.add_argument('--warmup', type=float, default=60.0, help='s left out of the fit (default 60)')
    args = parser.parse_args()
    wall = args.minutes * 60.0
    values = {'lockstep': False, 'real_time_factor': args.rate, 'duration': wall * args.rate + 10.0}
    samples: dict[str, list[tuple[float, int]]] = {}
    with lease() as held, tempfile.TemporaryDirectory(prefix='hsv_soak_') as tmp:
        params = Path(tmp) / 'params.yaml'
        params.write_text(yaml.safe_dump(configuration.ros_parameter_file(configuration.Config.of(values), told=True)))
        commands = {
            REFERENCE: node_command(REFERENCE, params),
            CONTROLLER: node_command(CONTROLLER, params),
            RECORDER: [*node_command(RECORDER, None), '-p', f'output:={Path(tmp) / "soak.mcap"}'],
            PLANT: node_command(PLANT, params, '--wait-for', RECORDER),
        }
        procs: dict[str, subprocess.Popen[bytes]] = {}
        try:
            for name, command in commands.items():
                procs[name] = subprocess.Popen(command, env=node_env(held.domain_id), stdout=subprocess.DEVNULL,
                                               stderr=subprocess.DEVNULL)
            start = time.monotonic()
            while (now := time.monotonic() - start) < wall:
                for name, proc in procs.items():
                    if proc.poll() is not None:
                        raise SystemExit(f'soak: {name} exited with code {proc.returncode} after {now:.0f} s')
                    samples.setdefault(name, []).append((now, rss_bytes(proc.pid)))
                time.sleep(args.every)
        finally:
            for proc in procs.values():
                if proc.poll() is None:
                    proc.send_signal(2)
            for proc in procs.values():
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
    rows = {}
    for name, points in samples.items():
        t = np.array([p[0] for p in points])
        rss = np.array([p[1] for p in points], dtype=float)
        kept = t >= min(args.warmup, t[-1] / 2)
        rows[name] = {'rss_start_mb': rss[kept][0] / 2**20, 'rss_end_mb': rss[-1] / 2**20,
                      'growth_mb_per_hour': growth_per_hour(t[kept], rss[kept]) / 2**20, 'samples': int(kept.sum())}
    print(f'| node | RSS after warm-up (MB) | RSS at the end (MB) | growth (MB/h) |  '
          f'({args.minutes:g} min at {args.rate:g}x real time)')
    print('|---|---|---|---|')
    for name, row in rows.items():
        print(f'| {name} | {row["rss_start_mb"]:.1f} | {row["rss_end_mb"]:.1f} | {row["growth_mb_per_hour"]:+.2f} |')
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / f'soak-{date.today()}-{socket.gethostname()}.json'
    out.write_text(json.dumps({'minutes': args.minutes, 'rate': args.rate, 'nodes': rows}, indent=2) + '\n')
    print(f'results: {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
