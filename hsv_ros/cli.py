"""The ``hsv`` tool: ``hsv sil``, ``hsv info``, ``hsv replay``, ``hsv plot``.

ROS-dependent subcommands import the ROS glue lazily, so ``hsv sil --engine
direct`` and ``hsv --help`` work without touching rclpy.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import yaml

from hsv_ros import metrics, parameters
from hsv_ros.progress import Progress
from hsv_ros.scenarios import SCENARIOS, get_scenario

ENGINES = ('inproc', 'processes', 'direct')


class UsageError(Exception):
    """Bad command-line input: printed as one line, exit code 2."""


def _parse_set(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition(':=') if ':=' in item else item.partition('=')
        if not sep or not name:
            raise UsageError(f'-p {item!r}: expected NAME:=VALUE')
        out[name.strip()] = yaml.safe_load(text)
    return out


def run_values(args: argparse.Namespace) -> tuple[dict[str, Any], list[str]]:
    """Parameter values shared by every case, and the cases to fly."""
    scenario = get_scenario(args.scenario)
    values = parameters.load_file(args.params) if args.params else parameters.load_file(
        parameters.default_params_file())
    values.update(scenario.overrides)
    values.update(parameters.validate(_parse_set(args.set), 'command line'))
    if args.duration is not None:
        values.update(parameters.validate({'duration': args.duration}, '--duration'))
    cases = args.case or list(scenario.cases)
    for case in cases:
        parameters.validate({'uncertainty_case': case}, '--case')
    return values, cases


def _fly(engine: str, values: dict[str, Any], record_path: Path | None, progress: Any) -> Any:
    if engine == 'direct':
        from hsv_ros.simulation import simulate
        record = simulate(values, progress=progress)
        if record_path is not None:
            from hsv_ros.ros.run_bag import write_run
            write_run(record, record_path)
        return record
    from hsv_ros.ros import sil
    return sil.run(engine, values, record_path=record_path, progress=progress)


def _fly_case(engine: str, values: dict[str, Any], record_path: Path | None,
              progress: Any) -> tuple[dict[str, Any], float]:
    start = time.perf_counter()
    record = _fly(engine, values, record_path, progress)
    return metrics.compute(record, values), time.perf_counter() - start


def _fly_case_quietly(job: tuple[str, dict[str, Any], Path | None]) -> tuple[dict[str, Any], float]:
    return _fly_case(*job, None)


def cmd_sil(args: argparse.Namespace) -> int:
    values, cases = run_values(args)
    out = Path(args.out or f'runs/{datetime.now():%Y%m%d-%H%M%S}')
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(args.engine, {**values, 'uncertainty_case': case},
             None if args.no_record else out / f'{case}.mcap') for case in cases]
    results: dict[str, dict[str, Any]] = {}
    timings: dict[str, float] = {}
    if args.jobs > 1 and args.engine == 'direct':
        from multiprocessing import get_context
        with get_context('spawn').Pool(args.jobs) as pool:
            for case, (m, wall) in zip(cases, pool.map(_fly_case_quietly, jobs)):
                results[case], timings[case] = m, wall
    else:
        progress = Progress(len(cases), values['duration'], enabled=not args.quiet)
        for i, (case, job) in enumerate(zip(cases, jobs)):
            progress.start_case(i, case)
            results[case], timings[case] = _fly_case(*job, progress.update)
        progress.finish()
    (out / 'metrics.json').write_text(json.dumps(results, indent=2) + '\n')
    run_info = {'scenario': args.scenario, 'engine': args.engine, 'cases': cases,
                'parameters': values, 'wall_time_s': timings,
                'recordings': {} if args.no_record else {c: f'{c}.mcap' for c in cases}}
    (out / 'run.json').write_text(json.dumps(run_info, indent=2) + '\n')
    print(metrics.table(results))
    total = sum(timings.values())
    print(f'\n{len(cases)} case(s), {values["duration"]:.0f} s each, engine {args.engine}: '
          f'{total:.1f} s of compute ({len(cases) * values["duration"] / total:.0f}x real time)')
    print(f'results: {out}/metrics.json' + ('' if args.no_record else f'; recordings: {out}/<case>.mcap'))
    failed = [c for c, m in results.items() if not m['completed']]
    if failed:
        print(f'hsv sil: run(s) did not complete: {", ".join(failed)}', file=sys.stderr)
    return 1 if failed else 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='hsv', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)

    sil = sub.add_parser('sil', help='fly a scenario (direct engine or the ROS 2 node suite) and report metrics')
    sil.add_argument('--scenario', default='paper', choices=sorted(SCENARIOS), help='scenario (default: paper)')
    sil.add_argument('--engine', default='inproc', choices=ENGINES,
                     help='inproc: nodes in one process; processes: one process per node; direct: no ROS')
    sil.add_argument('--case', action='append', help='uncertainty case to fly (repeatable; default: the scenario set)')
    sil.add_argument('--out', help='output folder (default: runs/<timestamp>)')
    sil.add_argument('--params', help='ROS 2 parameter file (default: config/hsv_params.yaml)')
    sil.add_argument('-p', '--set', action='append', default=[], metavar='NAME:=VALUE',
                     help='override one parameter (repeatable)')
    sil.add_argument('--duration', type=float, help='run length in s (overrides the scenario)')
    sil.add_argument('--no-record', action='store_true', help='do not write MCAP recordings')
    sil.add_argument('--jobs', type=int, default=1, help='direct engine: fly this many cases in parallel')
    sil.add_argument('--quiet', action='store_true', help='no progress output')
    sil.set_defaults(func=cmd_sil)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, parameters.ConfigError) as exc:
        print(f'hsv {args.command}: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'hsv {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
