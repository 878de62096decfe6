"""Where a lock-step period goes in the running in-process suite: a per-period budget by category (issue 33).

The in-process engine (plant, reference, controller and, with ``--record``, the recorder in one
process on one EventsExecutor) flies the nominal scenario under Python's profiler, for a run of
``--duration`` and one of three times it; every function's own time (``tottime``) is put in one
category by where it lives, and the difference between the two runs over the difference of their
periods is the budget of a period (start-up and shut-down cancel):

- ``middleware``: rclpy and its C extension (take, publish, the executor's wake-ups), Fast DDS below it;
- ``decode and checks``: the wire format and the input checks (``hsv_ros.ros.messages``, ``inputs``,
  ``wire``, ``cdr``, ``signals``);
- ``signing``: the run's message codes (``hsv_ros.ros.auth``, hmac, hashlib);
- ``law``: the compiled steps of the plant, the reference and the controller (numba's dispatchers);
- ``recording``: the recorder's path to the file (``hsv_recorder_node``, ``hsv_ros.ros.bag``, mcap);
- ``bookkeeping``: the nodes' own Python (``hsv_*_node``, the rest of ``hsv_ros.ros``, ``hsv_sil``);
- ``other``: the rest (the standard library, numpy).

A deterministic profiler adds a cost to every Python call, so the Python-heavy categories come out
larger than they are: the budget is also given scaled to the period measured without the profiler
in the same run (``scaled_us``), which keeps the shares and the unprofiled total.

    .venv/bin/python bench/budget.py --duration 20 --record
"""
from __future__ import annotations

import argparse
import cProfile
import json
import platform
import pstats
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hsv_ros import configuration

RESULTS = Path(__file__).resolve().parent / 'results'

#: (category, substrings of a function's file or name), the first that matches wins.
CATEGORIES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ('recording', ('hsv_recorder_node', 'hsv_ros/ros/bag', '/mcap/', 'zstandard', 'lz4')),
    ('signing', ('hsv_ros/ros/auth', 'hmac', 'hashlib', '_hashlib', '<built-in method _hashlib')),
    ('decode and checks', ('hsv_ros/ros/messages', 'hsv_ros/ros/inputs', 'hsv_ros/ros/wire', 'hsv_ros/ros/cdr',
                           'hsv_ros/signals', 'struct')),
    ('law', ('numba', 'hsv_ros/plant', 'hsv_ros/reference', 'hsv_ros/control', 'hsv_ros/jit', 'hsv_ros/sensors',
             'hsv_ros/governor', 'hsv_ros/filters', 'hsv_ros/environment', 'hsv_ros/atmosphere')),
    ('middleware', ('rclpy', '_rclpy', 'rpyutils', 'rosidl', 'sensor_msgs', 'rosgraph_msgs', 'builtin_interfaces')),
    ('bookkeeping', ('hsv_plant_node', 'hsv_reference_node', 'hsv_controller_node', 'hsv_foxglove_bridge',
                     'hsv_ros/ros', 'hsv_sil', 'hsv_ros/')),
)


def category(where: str) -> str:
    """The category of a function, from its file and name as pstats gives them."""
    for name, marks in CATEGORIES:
        if any(mark in where for mark in marks):
            return name
    return 'other'


def fly(values: dict[str, Any], record: Path | None) -> tuple[float, int]:
    """One in-process run; ``(stepping time s, periods)``."""
    from hsv_sil import suite

    rec = suite.run('inproc', values, record_path=record, scenario='bench')
    steps = configuration.Config.of(values).step_count
    return float(rec.meta['stepping_time']), steps - 1


def _profiled(values: dict[str, Any], record: Path | None) -> tuple[dict[str, float], dict[str, float], int]:
    """One profiled run: own time by category and by function (s), and its periods."""
    profiler = cProfile.Profile()
    profiler.enable()
    _, periods = fly(values, record)
    profiler.disable()
    by: dict[str, float] = {}
    functions: dict[str, float] = {}
    for (file, line, func), (_cc, _nc, tottime, _ct, _callers) in \
            pstats.Stats(profiler).stats.items():  # type: ignore[attr-defined]
        by[category(f'{file}:{func}')] = by.get(category(f'{file}:{func}'), 0.0) + tottime
        functions[f'{file}:{line}({func})'] = tottime
    return by, functions, periods


def budget(duration: float, record: bool) -> dict[str, Any]:
    """The budget of one period: a run of ``duration`` and one of three times it, both profiled; their
    difference over the difference of their periods leaves the start-up and the shut-down out."""
    from hsv_ros import jit

    jit.compile_all()
    base = {**configuration.load_file(configuration.default_params_file())}
    tmp = Path(tempfile.mkdtemp(prefix='hsv-budget-'))
    path = tmp / 'run.mcap' if record else None
    short, long = {**base, 'duration': duration}, {**base, 'duration': 3 * duration}
    fly(short, path)  # warm-up: imports, discovery paths, caches
    stepping, periods = fly(long, path)
    by_short, fn_short, p_short = _profiled(short, path)
    by_long, fn_long, p_long = _profiled(long, path)
    n = p_long - p_short
    by = {k: max(0.0, by_long.get(k, 0.0) - by_short.get(k, 0.0)) / n for k in by_long}
    fns = {k: (v - fn_short.get(k, 0.0)) / n for k, v in fn_long.items()}
    total = sum(by.values())
    period_us = stepping / periods * 1e6
    ordered = sorted(by.items(), key=lambda kv: -kv[1])
    return {
        'duration_s': [duration, 3 * duration], 'record': record, 'periods': [p_short, p_long],
        'period_us_without_profiler': period_us,
        'period_us_with_profiler': total * 1e6,
        'profiled_us': {k: v * 1e6 for k, v in ordered},
        'scaled_us': {k: v / total * period_us for k, v in ordered},
        'largest': {k: [f'{fns[f] * 1e6:.1f} us {f}' for f in sorted(
            (f for f in fns if category(f) == k), key=lambda f: -fns[f])[:6]] for k, _ in ordered},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=20.0, help='simulated s of the scenario (default 20)')
    parser.add_argument('--record', action='store_true', help='with the recorder (in-process, as hsv sil)')
    parser.add_argument('--out', help='JSON file (default bench/results/budget-<date>-<host>.json)')
    args = parser.parse_args()
    result = {'date': datetime.now(UTC).isoformat(timespec='seconds'), 'host': platform.node(),
              'python': sys.version.split()[0], **budget(args.duration, args.record)}
    out = Path(args.out or RESULTS / f'budget-{datetime.now(UTC):%Y-%m-%d-%H%M}-{platform.node()}.json')
    out.write_text(json.dumps(result, indent=2) + '\n')
    print(f'{result["period_us_without_profiler"]:.0f} us a period without the profiler '
          f'({result["period_us_with_profiler"]:.0f} us with it); per period, scaled to the former:')
    for name, us in result['scaled_us'].items():
        print(f'  {name:18s} {us:7.1f} us')
    print(f'-> {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
