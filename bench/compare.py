"""Before/after throughput: this checkout against another git revision, interleaved in one run.

These VMs change speed by up to 2x within minutes, so numbers from two benchmark
runs cannot be compared. This script checks the other revision out into a
temporary worktree and, in every repetition, runs each engine once from either
tree (each run in a fresh interpreter with that tree on ``PYTHONPATH``), so both
see the same machine. It prints a markdown table of real-time factors (whole run,
start-up included) and the median of the per-repetition speed-ups.

``direct`` times a fresh process's first run (the compiled core's load from the disk cache
included); ``direct_stepping`` the run after a first 1 s one (the stepping alone).
The campaign engines time ``hsv campaign --cases random0-99`` (``campaign100``) and
``random0-999`` (``campaign1000``) of ``--duration`` s runs, the whole command
(Dask cluster start, report, no plots); their "x real time" is simulated seconds
of all runs over wall seconds.

    .venv/bin/python bench/compare.py 2e96413            # 200 s nominal scenario, 3 repetitions
    .venv/bin/python bench/compare.py HEAD~3 --duration 20 --reps 5
    .venv/bin/python bench/compare.py 379f087 --engines direct inproc inproc_recorded campaign100 campaign1000
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENGINES = ('direct', 'direct_stepping', 'inproc', 'inproc_recorded', 'processes', 'campaign100', 'campaign1000')
#: Runs of each campaign engine.
CAMPAIGN_RUNS = {'campaign100': 100, 'campaign1000': 1000}

#: One run of one engine, timed, in the interpreter of the tree on PYTHONPATH; prints the wall time (s).
RUN_ONE = '''
import sys, tempfile, time
from pathlib import Path
from hsv_ros import configuration, parameters
engine, duration, stepping = sys.argv[1], float(sys.argv[2]), {'stepping': True, 'cpu': 'cpu'}.get(sys.argv[3])
values = {**configuration.load_file(configuration.default_params_file()), 'duration': duration}
if engine in ('direct', 'direct_stepping'):
    from hsv_ros.simulation import simulate
    if engine == 'direct_stepping':  # a first short run: imports, caches (the compiled core's load) out of the time
        simulate({**values, 'duration': 1.0})
    t0 = time.perf_counter(); simulate(values); print(time.perf_counter() - t0)
elif engine.startswith('campaign'):
    from hsv_sil import cli
    runs = int(engine[len('campaign'):])
    t0 = time.perf_counter()
    code = cli.main(['campaign', '--cases', f'random0-{runs - 1}', '--duration', str(duration), '--quiet',
                     '--no-plot', '--out', tempfile.mkdtemp()])
    assert code == 0, code
    print(time.perf_counter() - t0)
else:
    try:
        from hsv_sil import suite as sil
    except ImportError:  # a revision before the orchestration had a package of its own
        from hsv_ros.ros import sil
    path = Path(tempfile.mkdtemp()) / 'run.mcap' if engine == 'inproc_recorded' else None
    cpu = []
    if stepping == 'cpu':  # CPU time of the thread that steps (in process: every callback), first state to last
        from hsv_sil.collector import Collector
        on_state = Collector._on_state
        def timed(self, data):
            cpu[1:] = [time.thread_time()]
            cpu[:1] = cpu[:1] or cpu[1:]
            on_state(self, data)
        Collector._on_state = timed
    t0 = time.perf_counter()
    record = sil.run('processes' if engine == 'processes' else 'inproc', values, record_path=path)
    wall = time.perf_counter() - t0
    print(cpu[-1] - cpu[0] if stepping == 'cpu' else record.meta.get('stepping_time', wall) if stepping else wall)
'''


def run_one(tree: Path, engine: str, duration: float, stepping: str = 'whole') -> float:
    """Wall-clock seconds of one run of ``engine`` with the code of ``tree`` (``stepping``: of a node suite's
    stepping alone, its first state to its last; ``cpu``: the in-process suite's stepping thread's CPU time
    over its stepping, which a loaded machine disturbs less)."""
    env = {k: v for k, v in os.environ.items() if not k.endswith('_DEFAULT_PROFILES_FILE')}
    env.update(PYTHONPATH=str(tree), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    out = subprocess.run([sys.executable, '-c', RUN_ONE, engine, str(duration),
                          stepping], env=env, cwd=tree,
                         capture_output=True, text=True, timeout=3600)
    if out.returncode != 0:
        raise RuntimeError(f'{tree} {engine}: {out.stderr[-2000:]}')
    return float(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('revision', help='git revision to compare against (the "before")')
    ap.add_argument('--duration', type=float, default=200.0, help='scenario length, s (default 200)')
    ap.add_argument('--reps', type=int, default=3, help='repetitions (default 3)')
    ap.add_argument('--engines', nargs='+', choices=ENGINES, default=list(ENGINES), metavar='ENGINE',
                    help=f'engines to run (default all: {", ".join(ENGINES)}); direct is always run')
    ap.add_argument('--stepping', choices=('whole', 'stepping', 'cpu'), nargs='?', const='stepping', default='whole',
                    help='time the node suites\' stepping alone (first state to last), not the whole run; '
                         '"cpu": the CPU time of the in-process suites\' stepping thread over it')
    ap.add_argument('--out', help='also write the results as JSON here '
                    '(bench/results/compare-<revision>-<date>-<host>.json by convention)')
    args = ap.parse_args(argv)
    engines = ['direct', *(e for e in ENGINES[1:] if e in args.engines)]
    with tempfile.TemporaryDirectory(prefix='hsv-compare-') as tmp:
        before = Path(tmp) / 'before'
        subprocess.run(['git', 'worktree', 'add', '--detach', str(before), args.revision], cwd=ROOT, check=True,
                       capture_output=True)
        print(f'before: {args.revision} in {before} (a temporary worktree)', file=sys.stderr)
        try:
            trees = {'before': before, 'after': ROOT}
            walls: dict[str, dict[str, list[float]]] = {t: {e: [] for e in engines} for t in trees}
            for rep in range(args.reps + 1):  # the first is the warm-up
                for engine in engines:
                    for name, tree in trees.items():
                        wall = run_one(tree, engine, args.duration, args.stepping)
                        if rep:
                            walls[name][engine].append(wall)
                print(f'  repetition {rep}/{args.reps}' + (' (warm-up)' if not rep else ''), file=sys.stderr)
        finally:
            subprocess.run(['git', 'worktree', 'remove', '--force', str(before)], cwd=ROOT, capture_output=True)
    rtf = {t: {e: [args.duration * CAMPAIGN_RUNS.get(e, 1) / w for w in walls[t][e]] for e in engines}
           for t in trees}
    speedup = {e: statistics.median(b / a for b, a in zip(walls['before'][e], walls['after'][e])) for e in engines}
    ratio = {t: {e: statistics.median(d / w for d, w in zip(walls[t]['direct'], walls[t][e])) for e in engines[1:]
                 if e not in CAMPAIGN_RUNS} for t in trees}
    print(f'\n{args.duration:g} s nominal scenario, {args.reps} interleaved repetitions'
          + {'whole': '', 'stepping': ' (node suites: stepping alone)',
             'cpu': ' (node suites: CPU time of the stepping thread)'}[args.stepping] + '; '
          f'before = {args.revision}, after = this checkout\n')
    print('| engine | before: x real time | after: x real time | speed-up | before / direct | after / direct |')
    print('|---|---|---|---|---|---|')
    for e in engines:
        cells = [f'{statistics.median(rtf[t][e]):.1f} ({min(rtf[t][e]):.1f}-{max(rtf[t][e]):.1f})' for t in trees]
        ratios = [f'{ratio[t][e]:.2f}' if e in ratio[t] else '1' if e == 'direct' else '-' for t in trees]
        print(f'| {e} | {cells[0]} | {cells[1]} | {speedup[e]:.2f}x | {ratios[0]} | {ratios[1]} |')
    if args.out:
        Path(args.out).write_text(json.dumps({'revision': args.revision, 'duration': args.duration,
                                              'reps': args.reps, 'rtf': rtf, 'speedup': speedup,
                                              'ratio_to_direct': ratio}, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
