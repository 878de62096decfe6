"""hsv_ros benchmarks, measured side by side in one run on one machine.

1. Transport floor: ping-pong round trip of a /hsv/state-sized JointState
   (EventsExecutor with message objects and with raw bytes, SingleThreadedExecutor,
   in one process; two processes), and the lock-step period of the contract's
   message pattern with no computation (:mod:`floor`): in one process without and
   with a recorder's subscriptions, and across processes.
2. Compute cost per control step: the plant (one period of RK4 substeps), the
   reference generator and the controller; and writing one message to MCAP (in
   each repetition of 3.), in microseconds.
3. Throughput of the paper's nominal scenario: direct engine, lock-step
   in-process node suite without and with the recorder, lock-step processes. The
   repetitions are interleaved (direct, inproc, inproc recorded, processes, the
   three floors, then again), and each ratio is the median of the ratios within a
   repetition, so a machine that speeds up or slows down during the run (these VMs
   do, by up to 2x within minutes) biases no engine. Both the whole run (start-up
   included) and the stepping alone (first state to last) count.
4. Bounds: ``direct / (direct + floor)`` per period, within a repetition, is the
   best ratio any rclpy implementation of the contract could reach on this machine;
   ``of_bound`` is each repetition's stepping ratio over its own bound, the median over
   the repetitions (what issue 33 asks to be 0.6 or more: :data:`TARGETS`).
5. Free-run at 1x real time: command latency (stamp age at the plant), missed and late
   commands, on the machine as it is ("idle") and with :data:`BUSY` processes spinning
   a core each ("loaded": what a few CLI tools or a build beside the suite do).

Results go to ``bench/results/<date>-<host>.json``.

    .venv/bin/python bench/run.py           # full: 200 s scenario, 3 repetitions
    .venv/bin/python bench/run.py --quick   # under a minute
    .venv/bin/python bench/run.py --quick --reps 9   # the same with more repetitions: a steadier median
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from datetime import date
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import floor
import transport

from hsv_ros import components, configuration, signals
from hsv_ros.simulation import simulate

#: What issue 33 asks of the node suites' stepping, as a fraction of its bound (``of_bound`` keys: the stepping
#: ratio to the direct engine over :func:`bounds`' ratio), and what an earlier issue asked of the direct engine.
TARGETS = {'inproc_recorded_vs_direct': 0.6, 'processes_vs_direct': 0.6, 'direct_rtf': 50.0}
#: Messages a recorder writes per lock-step period (/clock, state, reference, command, internals).
RECORDED_PER_PERIOD = 5
#: Busy processes beside a "loaded" free run (the 2 cores of these machines).
BUSY = 2

RESULTS = Path(__file__).resolve().parent / 'results'


def _summary(samples: list[float]) -> dict[str, float]:
    return {'median': statistics.median(samples), 'min': min(samples), 'max': max(samples), 'n': len(samples)}


def compute_costs(steps: int) -> dict[str, Any]:
    """Microseconds per control step of the plant and of the controller (nominal scenario)."""
    config = configuration.Config.of(configuration.load_file(configuration.default_params_file()))
    plant = components.make_plant(config)
    s = plant.output()
    ref_gen = components.make_reference(config, s)
    ctl = components.make_controller(config)
    plant_t, ref_t, ctl_t = [], [], []
    for _ in range(steps):
        s = plant.output()
        t0 = time.perf_counter()
        r = ref_gen.step(s)
        t1 = time.perf_counter()
        out = ctl.step(s, r)
        t2 = time.perf_counter()
        plant.step(out.command.delta_e_cmd, out.command.beta_cmd)
        t3 = time.perf_counter()
        ref_t.append((t1 - t0) * 1e6)
        ctl_t.append((t2 - t1) * 1e6)
        plant_t.append((t3 - t2) * 1e6)
    return {'plant_step_us': _summary(plant_t), 'reference_step_us': _summary(ref_t),
            'controller_step_us': _summary(ctl_t),
            'plant_substeps': config.plant_substeps}


def mcap_write_cost(messages: int) -> dict[str, float]:
    """Microseconds per /hsv/state message written with :class:`~hsv_ros.ros.bag.BagWriter` (zstd chunks)."""
    from hsv_ros.ros.bag import BagWriter
    from hsv_ros.ros.messages import JointStateCodec

    codec = JointStateCodec(signals.STATE)
    data = [codec.encode(k * 10_000_000, [0.1 * k] * len(signals.STATE)) for k in range(messages)]
    reps = []
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(4):  # the first is the warm-up
            with BagWriter(Path(tmp) / f'{rep}.mcap') as bag:
                bag.add_topic(signals.TOPIC_STATE, 'sensor_msgs/msg/JointState')
                t0 = time.perf_counter()
                for k, d in enumerate(data):
                    bag.write(signals.TOPIC_STATE, d, k)
                reps.append((time.perf_counter() - t0) / messages * 1e6)
    return _summary(reps[1:])


ENGINES = ('direct', 'inproc', 'inproc_recorded', 'processes')
FLOORS = {'inproc': {}, 'inproc_recorder': {'recorder': True}, 'processes': {'processes': True}}


def throughput(duration: float, reps: int, warmup: int, periods: int) -> dict[str, Any]:
    """Real-time factors of each engine on the nominal paper scenario (``duration`` s), and the floors.

    One repetition runs every engine, every floor (``periods`` lock-step periods each)
    and the MCAP write cost once, so each repetition's ratios and bounds come from
    measurements minutes apart at most, whatever the machine does in between.

    :return: per engine ``{'rtf': summary, 'stepping_rtf': summary}``; ``floor`` (us per
        period) per pattern; the medians over repetitions of the paired ``ratios`` and
        ``stepping_ratios`` to the direct engine and of the ``bounds`` (:func:`bounds`).
    """
    from hsv_ros import jit
    from hsv_sil import suite

    jit.compile_all()  # compiled (or loaded from the cache) once, before anything is timed: not a run's cost
    values = {**configuration.load_file(configuration.default_params_file()), 'duration': duration}
    steps = configuration.Config.of(values).step_count
    tmp = Path(tempfile.mkdtemp(prefix='hsv-bench-'))

    def direct() -> tuple[float, float]:
        t0 = time.perf_counter()
        simulate(values)
        wall = time.perf_counter() - t0
        return wall, wall

    def node_suite(engine: str, record: bool) -> Callable[[], tuple[float, float]]:
        def once() -> tuple[float, float]:
            path = tmp / f'{engine}.mcap'
            path.unlink(missing_ok=True)
            t0 = time.perf_counter()
            record_ = suite.run(engine, values, record_path=path if record else None, scenario='bench')
            wall = time.perf_counter() - t0
            # The stepping spans states 0 .. N-1: N-1 periods; scale it to the run's N.
            return wall, record_.meta['stepping_time'] * steps / (steps - 1)
        return once

    runs = {'direct': direct, 'inproc': node_suite('inproc', False),
            'inproc_recorded': node_suite('inproc', True), 'processes': node_suite('processes', False)}
    for _ in range(warmup):
        for fn in runs.values():
            fn()
    walls: dict[str, list[tuple[float, float]]] = {name: [] for name in ENGINES}
    floors: dict[str, list[float]] = {name: [] for name in FLOORS}
    mcap: list[float] = []
    for rep in range(reps):
        for name in ENGINES:
            walls[name].append(runs[name]())
        for name, kwargs in FLOORS.items():
            floors[name].append(statistics.median(floor.period_us(periods, periods // 10, **kwargs)))
        mcap.append(mcap_write_cost(5000)['median'])
        print(f'  repetition {rep + 1}/{reps}: ' + ', '.join(
            f'{name} {duration / walls[name][-1][0]:.1f}x' for name in ENGINES) + '; floors ' + ', '.join(
            f'{name} {floors[name][-1]:.0f} us' for name in FLOORS), file=sys.stderr)
    out: dict[str, Any] = {'scenario_duration_s': duration, 'steps': steps, 'periods': periods}
    for name in ENGINES:
        out[name] = {'rtf': _summary([duration / w for w, _ in walls[name]]),
                     'stepping_rtf': _summary([duration / st for _, st in walls[name]])}
    out['floor'] = {name: _summary(v) for name, v in floors.items()}
    out['mcap_write_us'] = _summary(mcap)
    for key, column in (('ratios', 0), ('stepping_ratios', 1)):
        out[key] = {f'{name}_vs_direct': statistics.median(
            [d[column] / w[column] for d, w in zip(walls['direct'], walls[name])]) for name in ENGINES[1:]}
    per_rep = [bounds(walls['direct'][i][0] / steps * 1e6, {n: floors[n][i] for n in FLOORS}, mcap[i])
               for i in range(reps)]
    out['bounds'] = {key: statistics.median(b[key] for b in per_rep) for key in per_rep[0]}
    # Each repetition's stepping ratio over its own bound (floors minutes apart at most), then the median.
    out['of_bound'] = {f'{name}_vs_direct': statistics.median(
        walls['direct'][i][1] / walls[name][i][1] / per_rep[i][f'{name}_vs_direct'] for i in range(reps))
        for name in ENGINES[1:]}
    return out


def bounds(direct_us: float, floor_us: dict[str, float], mcap_us: float) -> dict[str, float]:
    """Best ratios an rclpy node suite could reach: the direct engine's period plus the floor's.

    In process with a recorder the floor also pays writing its messages to MCAP
    (:data:`RECORDED_PER_PERIOD` of them, ``mcap_us`` each).
    """
    return {'direct_period_us': direct_us,
            'inproc_vs_direct': direct_us / (direct_us + floor_us['inproc']),
            'inproc_recorded_vs_direct': direct_us / (direct_us + floor_us['inproc_recorder']
                                                      + RECORDED_PER_PERIOD * mcap_us),
            'processes_vs_direct': direct_us / (direct_us + floor_us['processes'])}


def free_run(duration: float, busy: int = 0) -> dict[str, Any]:
    """Free-run at 1x real time with ``busy`` processes spinning beside it: the plant's latency statistics."""
    from hsv_sil.inproc import run_inproc
    values = {**configuration.load_file(configuration.default_params_file()), 'duration': duration,
              'lockstep': False, 'real_time_factor': 1.0}
    load = os.getloadavg()[0]
    spinners = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(busy)]
    try:
        t0 = time.perf_counter()
        record = run_inproc(values)
        stats = dict(record.meta.get('free_run_stats') or {})
        stats['wall_time_s'] = time.perf_counter() - t0
    finally:
        for spinner in spinners:
            spinner.kill()
            spinner.wait()
    stats.update(busy_processes=busy, load_average_before=load)
    return stats


def transport_floor(n: int, reps: int) -> dict[str, Any]:
    """Median ping-pong round trips (us) of a /hsv/state-sized JointState, per setup."""
    out = {}
    for name, kwargs in (('inproc_events', {'executor': 'events'}),
                         ('inproc_events_raw', {'executor': 'events', 'raw': True}),
                         ('inproc_single_threaded', {'executor': 'single_threaded'}),
                         ('two_processes_events', {'executor': 'events', 'processes': 2}),
                         ('two_processes_events_raw', {'executor': 'events', 'processes': 2, 'raw': True})):
        medians = [statistics.median(transport.round_trips(n, n // 10, **kwargs)) * 1e6 for _ in range(reps)]
        out[name] = _summary(medians)
        print(f'  ping-pong {name:26s} {out[name]["median"]:8.1f} us', file=sys.stderr)
    return out


def _fmt(s: dict[str, float], unit: str = '', digits: int = 1) -> str:
    return f'{s["median"]:.{digits}f}{unit} ({s["min"]:.{digits}f}-{s["max"]:.{digits}f})'


def _met(value: float, target: float) -> str:
    return f'target {target:g}: {"met" if value >= target else "missed"}'


def table(r: dict[str, Any]) -> str:
    t, c, th, fr, b = r['transport'], r['compute'], r['throughput'], r['free_run'], r['bounds']
    fl = th['floor']
    rows = [
        ('transport: ping-pong RTT, 1 process, EventsExecutor, message objects', _fmt(t['inproc_events'], ' us')),
        ('transport: ping-pong RTT, 1 process, EventsExecutor, raw bytes', _fmt(t['inproc_events_raw'], ' us')),
        ('transport: ping-pong RTT, 1 process, SingleThreadedExecutor', _fmt(t['inproc_single_threaded'], ' us')),
        ('transport: ping-pong RTT, 2 processes, EventsExecutor, message objects',
         _fmt(t['two_processes_events'], ' us')),
        ('transport: ping-pong RTT, 2 processes, EventsExecutor, raw bytes',
         _fmt(t['two_processes_events_raw'], ' us')),
        ('floor: lock-step period, message pattern only, 1 process', _fmt(fl['inproc'], ' us')),
        ('floor: same, 1 process, with a recorder\'s subscriptions', _fmt(fl['inproc_recorder'], ' us')),
        ('floor: same, 3 processes', _fmt(fl['processes'], ' us')),
        (f'compute: plant step ({c["plant_substeps"]} RK4 substeps)', _fmt(c['plant_step_us'], ' us')),
        ('compute: reference step', _fmt(c['reference_step_us'], ' us')),
        ('compute: controller step', _fmt(c['controller_step_us'], ' us')),
        ('compute: MCAP write of one message', _fmt(th['mcap_write_us'], ' us', 2)),
    ]
    for key, label in (('direct', 'direct engine'), ('inproc', 'lock-step node suite, 1 process'),
                       ('inproc_recorded', 'lock-step node suite, 1 process, recorder on'),
                       ('processes', 'lock-step node suite, 3 processes')):
        rtf, stepping = th[key]['rtf'], th[key]['stepping_rtf']
        steps_s = rtf['median'] * th['steps'] / th['scenario_duration_s']
        text = f'{_fmt(rtf, "x RT")}, {steps_s:,.0f} steps/s'
        if key == 'direct':
            text += f'; {_met(rtf["median"], TARGETS["direct_rtf"])}'
        else:
            text += f'; stepping alone {stepping["median"]:.1f}x'
        rows.append((f'throughput: {label}', text))
    for key, label in (('inproc_vs_direct', 'in-process / direct'),
                       ('inproc_recorded_vs_direct', 'in-process with recorder / direct'),
                       ('processes_vs_direct', 'processes / direct')):
        text = (f'{r["ratios"][key]:.2f} (stepping alone {r["stepping_ratios"][key]:.2f}); bound {b[key]:.2f}; '
                f'stepping alone at {r["of_bound"][key]:.2f} of the bound')
        if key in TARGETS:
            text += f'; {_met(r["of_bound"][key], TARGETS[key])}'
        rows.append((f'ratio: {label}', text))
    for key, label in (('idle', 'idle'), ('loaded', f'{BUSY} busy processes')):
        run = fr.get(key, {})
        if run.get('latency_median') is None:
            continue
        rows.append((f'free-run 1x, {label}: command latency (stamp age at the plant) median / p99 / max',
                     f'{run["latency_median"] * 1e6:.0f} / {run["latency_p99"] * 1e6:.0f} / '
                     f'{run["latency_max"] * 1e6:.0f} us (load average before {run["load_average_before"]:.1f})'))
        rows.append((f'free-run 1x, {label}: missed deadlines (no command by the next step) / late commands',
                     f'{run["missed"]} / {run["late"]} of {run["steps"]} steps'))
    width = max(len(a) for a, _ in rows)
    lines = [f'| {"measurement".ljust(width)} | median (min-max) |', f'|{"-" * (width + 2)}|---|']
    lines += [f'| {a.ljust(width)} | {b} |' for a, b in rows]
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='reduced size: 10 s scenario, 3 repetitions')
    ap.add_argument('--tiny', action='store_true', help=argparse.SUPPRESS)  # the smoke test
    ap.add_argument('--reps', type=int, help='repetitions of the throughput runs and floors (default 3; --tiny 1)')
    ap.add_argument('--out', help='results file (default bench/results/<date>-<host>.json)')
    args = ap.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    size: dict[str, Any]
    if args.tiny:
        size = {'duration': 1.0, 'reps': 1, 'warmup': 0, 'pings': 50, 'periods': 100, 'compute': 100,
                'free_run': 0.5}
    elif args.quick:
        size = {'duration': 10.0, 'reps': 3, 'warmup': 1, 'pings': 300, 'periods': 500, 'compute': 2000,
                'free_run': 3.0}
    else:
        size = {'duration': 200.0, 'reps': 3, 'warmup': 1, 'pings': 2000, 'periods': 3000, 'compute': 20000,
                'free_run': 20.0}
    if args.reps is not None:
        size['reps'] = max(1, args.reps)
    started = time.perf_counter()
    print('transport floor', file=sys.stderr)
    results: dict[str, Any] = {'transport': transport_floor(size['pings'], size['reps'])}
    print('compute cost', file=sys.stderr)
    results['compute'] = compute_costs(size['compute'])
    print('throughput', file=sys.stderr)
    results['throughput'] = th = throughput(size['duration'], size['reps'], size['warmup'], size['periods'])
    print('free run, idle and loaded', file=sys.stderr)
    results['free_run'] = {'idle': free_run(size['free_run']), 'loaded': free_run(size['free_run'], BUSY)}
    results.update({f'{name}_rtf': th[name]['rtf']['median'] for name in ENGINES})
    results['ratios'] = th['ratios']
    results['stepping_ratios'] = th['stepping_ratios']
    results['bounds'] = th['bounds']
    results['of_bound'] = th['of_bound']
    results['floor'] = th['floor']
    results['targets'] = TARGETS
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
