"""Campaign throughput: the batch engine on Dask against the direct engine, same runs, same cores.

1. ``hsv campaign`` of ``--runs`` random cases (default random0-999) of the paper
   scenario (200 s at 100 Hz, 2 RK4 substeps) with the batch engine on an embedded
   LocalCluster of ``--jobs`` processes: wall time from the command's start to its
   report (cluster start, every chunk, outputs included).
2. The same command with the direct engine on the first ``--scalar-runs`` of those
   runs (a subset, scaled: runs/s is what is compared).
3. Agreement of the two on the runs both flew (largest relative metric difference:
   0, they fly the same compiled loop) and the memory a run in flight needs.

Prints a table and writes ``bench/results/campaign-<date>-<host>.json``.

    .venv/bin/python bench/campaign.py                 # about a minute plus the scalar subset
    .venv/bin/python bench/campaign.py --runs 100 --scalar-runs 4 --duration 20   # a quick look
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import socket
import tempfile
import time
import tracemalloc
from datetime import date
from pathlib import Path

from hsv_sil import cli

RESULTS = Path(__file__).resolve().parent / 'results'
TARGETS = {'wall_s': 60.0, 'speedup_vs_scalar': 20.0}


def _campaign(out: Path, runs: int, duration: float, jobs: int, engine: str) -> tuple[float, dict]:
    args = ['campaign', '--cases', f'random0-{runs - 1}', '--duration', str(duration), '--jobs', str(jobs),
            '--engine', engine, '--out', str(out), '--quiet']
    start = time.perf_counter()
    if cli.main(args) != 0:
        raise SystemExit(f'bench/campaign.py: hsv {" ".join(args)} failed')
    wall = time.perf_counter() - start
    return wall, json.loads((out / 'campaign.json').read_text())


def chunk_memory_per_run(duration: float, runs: int = 3) -> float:
    """Peak bytes one run in flight allocates (its traces: the batch engine keeps only its metrics after),
    flying ``runs`` runs of ``duration`` s one after the other."""
    from hsv_ros.batch import simulate_batch
    simulate_batch([{'duration': 0.01}], threads=1)  # imports and first allocations out of the count
    tracemalloc.start()
    simulate_batch([{'uncertainty_case': f'random{i}', 'duration': duration} for i in range(runs)], threads=1)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return float(peak)


def client_memory(runs: int, metrics: dict) -> float:
    """Peak bytes the command holds for ``runs`` runs: the runs of the spec and their result rows."""
    from hsv_sil.campaign import report
    from hsv_sil.campaign.spec import CampaignSpec
    tracemalloc.start()
    spec = CampaignSpec.from_mapping({'cases': [f'random0-{runs - 1}'], 'duration': 200}, 'bench')
    planned = spec.runs()
    table = report.rows(planned, [{k: (v + i * 1e-9 if isinstance(v, float) else v) for k, v in metrics.items()}
                                  for i in range(runs)])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    del table
    return peak


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=1000)
    ap.add_argument('--scalar-runs', type=int, default=20)
    ap.add_argument('--duration', type=float, default=200.0)
    ap.add_argument('--jobs', type=int, default=os.cpu_count() or 1, help='Dask worker processes (0: in process)')
    ap.add_argument('--memory-runs', type=int, default=100_000,
                    help='runs of the spec whose memory in the command is measured (default 100000)')
    ap.add_argument('--out', type=Path, help='result file (default: bench/results/campaign-<date>-<host>.json)')
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        batch_wall, batch = _campaign(Path(tmp) / 'batch', args.runs, args.duration, args.jobs, 'batch')
        scalar_wall, scalar = _campaign(Path(tmp) / 'direct', args.scalar_runs, args.duration, args.jobs, 'direct')
        row_bytes = len(json.dumps(batch['runs'][0]))
        one = {k: v for k, v in batch['runs'][0].items() if k not in ('index', 'case', 'outcome', 'reason')}
    # Per metric: the largest difference relative to the metric's largest magnitude over these runs.
    differences: dict[str, float] = {}
    pairs = list(zip(batch['runs'], scalar['runs']))
    for b, d in pairs:
        assert b['case'] == d['case'] and b['outcome'] == d['outcome'], (b['case'], b['outcome'], d['outcome'])
    for k, v in scalar['runs'][0].items():
        finite = [(b[k], d[k]) for b, d in pairs if isinstance(v, float) and math.isfinite(d[k])]
        if finite:
            scale = max(abs(d) for _, d in finite)
            diff = max(abs(b - d) for b, d in finite)
            differences[k] = diff / scale if scale > 0 else diff
    worst_metric = max(differences, key=lambda k: differences[k])
    worst_rel = differences[worst_metric]
    runs_per_s = args.runs / batch_wall
    scalar_runs_per_s = args.scalar_runs / scalar_wall
    result = {
        'date': str(date.today()), 'machine': platform.platform(), 'host': socket.gethostname(),
        'cpus': os.cpu_count(), 'load_average_at_end': os.getloadavg(), 'jobs': args.jobs,
        'runs': args.runs, 'sim_seconds': args.duration, 'wall_s': batch_wall,
        'campaign_flying_s': batch['wall_time_s'], 'chunk_size': batch['chunk_size'],
        'runs_per_s': runs_per_s, 'scalar_runs': args.scalar_runs, 'scalar_wall_s': scalar_wall,
        'scalar_runs_per_s': scalar_runs_per_s, 'speedup_vs_scalar': runs_per_s / scalar_runs_per_s,
        'converged': sum(r['outcome'] == 'converged' for r in batch['runs']),
        'max_rel_metric_difference_batch_vs_direct': worst_rel, 'worst_metric': worst_metric,
        'rel_metric_differences_batch_vs_direct': differences,
        'batch_bytes_per_run_in_flight': chunk_memory_per_run(args.duration),
        'result_row_json_bytes': row_bytes, 'client_runs': args.memory_runs,
        'client_bytes': client_memory(args.memory_runs, one),
        'targets': TARGETS,
    }
    rows = [
        ('runs x simulated s', f'{args.runs} x {args.duration:g} s', ''),
        ('batch wall (hsv campaign, all included)', f'{batch_wall:.1f} s', f'< {TARGETS["wall_s"]:g} s'),
        ('  of which flying', f'{batch["wall_time_s"]:.1f} s', ''),
        ('batch runs/s', f'{runs_per_s:.1f}', ''),
        (f'direct runs/s ({args.scalar_runs} runs, same cores)', f'{scalar_runs_per_s:.2f}', ''),
        ('speed-up', f'{result["speedup_vs_scalar"]:.1f}x', f'>= {TARGETS["speedup_vs_scalar"]:g}x'),
        ('converged', f'{result["converged"]}/{args.runs}', ''),
        ('batch vs direct: largest metric difference', f'{worst_rel:.1e} of max |{worst_metric}|', ''),
        ('memory of a run in flight (its traces)', f'{result["batch_bytes_per_run_in_flight"] / 2**20:.1f} MiB', ''),
        ('result per run (JSON)', f'{row_bytes} B', ''),
        (f'command memory for {args.memory_runs:,} runs (spec + results)'.replace(',', ' '),
         f'{result["client_bytes"] / 2**20:.0f} MiB',
         'a few hundred MiB'),
        ('load average at the end', ' '.join(f'{x:.1f}' for x in os.getloadavg()), ''),
    ]
    width = max(len(r[0]) for r in rows)
    print(f'| {"":{width}} | value | target |\n|{"-" * (width + 2)}|---|---|')
    for name, value, target in rows:
        print(f'| {name:{width}} | {value} | {target} |')
    RESULTS.mkdir(exist_ok=True)
    path = args.out or RESULTS / f'campaign-{date.today()}-{socket.gethostname()}.json'
    path.write_text(json.dumps(result, indent=2) + '\n')
    print(f'\nwrote {path}')


if __name__ == '__main__':
    main()
