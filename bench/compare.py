"""Before/after throughput: this checkout against another git revision, interleaved in one run.

These VMs change speed by up to 2x within minutes, so numbers from two benchmark
runs cannot be compared. This script checks the other revision out into a
temporary worktree and, in every repetition, runs each engine once from either
tree (each run in a fresh interpreter with that tree on ``PYTHONPATH``), so both
see the same machine. It prints a markdown table of real-time factors (whole run,
start-up included) and the median of the per-repetition speed-ups.

``direct`` times a fresh process's first run (the compiled core's load from the disk cache
included); ``direct_stepping`` the run after a first 1 s one (the stepping alone). With
``--resident`` each tree's runs happen in one interpreter that stays up, the two trees
alternating run by run (the order swapped every repetition), so a pair is seconds apart:
what a machine whose speed changes from one second to the next needs (a fresh
interpreter's start-up puts 3-5 s between two runs); every run after the warm-up then
has warm caches, ``direct`` included.
The campaign engines time ``hsv campaign --cases random0-99`` (``campaign100``) and
``random0-999`` (``campaign1000``) of ``--duration`` s runs, the whole command
(Dask cluster start, report, no plots); their "x real time" is simulated seconds
of all runs over wall seconds.

    .venv/bin/python bench/compare.py 2e96413            # 200 s nominal scenario, 3 repetitions
    .venv/bin/python bench/compare.py HEAD~3 --duration 20 --reps 5
    .venv/bin/python bench/compare.py 379f087 --engines direct inproc inproc_recorded campaign100 campaign1000
    .venv/bin/python bench/compare.py HEAD~1 --resident --engines inproc_recorded --stepping cpu --duration 10 --reps 40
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

#: The timing of one run of one engine in the interpreter of the tree on PYTHONPATH: ``once(engine, duration,
#: stepping)`` gives its wall time (s), or its stepping's (first state to last), or the stepping thread's CPU time.
RUN_DEF = '''
import sys, tempfile, time
from pathlib import Path
from hsv_ros import configuration
_cpu = []
_patched = []


def _time_the_stepping_thread():  # CPU time of the thread that steps (in process: every callback), first state to last
    from hsv_sil.collector import Collector
    on_state = Collector._on_state
    def timed(self, data):
        _cpu[1:] = [time.thread_time()]
        _cpu[:1] = _cpu[:1] or _cpu[1:]
        on_state(self, data)
    Collector._on_state = timed
    _patched.append(True)


def once(engine, duration, stepping):
    duration, stepping = float(duration), {'stepping': True, 'cpu': 'cpu'}.get(stepping)
    values = {**configuration.load_file(configuration.default_params_file()), 'duration': duration}
    if engine in ('direct', 'direct_stepping'):
        from hsv_ros.simulation import simulate
        if engine == 'direct_stepping':  # a first short run: imports, caches (the compiled core's load) out of the time
            simulate({**values, 'duration': 1.0})
        t0 = time.perf_counter(); simulate(values); return time.perf_counter() - t0
    if engine.startswith('campaign'):
        from hsv_sil import cli
        runs = int(engine[len('campaign'):])
        t0 = time.perf_counter()
        code = cli.main(['campaign', '--cases', f'random0-{runs - 1}', '--duration', str(duration), '--quiet',
                         '--no-plot', '--out', tempfile.mkdtemp()])
        assert code == 0, code
        return time.perf_counter() - t0
    try:
        from hsv_sil import suite as sil
    except ImportError:  # a revision before the orchestration had a package of its own
        from hsv_ros.ros import sil
    path = Path(tempfile.mkdtemp()) / 'run.mcap' if engine == 'inproc_recorded' else None
    if stepping == 'cpu' and not _patched:
        _time_the_stepping_thread()
    _cpu.clear()
    t0 = time.perf_counter()
    record = sil.run('processes' if engine == 'processes' else 'inproc', values, record_path=path)
    wall = time.perf_counter() - t0
    return _cpu[-1] - _cpu[0] if stepping == 'cpu' else record.meta.get('stepping_time', wall) if stepping else wall
'''
#: One run in a fresh interpreter: prints its time.
RUN_ONE = RUN_DEF + 'print(once(*sys.argv[1:4]))\n'
#: A resident interpreter of a tree: a run for each line ``engine duration stepping`` it reads, its time printed.
RESIDENT = RUN_DEF + '''
for line in sys.stdin:
    print('time', once(*line.split()), flush=True)  # a run may print lines of its own before
'''


def _env(tree: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.endswith('_DEFAULT_PROFILES_FILE')}
    env.update(PYTHONPATH=str(tree), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return env


def run_one(tree: Path, engine: str, duration: float, stepping: str = 'whole') -> float:
    """Wall-clock seconds of one run of ``engine`` with the code of ``tree`` (``stepping``: of a node suite's
    stepping alone, its first state to its last; ``cpu``: the in-process suite's stepping thread's CPU time
    over its stepping, which a loaded machine disturbs less)."""
    out = subprocess.run([sys.executable, '-c', RUN_ONE, engine, str(duration),
                          stepping], env=_env(tree), cwd=tree,
                         capture_output=True, text=True, timeout=3600)
    if out.returncode != 0:
        raise RuntimeError(f'{tree} {engine}: {out.stderr[-2000:]}')
    return float(out.stdout.strip().splitlines()[-1])


class Resident:
    """An interpreter of ``tree`` that stays up and times a run whenever asked (:data:`RESIDENT`): runs of two
    trees can then alternate within seconds, closer than a fresh interpreter's start-up (3-5 s) lets them."""

    def __init__(self, tree: Path) -> None:
        self.tree = tree
        self.proc = subprocess.Popen([sys.executable, '-c', RESIDENT], env=_env(tree), cwd=tree, text=True,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE)

    def run(self, engine: str, duration: float, stepping: str) -> float:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(f'{engine} {duration} {stepping}\n')
        self.proc.stdin.flush()
        while (line := self.proc.stdout.readline()).split(' ', 1)[0] != 'time':
            if not line:
                raise RuntimeError(f'{self.tree} {engine}: the resident interpreter ended (exit {self.proc.wait()})')
        return float(line.split()[1])

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(60)
        except subprocess.TimeoutExpired:
            self.proc.kill()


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
    ap.add_argument('--resident', action='store_true',
                    help='each tree in one interpreter that stays up (not a fresh one per run), the two alternating '
                         'run by run, the order swapped every repetition: the pairs seconds apart (runs after the '
                         'first of an interpreter: no start-up, warm caches)')
    ap.add_argument('--out', help='also write the results as JSON here '
                    '(bench/results/compare-<revision>-<date>-<host>.json by convention)')
    args = ap.parse_args(argv)
    engines = ['direct', *(e for e in ENGINES[1:] if e in args.engines)]
    with tempfile.TemporaryDirectory(prefix='hsv-compare-') as tmp:
        before = Path(tmp) / 'before'
        subprocess.run(['git', 'worktree', 'add', '--detach', str(before), args.revision], cwd=ROOT, check=True,
                       capture_output=True)
        print(f'before: {args.revision} in {before} (a temporary worktree)', file=sys.stderr)
        trees = {'before': before, 'after': ROOT}
        residents: dict[str, Resident] = {}
        try:
            if args.resident:
                residents = {name: Resident(tree) for name, tree in trees.items()}
            walls: dict[str, dict[str, list[float]]] = {t: {e: [] for e in engines} for t in trees}
            for rep in range(args.reps + 1):  # the first is the warm-up
                for engine in engines:
                    order = list(trees) if rep % 2 or not args.resident else list(trees)[::-1]
                    for name in order:
                        wall = (residents[name].run(engine, args.duration, args.stepping) if residents
                                else run_one(trees[name], engine, args.duration, args.stepping))
                        if rep:
                            walls[name][engine].append(wall)
                print(f'  repetition {rep}/{args.reps}' + (' (warm-up)' if not rep else ''), file=sys.stderr)
        finally:
            for resident in residents.values():
                resident.close()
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
                                              'reps': args.reps, 'resident': args.resident,
                                              'stepping': args.stepping, 'rtf': rtf, 'speedup': speedup,
                                              'ratio_to_direct': ratio}, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
