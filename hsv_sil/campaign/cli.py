"""``hsv campaign``: fly many runs (cases x grids x samples) and write their report.

Every input is checked before anything flies; bad input is one line and exit code 2.
Each chunk's results go to the campaign's folder as the chunk is flown
(:mod:`hsv_sil.campaign.store`), and the report is built from there a row at a time
(:mod:`hsv_sil.campaign.report`): the command's memory does not grow with its runs,
and ``--resume DIR`` continues a campaign that was stopped.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import socket
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from hsv_ros.parameters import ConfigError
from hsv_ros.ros.interrupt import exit_code, stop_word
from hsv_sil.campaign import execute, report, store
from hsv_sil.campaign.spec import SAMPLING, CampaignSpec, expand_cases, load_spec

#: The options that say what a campaign flies (``--resume`` without any of them flies the recorded spec).
SPEC_OPTIONS = ('spec', 'cases', 'grid', 'sample', 'samples', 'seed', 'sampling', 'set', 'params', 'duration',
                'noise_seeds', 'oracle_distance')


def add_parser(sub: Any) -> None:
    """Add ``campaign`` to the ``hsv`` subcommands."""
    p = sub.add_parser('campaign', help='fly many runs (cases x grids x samples) and report them',
                       description=__doc__.splitlines()[0])
    p.add_argument('--spec', metavar='FILE.yaml', help='campaign spec (the options below override it)')
    p.add_argument('--cases', action='append', metavar='LIST',
                   help='uncertainty cases, comma-separated, ranges such as random0-999 (default: nominal)')
    p.add_argument('--grid', action='append', default=[], metavar='NAME=V1,V2,...',
                   help='fly every value of a parameter (repeatable: the product of all grids)')
    p.add_argument('--sample', action='append', default=[], metavar='NAME=LO:HI',
                   help='draw a real parameter in [LO, HI] (repeatable; with --samples)')
    p.add_argument('--samples', type=int, metavar='N', help='number of sampled points')
    p.add_argument('--seed', type=int, metavar='S', help='seed of the draws (default 0)')
    p.add_argument('--sampling', choices=SAMPLING, help='Latin hypercube (default) or independent uniform draws')
    p.add_argument('-p', '--set', action='append', default=[], metavar='NAME:=VALUE',
                   help='override one parameter for every run (repeatable)')
    p.add_argument('--params', help='ROS 2 parameter file (default: config/hsv_params.yaml)')
    p.add_argument('--duration', type=float, help='run length in s')
    p.add_argument('--noise-seeds', action='store_true', default=None,
                   help='each run its own sensor_seed and turbulence_seed (seed * 1000000 + run index)')
    p.add_argument('--oracle-distance', action='store_true', default=None,
                   help="also fly each run's oracle twin (controller oracle on the same flight) and report the "
                        'distance to it (oracle_L2_*)')
    p.add_argument('--engine', choices=execute.ENGINES, default='batch',
                   help='batch: the runs of a task on threads, one per core of its worker (default); '
                        'direct: one run at a time. Both fly the same compiled loop: the same bits')
    p.add_argument('--jobs', type=int, default=None,
                   help='worker processes of an embedded Dask LocalCluster; 0: fly in this process, without '
                        'Dask. Default: in this process, one thread per core (the compiled loop releases the '
                        'GIL; a cluster would only add its start), or one worker per core when a controller '
                        'flies interpreted')
    p.add_argument('--scheduler', metavar='tcp://HOST:PORT', help='fly on this running Dask cluster instead')
    p.add_argument('--chunk-size', type=int, metavar='N', help='runs per task, whose rows go to disk together '
                   f'(default: on Dask about four tasks a worker, at most {execute.DEFAULT_CHUNK} runs each; in '
                   f'process at most {execute.IN_PROCESS_CHUNK})')
    p.add_argument('--out', help='output folder (default: runs/campaign-<timestamp>)')
    p.add_argument('--resume', metavar='DIR', help='continue the campaign in DIR (stopped before its end): fly the '
                   'runs it has not flown, then write its report; a spec given as well must be the one recorded there')
    p.add_argument('--mcap-worst', type=int, default=0, metavar='K',
                   help='re-fly the K worst runs with the direct engine and record them to MCAP')
    p.add_argument('--no-plot', action='store_true', help='no figures')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.set_defaults(func=cmd_campaign)


def _pairs(items: list[str], option: str, sep: str) -> dict[str, str]:
    out = {}
    for item in items:
        name, found, text = item.partition(sep)
        if not found or not name.strip():
            raise ConfigError(f'{option} {item!r}: expected NAME{sep}...')
        out[name.strip()] = text
    return out


def spec_from_args(args: argparse.Namespace) -> CampaignSpec:
    """The campaign of the command line (over ``--spec``), validated."""
    base = load_spec(args.spec) if args.spec else CampaignSpec()
    data: dict[str, Any] = {'cases': base.cases, 'variants': dict(base.variants), 'grid': dict(base.grid),
                            'sample': dict(base.sample), 'samples': base.samples, 'seed': base.seed,
                            'sampling': base.sampling, 'set': dict(base.set), 'params': base.params,
                            'duration': base.duration, 'noise_seeds': base.noise_seeds,
                            'oracle_distance': base.oracle_distance}
    if args.cases:
        data['cases'] = expand_cases(args.cases)
    for name, text in _pairs(args.grid, '--grid', '=').items():
        data['grid'][name] = [v for v in text.split(',') if v.strip()]
    for name, text in _pairs(args.sample, '--sample', '=').items():
        data['sample'][name] = text
    data['set'].update(_pairs(args.set, '-p', ':='))
    for key in ('samples', 'seed', 'sampling', 'params', 'duration', 'noise_seeds', 'oracle_distance'):
        if getattr(args, key) is not None:
            data[key] = getattr(args, key)
    return CampaignSpec.from_mapping(data, 'command line')


def _machine() -> dict[str, Any]:
    return {'host': socket.gethostname(), 'platform': platform.platform(), 'cpus': os.cpu_count(),
            'python': platform.python_version()}


def _provenance() -> dict[str, str]:
    from hsv_ros.provenance import HSV_ROS_VERSION, git_revision
    return {'hsv_ros_version': HSV_ROS_VERSION, 'git_revision': git_revision(),
            'code_fingerprint': execute.code_fingerprint()}


class _Bar:
    """tqdm over runs on stderr (when it is a terminal), fed with the absolute number of runs done."""

    def __init__(self, total: int, quiet: bool, initial: int) -> None:
        from tqdm import tqdm  # type: ignore[import-untyped]
        self.bar = tqdm(total=total, initial=initial, unit='run', disable=quiet or not sys.stderr.isatty(),
                        file=sys.stderr, dynamic_ncols=True,
                        bar_format='{l_bar}{bar}| {n:.0f}/{total} runs [{elapsed}<{remaining}, {rate_fmt}]')

    def __call__(self, done: float) -> None:
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def _fly(args: argparse.Namespace, base: dict[str, Any], spec: CampaignSpec, rows: store.Rows,
         interpreted: list[str]) -> dict[str, Any]:
    """Fly the runs not in ``rows`` yet, chunk by chunk, each chunk's rows appended as it is flown;
    return where they flew."""
    jobs = args.jobs
    if jobs is None:
        jobs = (os.cpu_count() or 1) if interpreted else 0
    already = rows.done
    remaining = len(rows.offsets) - already
    bar = _Bar(len(rows.offsets), args.quiet, already)

    def parts(size: int) -> Any:
        todo = (run for run in spec.iter_runs() if not rows.flown(run.index))
        return ((chunk, [run.overrides() for run in chunk]) for chunk in execute.batches(todo, size))

    try:
        if jobs == 0 and args.scheduler is None:
            from hsv_ros.batch import default_threads
            size = args.chunk_size or max(1, min(remaining, execute.IN_PROCESS_CHUNK))
            threads = 1 if args.engine == 'direct' else default_threads()
            for chunk, metrics in execute.fly(base, parts(size), args.engine, None, lambda d: bar(already + d),
                                              spec.oracle_distance):
                rows.append(report.rows(chunk, metrics, base))
            return {'scheduler': f'in process ({threads} thread{"s" if threads > 1 else ""})', 'workers': 1,
                    'chunk_size': size}
        with execute.dask_client(args.scheduler, jobs) as client:
            workers = execute.check_workers(client)
            size = args.chunk_size or execute.default_chunk_size(remaining, workers, args.engine)
            for chunk, metrics in execute.fly(base, parts(size), args.engine, client, lambda d: bar(already + d),
                                              spec.oracle_distance):
                rows.append(report.rows(chunk, metrics, base))
            return {'scheduler': args.scheduler or f'LocalCluster ({jobs} process{"es" if jobs != 1 else ""})',
                    'workers': workers, 'chunk_size': size}
    finally:
        bar.close()


def record_worst(base: dict[str, Any], spec: CampaignSpec, summary: report.Summary, k: int, out: Path) -> list[str]:
    """Re-fly the ``k`` worst runs with the direct engine into ``out/worst/<run>-<case>.mcap``.

    :return: lines saying where each went and how its metrics compare with the campaign's.
    """
    from hsv_ros import metrics
    from hsv_ros.ros.run_bag import run_metadata, write_run
    from hsv_ros.simulation import simulate
    folder = out / 'worst'
    folder.mkdir(exist_ok=True)
    lines = []
    for row in summary.worst.rows()[:k]:
        run = spec.run(row['index'])
        values = run.values(base)
        record = simulate(values)
        path = folder / f'{run.index}-{run.case}.mcap'
        write_run(record, path, run_metadata(values, 'direct', 'campaign'))
        again = metrics.compute(record, values)
        worst_rel = max((abs(again[n] - row[n]) / max(abs(row[n]), 1e-300) for n in again
                         if isinstance(again[n], float) and math.isfinite(again[n])), default=0.0)
        lines.append(f'{path}: run {run.index} ({row["outcome"]}), direct-engine metrics within '
                     f'{worst_rel:.1e} of the campaign\'s')
    return lines


def interpreted_controllers(base: dict[str, Any], spec: CampaignSpec) -> list[str]:
    """The controllers of the campaign without a compiled step (flown interpreted, never refused)."""
    from hsv_ros.configuration import Config
    from hsv_ros.control.registry import is_compiled
    default = base.get('controller', Config().controller)
    named = {default, *spec.grid.get('controller', []), *(v['controller'] for v in spec.variants.values()
                                                          if 'controller' in v)}
    return sorted(n for n in named if not is_compiled(n))


def _spec_and_folder(args: argparse.Namespace) -> tuple[CampaignSpec, Path, dict[str, Any] | None]:
    """The spec to fly, its folder and, with ``--resume``, the plan recorded there."""
    if args.resume is None:
        return spec_from_args(args), Path(args.out or f'runs/campaign-{time.strftime("%Y%m%d-%H%M%S")}'), None
    folder = Path(args.resume)
    recorded = store.read_plan(folder)
    if args.out is not None and Path(args.out).resolve() != folder.resolve():
        raise ConfigError(f'--resume {folder} writes into {folder}: leave out --out {args.out}')
    given = any(getattr(args, k) not in (None, []) for k in SPEC_OPTIONS)
    spec = spec_from_args(args) if given else CampaignSpec.from_mapping(recorded['spec'], str(folder / store.PLAN))
    return spec, folder, recorded


def cmd_campaign(args: argparse.Namespace) -> int:
    if args.jobs is not None and args.jobs < 0:
        raise ConfigError(f'--jobs must be >= 0, got {args.jobs}')
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ConfigError(f'--chunk-size must be >= 1, got {args.chunk_size}')
    if args.mcap_worst < 0:
        raise ConfigError(f'--mcap-worst must be >= 0, got {args.mcap_worst}')
    spec, out, recorded = _spec_and_folder(args)
    n = spec.run_count()
    for _ in spec.iter_runs():  # every run's combination checked before anything flies
        pass
    base = spec.base_values()
    plan = {'spec': spec.to_dict(), 'parameters': base, 'runs': n, 'code_fingerprint': execute.code_fingerprint()}
    if recorded is None:
        store.create(out, plan)
    else:
        store.check_same(out, recorded, plan)
    rows = store.Rows(out, n)
    flown = n - rows.done
    interpreted = interpreted_controllers(base, spec)
    for name in interpreted:
        print(f'hsv campaign: controller {name!r} has no compiled step: its runs fly interpreted with the direct '
              f'engine\'s loop, one at a time on each worker ({args.engine} engine)', file=sys.stderr)
    start = time.perf_counter()
    with ThreadPoolExecutor(1) as pool:  # git waits while the runs fly
        provenance = pool.submit(_provenance)
        try:
            where = _fly(args, base, spec, rows, interpreted)
        except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (hsv_ros.ros.interrupt)
            print(f'hsv campaign: {stop_word(exit_code(exc))} with {rows.done} of {n} runs flown; continue with '
                  f'hsv campaign --resume {out}', file=sys.stderr)
            return exit_code(exc)
        wall = time.perf_counter() - start
        document = {'spec': spec.to_dict(), 'engine': args.engine, **where, 'machine': _machine(),
                    **provenance.result(), 'wall_time_s': wall, 'runs_flown': flown, 'duration_s': base['duration'],
                    'parameters': base}
    summary = report.Summary(spec, args.mcap_worst)
    report.write_tables(out, document, zip(spec.iter_runs(), rows.in_order(), strict=True), rows.names(), summary)
    figures = [] if args.no_plot else [str(p) for p in report.figures(summary, out)]
    (out / 'report.md').write_text(report.report_markdown(document, summary, figures))
    c = summary.counts
    print(f'{n} runs' + (f' ({n - flown} flown before)' if flown != n else '')
          + f', engine {args.engine}, {where["workers"]} worker(s) ({where["scheduler"]}): {wall:.1f} s wall '
          f'({flown / wall:.1f} runs/s); converged {c["converged"]}, not converged {c["not converged"]}, '
          f'diverged {c["diverged"]}')
    print(report.percentile_table(summary))
    if args.mcap_worst:
        for line in record_worst(base, spec, summary, args.mcap_worst, out):
            print(line)
    print(f'results: {out}/campaign.json, {out}/runs.csv, {out}/report.md'
          + (f'; figures: {", ".join(figures)}' if figures else ''))
    return 0
