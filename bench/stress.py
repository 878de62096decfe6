"""Stress: the process-engine and signal tests, run again and again with busy loops beside them.

A flaky test fails now and then on a loaded machine; this runs the tests that start node
processes, signal them and wait on them (``tests/test_nodes_process.py``, the recorder's signal
tests, the process engine's runs) ``--runs`` times, each time in a fresh pytest, while
``--busy`` processes spin (``while True: pass``) on the same cores, and counts every
failure by test. It also counts the marks of an abort (SIGABRT: rclpy 7.1's EventsExecutor
aborting in its destructor, :func:`hsv_ros.ros.node_params._never_destroyed`) anywhere in the
output, and the node processes that passed their teardown deadline (:mod:`hsv_ros.ros.teardown`:
each writes its stacks to a folder of the run's, kept in the result). Prints a table and writes
``bench/results/stress-<date>-<host>.json``.

    .venv/bin/python bench/stress.py                 # 50 runs, 2 busy loops
    .venv/bin/python bench/stress.py --runs 5 --busy 0
    .venv/bin/python bench/stress.py --jobs 4        # 4 pytest runs at a time (each leases its own domains)
"""
from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import queue
import socket
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from datetime import UTC, datetime
from datetime import time as time_of_day
from pathlib import Path

from hsv_ros.ros import teardown

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).resolve().parent / 'results'
#: The tests that start node processes and stop them with signals.
TESTS = (
    'tests/test_nodes_process.py',
    'tests/test_recorder_node.py::test_recorder_process_finishes_the_file_on_a_signal',
    'tests/test_recorder_node.py::test_a_stop_while_the_recorder_subscribes_still_finishes_the_file',
    'tests/test_sil_runs.py::test_processes_lockstep_equals_the_direct_engine',
    'tests/test_sil_runs.py::test_processes_recording_is_complete_and_says_how_it_was_made',
)
ABORT_MARKS = ('SIGABRT', 'Destroying callback manager')  #: what an abort leaves in the output


def outcomes(junit: Path) -> dict[str, str]:
    """``{test id: passed | failed | error | skipped}`` of a pytest JUnit XML file."""
    out = {}
    for case in ET.parse(junit).getroot().iter('testcase'):
        name = f'{case.get("classname", "")}::{case.get("name", "")}'
        kinds = {child.tag for child in case}
        out[name] = next((k for k in ('failure', 'error', 'skipped') if k in kinds), 'passed')
        out[name] = {'failure': 'failed'}.get(out[name], out[name])
    return out


def summarize(runs: list[dict], options: argparse.Namespace, started: datetime, out: Path) -> dict:
    """The result so far, written to ``out`` (after every run: a stress run stopped early keeps what it has)."""
    failures: dict[str, int] = {}
    for r in runs:
        for name in r['failed']:
            failures[name] = failures.get(name, 0) + 1
    summary = {'started': started.isoformat(timespec='seconds'), 'host': socket.gethostname(),
               'cpus': os.cpu_count(), 'busy_loops': options.busy, 'jobs': options.jobs, 'runs': len(runs),
               'tests': options.tests,
               'test_executions': sum(r['tests'] for r in runs),
               'failed_runs': sum(1 for r in runs if r['failed'] or r['exit']),
               'failures': failures, 'abort_marks': sum(r['abort_marks'] for r in runs),
               'teardown_deadlines': sum(len(r['teardown_deadlines']) for r in runs),
               'wall_s': round(sum(r['wall_s'] for r in runs), 1), 'per_run': runs}
    out.write_text(json.dumps(summary, indent=1) + '\n')
    return summary


def domain_slices(jobs: int) -> queue.Queue[str]:
    """``jobs`` disjoint slices ``LO-HI`` of the test domains (``HSV_TEST_DOMAINS``, else tests/conftest.py's):
    a test session picks its domains by a counter of its own, so two at a time must not share a range."""
    first, last = (int(x) for x in os.environ.get('HSV_TEST_DOMAINS', '102-232').split('-'))
    span = (last - first + 1) // jobs
    if span < 1:
        raise SystemExit(f'stress.py: {jobs} jobs need {jobs} test domains at least ({first}-{last})')
    free: queue.Queue[str] = queue.Queue()
    for j in range(jobs):
        free.put(f'{first + j * span}-{first + (j + 1) * span - 1}')
    return free


def one_run(i: int, tmp: Path, tests: list[str], until: datetime | None,
            domains: queue.Queue[str]) -> tuple[dict, subprocess.CompletedProcess] | None:
    """Run ``tests`` once in a fresh pytest on a slice of ``domains`` of its own; its outcome (:func:`outcomes`)
    and the finished process (``None``: not started, ``until`` has passed)."""
    if until is not None and datetime.now(UTC) >= until:
        return None
    junit = tmp / f'run{i}.xml'
    dumps = tmp / f'run{i}-teardown'
    dumps.mkdir()
    t0 = time.monotonic()
    mine = domains.get()
    try:
        proc = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-n', '0',
                               f'--junitxml={junit}', *tests], cwd=ROOT, capture_output=True, text=True,
                              env={**os.environ, 'HSV_TEST_DOMAINS': mine, teardown.DUMPS: str(dumps)})
    finally:
        domains.put(mine)
    late = sorted(d for d in dumps.iterdir() if d.stat().st_size)
    wall = time.monotonic() - t0
    result = outcomes(junit) if junit.exists() else {}
    failed = sorted(name for name, kind in result.items() if kind in ('failed', 'error'))
    return {'run': i, 'exit': proc.returncode, 'wall_s': round(wall, 1), 'tests': len(result),
            'passed': sum(1 for k in result.values() if k == 'passed'),
            'skipped': sum(1 for k in result.values() if k == 'skipped'), 'failed': failed,
            'abort_marks': sum(proc.stdout.count(mark) for mark in ABORT_MARKS), 'log': '',
            'teardown_deadlines': [d.read_text() for d in late],
            'ended': datetime.now(UTC).isoformat(timespec='seconds'), 'load': round(os.getloadavg()[0], 1)}, proc


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=50, help='pytest runs of the tests (default 50)')
    parser.add_argument('--busy', type=int, default=2, help='busy loops beside them (default 2)')
    parser.add_argument('--tests', nargs='*', default=list(TESTS), help='pytest node ids (default: see TESTS)')
    parser.add_argument('--jobs', type=int, default=1, help='pytest runs at a time (default 1; most of a run waits '
                        'on its node processes, and each test leases its own ROS domain)')
    parser.add_argument('--out', type=Path, help='result JSON (default bench/results/stress-<date>-<host>.json)')
    parser.add_argument('--until', type=lambda t: datetime.combine(datetime.now(UTC).date(),
                                                                  time_of_day.fromisoformat(t), UTC),
                        help='start no run after this UTC time of today (HH:MM)')
    options = parser.parse_args()
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(options.busy)]
    started = datetime.now(UTC)
    runs: list[dict] = []
    out = options.out or RESULTS / f'stress-{started:%Y-%m-%d-%H%M}-{socket.gethostname()}.json'
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with tempfile.TemporaryDirectory() as tmp, concurrent.futures.ThreadPoolExecutor(options.jobs) as pool:
            domains = domain_slices(options.jobs)
            pending = [pool.submit(one_run, i, Path(tmp), options.tests, options.until, domains)
                       for i in range(options.runs)]
            for future in concurrent.futures.as_completed(pending):
                done = future.result()
                if done is None:
                    continue  # not started: past --until
                run, proc = done
                if run['failed'] or run['exit']:  # the whole output beside the result
                    log = out.with_name(f'{out.stem}-run{run["run"]}.log')
                    log.write_text(proc.stdout + proc.stderr)
                    run['log'] = str(log)
                runs.append(run)
                failed = run['failed']
                print(f'run {len(runs)}/{options.runs} (#{run["run"]}): exit {proc.returncode}, {run["passed"]} '
                      f'passed, {run["skipped"]} skipped, {len(failed)} failed'
                      f'{": " + ", ".join(failed) if failed else ""}, {run["wall_s"]:.0f} s, ended {run["ended"]}, '
                      f'load {run["load"]}, {len(run["teardown_deadlines"])} past the teardown deadline', flush=True)
                summary = summarize(runs, options, started, out)
    finally:
        for p in busy:
            p.kill()
            p.wait()
    summary = summarize(runs, options, started, out)
    tests, failures = summary['test_executions'], summary['failures']
    print(f'{len(runs)} runs, {tests} test executions, {summary["failed_runs"]} runs with a failure, '
          f'{summary["abort_marks"]} SIGABRT marks, {summary["teardown_deadlines"]} node processes past their '
          f'teardown deadline; {out}')
    for name, n in sorted(failures.items()):
        print(f'  {n:3d}x {name}')
    return 1 if summary['failed_runs'] else 0


if __name__ == '__main__':
    sys.exit(main())
