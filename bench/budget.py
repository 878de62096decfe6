"""Where a lock-step period goes in the running suite: a per-period budget by category (issue 33).

The nominal scenario flies ``--reps`` times with each engine; timing probes around the suite's own
functions (:data:`PROBES`: a wrapper that adds the function's own time, its probed callees' taken out, to
its category) add up each category from the first state to the last, over the periods between them:

- ``decode and checks``: taking a sample in (sizes, decoding, names, finiteness, stamps: ``InputChecks._checked``
  and ``_take``, the codec's ``decode``, the signal conversions);
- ``encode and sign``: the codec's ``encode`` and the run's message codes (``Signer.hex_code``, ``check``);
- ``law``: the core's steps (plant, reference generator, controller), their Python shells included;
- ``recording``: the recorder's path from a received message to the file (``RecorderNode._receive``,
  ``BagWriter.write``);
- ``bookkeeping``: the rest of the nodes' callbacks (the plant's stepping, the controller's pending samples,
  the collector's sink);
- ``publish``: rclpy's ``Publisher.publish`` (into the middleware);
- ``middleware``: the rest of the period: the executor's wake-ups, taking samples, DDS; in the process engine
  the sum of what each node process measured is over the three of them, and the period minus what the
  plant, reference and controller measured is middleware and waiting for one another.

In process the probes run in the process that flies (counted while the run's collector takes states); in the
process engine each node process installs them at start-up (``sitecustomize`` of a temporary folder on
``PYTHONPATH``) and writes its totals when it exits (its probed functions run while it steps, and hardly
ever else). A probe costs a few microseconds in the running suite (its caches are cold), so the period is
also measured without them (``period_us_without_probes``), and the probed categories are also given scaled
to it (``scaled_us``: each category's share of the probed period times the unprobed one).

    .venv/bin/python bench/budget.py                    # 20 s runs: in process with the recorder, processes
    .venv/bin/python bench/budget.py --engines inproc inproc_recorded --duration 10
"""
from __future__ import annotations

import argparse
import atexit
import functools
import importlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / 'results'
ENGINES = ('inproc', 'inproc_recorded', 'processes')
CATEGORIES = ('decode and checks', 'encode and sign', 'law', 'recording', 'bookkeeping', 'publish', 'middleware')

#: (category, module, class, function): every function timed.
PROBES: tuple[tuple[str, str, str, str], ...] = (
    ('decode and checks', 'hsv_ros.ros.inputs', 'InputChecks', '_checked'),
    ('decode and checks', 'hsv_ros.ros.inputs', 'InputChecks', '_take'),
    ('decode and checks', 'hsv_ros.ros.messages', 'JointStateCodec', 'decode'),
    ('decode and checks', 'hsv_plant_node.node', 'PlantNode', '_command'),
    ('encode and sign', 'hsv_ros.ros.messages', 'JointStateCodec', 'encode'),
    ('encode and sign', 'hsv_ros.ros.auth', 'Signer', 'hex_code'),
    ('encode and sign', 'hsv_ros.ros.auth', 'Signer', 'check'),
    ('law', 'hsv_ros.control.base', 'CompiledController', 'step'),
    ('law', 'hsv_ros.reference', 'ReferenceGenerator', 'step'),
    ('law', 'hsv_ros.plant', 'Plant', 'step'),
    ('law', 'hsv_ros.plant', 'Plant', 'output'),
    ('recording', 'hsv_recorder_node.node', 'RecorderNode', '_receive'),
    ('recording', 'hsv_ros.ros.bag.writer', 'BagWriter', 'write'),
    ('bookkeeping', 'hsv_reference_node.node', 'ReferenceNode', '_on_state'),
    ('bookkeeping', 'hsv_controller_node.node', 'ControllerNode', '_on_state'),
    ('bookkeeping', 'hsv_controller_node.node', 'ControllerNode', '_on_reference'),
    ('bookkeeping', 'hsv_plant_node.node', 'PlantNode', '_on_command_lockstep'),
    ('bookkeeping', 'hsv_plant_node.node', 'PlantNode', '_watchdog'),
    ('bookkeeping', 'hsv_sil.collector', 'Collector', '_on_state'),
    ('publish', 'rclpy.publisher', 'Publisher', 'publish'),
)


class Probes:
    """Own time per category of the probed functions (s), a callee's time taken out of its caller's."""

    def __init__(self) -> None:
        self.totals = dict.fromkeys(CATEGORIES, 0.0)
        self._nested: list[float] = []  # per probed call in progress: time spent in probed callees

    def wrap(self, category: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        clock, nested, totals = time.perf_counter, self._nested, self.totals

        @functools.wraps(fn)  # rclpy reads a callback's signature (through __wrapped__)
        def probed(*args: Any, **kwargs: Any) -> Any:
            nested.append(0.0)
            start = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                spent = clock() - start
                totals[category] += spent - nested.pop()
                if nested:
                    nested[-1] += spent
        return probed

    def install(self) -> None:
        """Wrap every function of :data:`PROBES` (before the nodes bind their callbacks)."""
        for category, module, cls_name, name in PROBES:
            cls = getattr(importlib.import_module(module), cls_name)
            setattr(cls, name, self.wrap(category, cls.__dict__[name]))


#: What a node process runs at start-up when ``HSV_BUDGET_DIR`` is set: the probes, and their totals written
#: to ``<dir>/<module>-<pid>.json`` at exit.
SITECUSTOMIZE = '''
import os, sys
if os.environ.get('HSV_BUDGET_DIR') and len(sys.argv) > 0:
    sys.path.insert(0, {bench!r})
    import budget
    budget.in_node_process(os.environ['HSV_BUDGET_DIR'])
'''


def in_node_process(out_dir: str) -> None:
    """Install the probes in this node process and write their totals when it exits."""
    probes = Probes()
    probes.install()
    from hsv_ros.ros import node_params

    run = node_params.run

    def probed_run(factory: Any, *args: Any, **kwargs: Any) -> int:
        """The node's class runs as ``__main__`` (``python -m``), not as the module the probes wrapped: wrap it."""
        cls = getattr(factory, 'func', factory)
        for category, _module, cls_name, name in PROBES:
            if cls.__name__ == cls_name and cls.__module__ == '__main__' and name in cls.__dict__:
                setattr(cls, name, probes.wrap(category, cls.__dict__[name]))
        return int(run(factory, *args, **kwargs))
    node_params.run = probed_run  # type: ignore[assignment]  # before the node's module imports it

    def write() -> None:  # by now argv[0] is the node's module file (python -m hsv_plant_node.node)
        name = Path(sys.argv[0]).parent.name
        (Path(out_dir) / f'{name}-{os.getpid()}.json').write_text(json.dumps(probes.totals))
    atexit.register(write)


def fly(engine: str, values: dict[str, Any], tmp: Path) -> tuple[float, int]:
    """One run; ``(stepping time s, periods)``."""
    from hsv_ros import configuration
    from hsv_sil import suite

    path = tmp / 'run.mcap' if engine == 'inproc_recorded' else None
    rec = suite.run('processes' if engine == 'processes' else 'inproc', values, record_path=path,
                    scenario='bench')
    return float(rec.meta['stepping_time']), configuration.Config.of(values).step_count - 1


def _node_totals(out_dir: Path) -> dict[str, dict[str, float]]:
    """The totals each node process wrote, by node, and the files removed."""
    totals: dict[str, dict[str, float]] = {}
    for file in out_dir.glob('*.json'):
        node = file.name.rsplit('-', 1)[0]
        for category, s in json.loads(file.read_text()).items():
            totals.setdefault(node, dict.fromkeys(CATEGORIES, 0.0))[category] += s
        file.unlink()
    return totals


def budget(engine: str, duration: float, probes: Probes, reps: int) -> dict[str, Any]:
    """One engine's budget of a period (see the module docstring), the medians over ``reps`` runs."""
    from hsv_plant_node.node import PlantNode
    from hsv_ros import configuration

    values = {**configuration.load_file(configuration.default_params_file()), 'duration': duration}
    tmp = Path(tempfile.mkdtemp(prefix='hsv-budget-'))
    out_dir = tmp / 'nodes'
    out_dir.mkdir()
    window: list[dict[str, float]] = []  # the totals at the first state and at the latest
    # The plant's publication of each state marks the periods (in process; the collector may get the states in a
    # burst: the recorder hands them on when it drains its readers, on a timer, so a short run can end in one).
    publish = PlantNode._publish

    def at_state(plant: PlantNode, state: Any) -> None:
        window[1:] = [dict(probes.totals)]
        window[:1] = window[:1] or window[1:]
        publish(plant, state)

    per_rep: list[dict[str, Any]] = []
    PlantNode._publish = at_state  # type: ignore[method-assign, assignment]
    try:
        for _ in range(reps):
            window.clear()
            os.environ['HSV_BUDGET_DIR'] = str(out_dir)
            try:
                stepping, periods = fly(engine, values, tmp)
            finally:
                del os.environ['HSV_BUDGET_DIR']
            if engine == 'processes':  # a node process's probes run while it steps, and hardly ever else
                nodes = _node_totals(out_dir)
            else:  # this process also decodes the run's samples after it (the collector): the window only
                nodes = {'this process': {k: window[-1][k] - window[0][k] for k in CATEGORIES}}
            per_rep.append({'period_us': stepping / periods * 1e6,
                            'nodes': {node: {k: v / periods * 1e6 for k, v in cats.items()}
                                      for node, cats in nodes.items()}})
    finally:
        PlantNode._publish = publish  # type: ignore[method-assign]
    period_us = statistics.median(r['period_us'] for r in per_rep)
    nodes = {node: {k: statistics.median(r['nodes'].get(node, {}).get(k, 0.0) for r in per_rep) for k in CATEGORIES}
             for node in per_rep[0]['nodes']}
    measured = {k: sum(cats[k] for cats in nodes.values()) for k in CATEGORIES}
    probed = sum(measured.values())
    # As processes, reference and controller answer the same state at once on two cores: their own times can
    # add up to more than the period. That excess is 'concurrent_us' (the budget then has no middleware left).
    measured['middleware'] = max(0.0, period_us - probed)
    return {'period_us': period_us, 'budget_us': measured, 'concurrent_us': max(0.0, probed - period_us),
            'by_node_us': nodes, 'periods': periods, 'reps': reps}


def unprobed_period_us(engine: str, duration: float) -> float:
    """The period of a run of ``duration`` without probes (in a fresh interpreter: none installed)."""
    code = ('import sys; sys.path.insert(0, sys.argv[1]); import budget, tempfile, pathlib\n'
            'from hsv_ros import configuration\n'
            'values = {**configuration.load_file(configuration.default_params_file()),\n'
            '          "duration": float(sys.argv[3])}\n'
            's, n = budget.fly(sys.argv[2], values, pathlib.Path(tempfile.mkdtemp())); print(s / n * 1e6)')
    out = subprocess.run([sys.executable, '-c', code, str(Path(__file__).parent), engine, str(duration)],
                         capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=20.0, help='simulated s of a run (default 20)')
    parser.add_argument('--engines', nargs='+', choices=ENGINES, default=list(ENGINES[1:]), metavar='ENGINE',
                        help=f'engines (default inproc_recorded processes; of {", ".join(ENGINES)})')
    parser.add_argument('--reps', type=int, default=2, help='runs per engine (default 2)')
    parser.add_argument('--out', help='JSON file (default bench/results/budget-<date>-<host>.json)')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from hsv_ros import configuration, jit

    jit.compile_all()
    site = Path(tempfile.mkdtemp(prefix='hsv-budget-site-'))
    (site / 'sitecustomize.py').write_text(SITECUSTOMIZE.format(bench=str(Path(__file__).resolve().parent)))
    os.environ['PYTHONPATH'] = os.pathsep.join(p for p in (str(site), os.environ.get('PYTHONPATH')) if p)
    probes = Probes()
    probes.install()
    result: dict[str, Any] = {'date': datetime.now(UTC).isoformat(timespec='seconds'), 'host': platform.node(),
                              'python': sys.version.split()[0], 'load_average': os.getloadavg(),
                              'duration_s': args.duration, 'engines': {}}
    for engine in args.engines:
        fly(engine, {**configuration.load_file(configuration.default_params_file()), 'duration': 1.0},
            Path(tempfile.mkdtemp()))  # warm-up: imports, caches
        entry = budget(engine, args.duration, probes, args.reps)
        entry['period_us_without_probes'] = unprobed = unprobed_period_us(engine, args.duration)
        entry['scaled_us'] = {k: v / entry['period_us'] * unprobed for k, v in entry['budget_us'].items()}
        result['engines'][engine] = entry
        print(f'{engine}: {entry["period_us"]:.0f} us a period with the probes '
              f'({entry["period_us_without_probes"]:.0f} us without them)')
        for category, us in entry['budget_us'].items():
            print(f'  {category:18s} {us:7.1f} us (scaled {entry["scaled_us"][category]:6.1f})')
        if engine == 'processes':
            for node, cats in entry['by_node_us'].items():
                print(f'    {node}: ' + ', '.join(f'{k} {v:.1f}' for k, v in cats.items() if v >= 0.05))
    result['load_average_after'] = os.getloadavg()
    out = Path(args.out or RESULTS / f'budget-{datetime.now(UTC):%Y-%m-%d-%H%M}-{platform.node()}.json')
    out.write_text(json.dumps(result, indent=2) + '\n')
    print(f'-> {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
