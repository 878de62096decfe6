"""Tolerance maps of issue 22: where the loop still converges under sensor errors and actuator faults.

Three maps, each over three cases (the paper's nominal, all -40 % and all +40 %), flown on the batch
engine (:func:`hsv_ros.batch.simulate_batch`, the direct engine's bits) for the paper scenario (200 s):

- ``noise-delay``: the ``ins_grade`` sensor profile times ``sensor_noise_scale`` against
  ``sensor_delay_periods`` (whole control periods of 10 ms);
- ``elevator``: elevator loss of effectiveness (``fault_elevator_effectiveness``) against its onset;
- ``thrust``: thrust loss (``fault_thrust_effectiveness``) against its onset.

Each cell is judged on the truth (``/hsv/state_true``) by the paper grid's bounds of issue 10
(``bench/envelope.py``'s ``violations``): ``meets`` every bound, ``converged`` (converged, some
bound missed), ``not converged`` (flew 200 s, ends outside the convergence bounds) or ``diverged``
(left the envelope). Writes ``docs/realism/<map>-<label>.json`` (every metric of every cell) and
draws ``docs/figures/realism-<map>-<label>.png``; ``--label before`` is today's controller, the
robust laws' engineer flies ``--label after`` with their parameters (``-p name:=value``).

    .venv/bin/python bench/realism.py                          # the three maps, label 'before'
    .venv/bin/python bench/realism.py --map noise-delay --label after -p some_parameter:=value
    .venv/bin/python bench/realism.py --map thrust --case nominal --duration 100
    .venv/bin/python bench/realism.py --conditions              # issue 22's single conditions, five paper cases
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from envelope import violations

from hsv_ros import configuration, sensors
from hsv_ros.batch import simulate_batch
from hsv_ros.parameters import ConfigError

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / 'docs' / 'realism'
FIGURES = ROOT / 'docs' / 'figures'
CASES = ('nominal', 'minus40', 'plus40')
#: Each map: (x parameter, x values, x label, y parameter, y values, y label, fixed values).
MAPS: dict[str, tuple[str, tuple[Any, ...], str, str, tuple[Any, ...], str, dict[str, Any]]] = {
    'noise-delay': ('sensor_noise_scale', (0.0, 0.03, 0.1, 0.3, 0.5, 1.0, 2.0, 3.0), 'ins_grade noise times',
                    'sensor_delay_periods', (0, 1, 2, 3, 5, 8), 'delay (control periods of 10 ms)',
                    {'sensor_profile': 'ins_grade'}),
    'elevator': ('fault_elevator_effectiveness', (1.0, 0.75, 0.5, 0.3, 0.2, 0.1), 'elevator effectiveness',
                 'fault_elevator_effectiveness_onset', (10.0, 50.0, 100.0), 'onset (s)', {}),
    'thrust': ('fault_thrust_effectiveness', (1.0, 0.85, 0.7, 0.5, 0.3), 'thrust effectiveness (C_T factor)',
               'fault_thrust_onset', (10.0, 50.0, 100.0), 'onset (s)', {}),
}
#: Single conditions (``--conditions``), each over the paper's five cases: issue 22's and a few more.
CONDITIONS: dict[str, dict[str, Any]] = {
    'ins_grade': {'sensor_profile': 'ins_grade'},
    'ins_grade x0.1': {'sensor_profile': 'ins_grade', 'sensor_noise_scale': 0.1},
    'air_data_poor': {'sensor_profile': 'air_data_poor'},
    'gust 10 m/s at 50 s': {'gust_amplitude': 10.0, 'gust_onset': 50.0},
    'gust 50 m/s at 50 s': {'gust_amplitude': 50.0, 'gust_onset': 50.0},
    'Dryden sigma_w 3 m/s': {'turbulence_sigma_w': 3.0},
    'elevator 50 % at 50 s': {'fault_elevator_effectiveness': 0.5, 'fault_elevator_effectiveness_onset': 50.0},
    'elevator stuck at 50 s': {'fault_elevator_stuck': True, 'fault_elevator_stuck_onset': 50.0},
    'elevator bias 0.5 deg at 50 s': {'fault_elevator_bias_deg': 0.5, 'fault_elevator_bias_onset': 50.0},
    'thrust -30 % at 50 s': {'fault_thrust_effectiveness': 0.7, 'fault_thrust_onset': 50.0},
    'density US1976 (0.85, 0.88)': {'density_factor': 0.85, 'scale_height_factor': 0.88},
}
VERDICTS = ('meets', 'converged', 'not converged', 'diverged')
COLOURS = {'meets': '#1a9850', 'converged': '#fee08b', 'not converged': '#fc8d59', 'diverged': '#d73027'}


def cells(name: str, cases: tuple[str, ...]) -> Iterator[tuple[str, Any, Any]]:
    _, xs, _, _, ys, _, _ = MAPS[name]
    yield from itertools.product(cases, xs, ys)


def verdict(values: dict[str, Any], m: dict[str, Any]) -> tuple[str, list[str]]:
    """The cell's verdict on the truth and the issue-10 bounds it misses."""
    bad = violations('paper', values, m)
    if m['reason']:
        return 'diverged', bad
    if not m['converged']:
        return 'not converged', bad
    return ('meets' if not bad else 'converged'), bad


def without_nothing_to_filter(values: dict[str, Any]) -> dict[str, Any]:
    """``values``, flown without the navigation filter where the sensor model is off (the noise-free, undelayed
    cell of the noise-delay map: nothing to filter, and the filter is refused there)."""
    if values.get('navigation', 'none') == 'none':
        return values
    plain = {**values, 'navigation': 'none'}
    return values if sensors.is_on(sensors.parameters(configuration.Config.of(plain))) else plain


def fly_map(name: str, cases: tuple[str, ...], base: dict[str, Any], threads: int | None) -> list[dict[str, Any]]:
    x_name, _, _, y_name, _, _, fixed = MAPS[name]
    runs = [without_nothing_to_filter({**base, **fixed, 'uncertainty_case': case, x_name: x, y_name: y})
            for case, x, y in cells(name, cases)]
    outcomes = simulate_batch(runs, threads=threads)
    rows = []
    for (case, x, y), values, out in zip(cells(name, cases), runs, outcomes):
        v, bad = verdict(values, out.metrics)
        rows.append({'case': case, x_name: x, y_name: y, 'verdict': v, 'misses': bad,
                     'metrics': dict(out.metrics)})
    return rows


def figure(name: str, rows: list[dict[str, Any]], cases: tuple[str, ...], label: str, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    x_name, xs, x_label, y_name, ys, y_label, _ = MAPS[name]
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases) + 1.8, 3.6), squeeze=False)
    for ax, case in zip(axes[0], cases):
        for row in rows:
            if row['case'] != case:
                continue
            i, j = xs.index(row[x_name]), ys.index(row[y_name])
            ax.add_patch(plt.Rectangle((i - 0.5, j - 0.5), 1, 1, color=COLOURS[row['verdict']]))
        ax.set_xlim(-0.5, len(xs) - 0.5)
        ax.set_ylim(-0.5, len(ys) - 0.5)
        ax.set_xticks(range(len(xs)), [f'{x:g}' for x in xs], fontsize=8)
        ax.set_yticks(range(len(ys)), [f'{y:g}' for y in ys], fontsize=8)
        ax.set_xlabel(x_label)
        ax.set_title(case)
    axes[0][0].set_ylabel(y_label)
    fig.legend(handles=[Patch(color=COLOURS[v], label=v) for v in VERDICTS], loc='center right', fontsize=8)
    fig.suptitle(f'{name} ({label}): issue-10 bounds on the truth, 200 s paper scenario')
    fig.tight_layout(rect=(0, 0, 1 - 1.6 / (4.2 * len(cases) + 1.8), 0.95))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary(name: str, rows: list[dict[str, Any]], cases: tuple[str, ...]) -> str:
    """A text map per case: one line per y value, a letter per x value (M meets, C converged, N not, D diverged)."""
    x_name, xs, _, y_name, ys, _, _ = MAPS[name]
    letter = {'meets': 'M', 'converged': 'C', 'not converged': 'N', 'diverged': 'D'}
    by = {(r['case'], r[x_name], r[y_name]): letter[r['verdict']] for r in rows}
    out = []
    for case in cases:
        out.append(f'{name} {case}: {x_name} {" ".join(f"{x:g}" for x in xs)}')
        out += [f'  {y_name} {y:g}: {" ".join(by[case, x, y] for x in xs)}' for y in ys]
    return '\n'.join(out)


def fly_conditions(base: dict[str, Any], threads: int | None) -> list[dict[str, Any]]:
    """Every condition of :data:`CONDITIONS` in the paper's five cases."""
    from hsv_ros.scenarios import PAPER_CASES

    keys = [(name, case) for name in CONDITIONS for case in PAPER_CASES]
    runs = [{**base, **CONDITIONS[name], 'uncertainty_case': case} for name, case in keys]
    rows = []
    for (name, case), values, out in zip(keys, runs, simulate_batch(runs, threads=threads)):
        v, bad = verdict(values, out.metrics)
        rows.append({'condition': name, 'case': case, 'verdict': v, 'misses': bad, 'metrics': out.metrics})
        m = out.metrics
        print(f'{name:30s} {case:21s} {v:13s} {m["reason"] or "; ".join(bad)}')
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--map', action='append', choices=tuple(MAPS), help='map(s) to fly (default: all)')
    parser.add_argument('--case', action='append', help=f'case(s) (default: {", ".join(CASES)})')
    parser.add_argument('--conditions', action='store_true',
                        help='fly the single conditions (CONDITIONS) in the five paper cases instead of the maps')
    parser.add_argument('--label', default='before', help="name of this controller's maps (default: before)")
    parser.add_argument('--duration', type=float, default=200.0, help='run length in s (default 200)')
    parser.add_argument('--threads', type=int, help='batch threads (default: one per core)')
    parser.add_argument('-p', '--set', action='append', default=[], metavar='NAME:=VALUE',
                        help='a parameter for every run (repeatable)')
    args = parser.parse_args(argv)
    try:
        import yaml
        base = {'duration': args.duration}
        for item in args.set:
            name, sep, text = item.partition(':=')
            if not sep:
                raise ConfigError(f'-p {item!r}: expected NAME:=VALUE')
            base[name] = yaml.safe_load(text)
        base = configuration.validate(base, 'bench/realism.py')
        cases = tuple(args.case or CASES)
        for case in cases:
            configuration.validate({'uncertainty_case': case}, '--case')
    except ConfigError as exc:
        print(f'bench/realism.py: {exc}', file=sys.stderr)
        return 2
    command = 'bench/realism.py ' + ' '.join(argv if argv is not None else sys.argv[1:])
    if args.conditions:
        start = time.perf_counter()
        rows = fly_conditions(base, args.threads)
        wall = time.perf_counter() - start
        DOCS.mkdir(parents=True, exist_ok=True)
        (DOCS / f'conditions-{args.label}.json').write_text(json.dumps(
            {'label': args.label, 'command': command.strip(), 'wall_s': round(wall, 1),
             'date': datetime.now(UTC).isoformat(timespec='minutes'), 'base': base, 'rows': rows},
            indent=1, default=str) + '\n')
        print(f'conditions: {len(rows)} runs in {wall:.1f} s')
        return 0
    for name in args.map or tuple(MAPS):
        start = time.perf_counter()
        rows = fly_map(name, cases, base, args.threads)
        wall = time.perf_counter() - start
        DOCS.mkdir(parents=True, exist_ok=True)
        out = {'map': name, 'label': args.label, 'command': command.strip(), 'wall_s': round(wall, 1),
               'date': datetime.now(UTC).isoformat(timespec='minutes'), 'base': base, 'cases': list(cases),
               'rows': rows}
        (DOCS / f'{name}-{args.label}.json').write_text(json.dumps(out, indent=1, default=str) + '\n')
        figure(name, rows, cases, args.label, FIGURES / f'realism-{name}-{args.label}.png')
        print(summary(name, rows, cases))
        print(f'{name}: {len(rows)} runs in {wall:.1f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
