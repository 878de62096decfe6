"""hsv_ros benchmarks, measured side by side in one run on one machine.

1. Transport floor: ping-pong round trip of a /hsv/state-sized JointState
   (EventsExecutor and SingleThreadedExecutor in one process; two processes).
2. Compute cost per control step: the plant (one period of RK4 substeps) and the
   controller, in microseconds.
3. Throughput of the paper's nominal scenario: direct engine, lock-step
   in-process node suite without and with the recorder, lock-step processes.
4. Free-run at 1x real time: command latency (stamp age at the plant) and missed deadlines.

Each measurement has a warm-up and several repetitions; the table shows the
median and the spread (min-max). Results go to ``bench/results/<date>-<host>.json``.

    .venv/bin/python bench/run.py           # full: 200 s scenario, 3 repetitions
    .venv/bin/python bench/run.py --quick   # under a minute
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import statistics
import sys
import tempfile
import time
from datetime import date
from pathlib import Path
from typing import Any, Callable

sys.path.insert(0, str(Path(__file__).resolve().parent))

import transport  # noqa: E402

from hsv_ros import components, parameters  # noqa: E402
from hsv_ros.simulation import simulate  # noqa: E402

RESULTS = Path(__file__).resolve().parent / 'results'


def _summary(samples: list[float]) -> dict[str, float]:
    return {'median': statistics.median(samples), 'min': min(samples), 'max': max(samples), 'n': len(samples)}


def _repeat(fn: Callable[[], float], reps: int, warmup: int = 1) -> dict[str, float]:
    for _ in range(warmup):
        fn()
    return _summary([fn() for _ in range(reps)])


def compute_costs(steps: int) -> dict[str, dict[str, float]]:
    """Microseconds per control step of the plant and of the controller (nominal scenario)."""
    values = parameters.load_file(parameters.default_params_file())
    plant = components.make_plant(values)
    s = plant.output()
    ref_gen = components.make_reference(values, s.V, s.h)
    ctl = components.make_controller(values)
    plant_t, ctl_t = [], []
    for _ in range(steps):
        s = plant.output()
        r = ref_gen.step(s)
        t0 = time.perf_counter()
        out = ctl.step(s, r)
        t1 = time.perf_counter()
        plant.step(out.command.delta_e_cmd, out.command.beta_cmd)
        t2 = time.perf_counter()
        ctl_t.append((t1 - t0) * 1e6)
        plant_t.append((t2 - t1) * 1e6)
    return {'plant_step_us': _summary(plant_t), 'controller_step_us': _summary(ctl_t),
            'plant_substeps': values['plant_substeps']}


def _rtf(duration: float, wall: float) -> float:
    return duration / wall


def throughput(duration: float, reps: int, warmup: int) -> dict[str, Any]:
    """Real-time factor of each engine on the nominal paper scenario (``duration`` s)."""
    from rclpy.parameter import Parameter

    from hsv_recorder_node.node import RecorderNode
    from hsv_ros.ros import sil

    values = {**parameters.load_file(parameters.default_params_file()), 'duration': duration}
    steps = components.step_count(values)
    tmp = Path(tempfile.mkdtemp(prefix='hsv-bench-'))

    def direct() -> float:
        t0 = time.perf_counter()
        simulate(values)
        return _rtf(duration, time.perf_counter() - t0)

    def inproc() -> float:
        t0 = time.perf_counter()
        sil.run_inproc(values)
        return _rtf(duration, time.perf_counter() - t0)

    def inproc_recorded() -> float:
        path = tmp / 'bench.mcap'
        path.unlink(missing_ok=True)
        recorder = (lambda ctx: RecorderNode(context=ctx, parameter_overrides=[
            Parameter('output', value=str(path))]))
        t0 = time.perf_counter()
        sil.run_inproc(values, extra_nodes=[recorder])
        return _rtf(duration, time.perf_counter() - t0)

    def processes() -> float:
        t0 = time.perf_counter()
        sil.run_processes(values)
        return _rtf(duration, time.perf_counter() - t0)

    out: dict[str, Any] = {'scenario_duration_s': duration, 'steps': steps}
    for name, fn in (('direct', direct), ('inproc', inproc), ('inproc_recorded', inproc_recorded),
                     ('processes', processes)):
        out[name] = _repeat(fn, reps, warmup)
        print(f'  {name:16s} {out[name]["median"]:7.1f}x real time', file=sys.stderr)
    return out


def free_run(duration: float) -> dict[str, Any]:
    """Free-run at 1x real time: the plant's latency statistics."""
    from hsv_ros.ros import sil
    values = {**parameters.load_file(parameters.default_params_file()), 'duration': duration,
              'lockstep': False, 'real_time_factor': 1.0}
    t0 = time.perf_counter()
    record = sil.run_inproc(values)
    stats = dict(record.meta.get('free_run_stats') or {})
    stats['wall_time_s'] = time.perf_counter() - t0
    return stats


def transport_floor(n: int, reps: int) -> dict[str, Any]:
    out = {}
    for name, kwargs in (('inproc_events', {'executor': 'events'}),
                         ('inproc_single_threaded', {'executor': 'single_threaded'}),
                         ('two_processes_events', {'executor': 'events', 'processes': 2})):
        medians = [statistics.median(transport.round_trips(n, n // 10, **kwargs)) * 1e6 for _ in range(reps)]
        out[name] = _summary(medians)
        print(f'  ping-pong {name:24s} {out[name]["median"]:8.1f} us', file=sys.stderr)
    return out


def _fmt(s: dict[str, float], unit: str = '', digits: int = 1) -> str:
    return f'{s["median"]:.{digits}f}{unit} ({s["min"]:.{digits}f}-{s["max"]:.{digits}f})'


def table(r: dict[str, Any]) -> str:
    t, c, th, fr = r['transport'], r['compute'], r['throughput'], r['free_run']
    rows = [
        ('transport: ping-pong RTT, 1 process, EventsExecutor', _fmt(t['inproc_events'], ' us')),
        ('transport: ping-pong RTT, 1 process, SingleThreadedExecutor', _fmt(t['inproc_single_threaded'], ' us')),
        ('transport: ping-pong RTT, 2 processes, EventsExecutor', _fmt(t['two_processes_events'], ' us')),
        (f'compute: plant step ({c["plant_substeps"]} RK4 substeps)', _fmt(c['plant_step_us'], ' us')),
        ('compute: controller step', _fmt(c['controller_step_us'], ' us')),
    ]
    for key, label in (('direct', 'direct engine'), ('inproc', 'lock-step node suite, 1 process'),
                       ('inproc_recorded', 'lock-step node suite, 1 process, recorder on'),
                       ('processes', 'lock-step node suite, 3 processes')):
        steps_s = th[key]['median'] * th['steps'] / th['scenario_duration_s']
        rows.append((f'throughput: {label}', f'{_fmt(th[key], "x RT")}, {steps_s:,.0f} steps/s'))
    ratios = r['ratios']
    rows.append(('ratio: in-process with recorder / direct', f'{ratios["inproc_recorded_vs_direct"]:.2f}'))
    rows.append(('ratio: processes / direct', f'{ratios["processes_vs_direct"]:.2f}'))
    if fr.get('latency_median') is not None:
        rows.append(('free-run 1x: command latency (stamp age at the plant) median / p99 / max',
                     f'{fr["latency_median"] * 1e6:.0f} / {fr["latency_p99"] * 1e6:.0f} / '
                     f'{fr["latency_max"] * 1e6:.0f} us'))
        rows.append(('free-run 1x: missed deadlines (no command by the next step) / late commands',
                     f'{fr["missed"]} / {fr["late"]} of {fr["steps"]} steps'))
    width = max(len(a) for a, _ in rows)
    lines = [f'| {"measurement".ljust(width)} | median (min-max) |', f'|{"-" * (width + 2)}|---|']
    lines += [f'| {a.ljust(width)} | {b} |' for a, b in rows]
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='reduced size: 10 s scenario, fewer repetitions')
    ap.add_argument('--tiny', action='store_true', help=argparse.SUPPRESS)  # the smoke test
    ap.add_argument('--out', help='results file (default bench/results/<date>-<host>.json)')
    args = ap.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.tiny:
        size = {'duration': 1.0, 'reps': 1, 'warmup': 0, 'pings': 50, 'compute': 100, 'free_run': 0.5}
    elif args.quick:
        size = {'duration': 10.0, 'reps': 2, 'warmup': 1, 'pings': 300, 'compute': 2000, 'free_run': 3.0}
    else:
        size = {'duration': 200.0, 'reps': 3, 'warmup': 1, 'pings': 2000, 'compute': 20000, 'free_run': 20.0}
    started = time.perf_counter()
    print('transport floor', file=sys.stderr)
    results: dict[str, Any] = {'transport': transport_floor(size['pings'], size['reps'])}
    print('compute cost', file=sys.stderr)
    results['compute'] = compute_costs(size['compute'])
    print('throughput', file=sys.stderr)
    results['throughput'] = th = throughput(size['duration'], size['reps'], size['warmup'])
    print('free run', file=sys.stderr)
    results['free_run'] = free_run(size['free_run'])
    results.update({
        'direct_rtf': th['direct']['median'], 'inproc_rtf': th['inproc']['median'],
        'inproc_recorded_rtf': th['inproc_recorded']['median'], 'processes_rtf': th['processes']['median'],
    })
    results['ratios'] = {'inproc_recorded_vs_direct': results['inproc_recorded_rtf'] / results['direct_rtf'],
                         'processes_vs_direct': results['processes_rtf'] / results['direct_rtf'],
                         'inproc_vs_direct': results['inproc_rtf'] / results['direct_rtf']}
    results['machine'] = {'host': socket.gethostname(), 'platform': platform.platform(),
                          'python': platform.python_version(), 'cpus': os.cpu_count(),
                          'processor': platform.processor() or platform.machine()}
    results['size'] = size
    results['wall_time_s'] = time.perf_counter() - started
    print(table(results))
    RESULTS.mkdir(exist_ok=True)
    out = Path(args.out) if args.out else RESULTS / f'{date.today()}-{socket.gethostname()}.json'
    out.write_text(json.dumps(results, indent=2) + '\n')
    print(f'\nwrote {out} ({results["wall_time_s"]:.0f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
