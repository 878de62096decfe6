"""Acceptance grids of issue 10: steps (G1), off-trim starts (G2), flight conditions (G3), the paper.

Flies every grid point in the paper set plus random0..random4 with the batch
engine (one batch per job of a process pool; ``--engine direct``: one run at a
time), checks each run against the bounds of its grid, and
writes ``docs/grids/<grid>.json`` (every metric) and ``docs/grids/<grid>.md``
(the table). A point whose actuator sat at a limit is reported with what the
vehicle can do there: its acceleration at full and at minimum thrust against
what the paper's prefilter asks (``feasibility``).

    .venv/bin/python bench/envelope.py --grid G1 --jobs 2       # 250 runs of 500 s
    .venv/bin/python bench/envelope.py --grid G2 --grid G3 --grid paper
    .venv/bin/python bench/envelope.py --grid G1 --case nominal --case minus40   # a subset of the cases
    .venv/bin/python bench/envelope.py --grid map-start --grid map-steps --case nominal --case minus40
    .venv/bin/python bench/envelope.py --grid paper --grid G1 --controller ce   # docs/grids/ce-<grid>.*

The maps (``map-start``, ``map-steps``) go beyond the grids for docs/envelope.md and
also draw ``docs/figures/envelope-<map>.png``.
"""
from __future__ import annotations

import argparse
import itertools
import json
import math
import time
from collections.abc import Iterator
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from hsv_ros import components, configuration, metrics
from hsv_ros.batch import simulate_batch
from hsv_ros.scenarios import PAPER_CASES
from hsv_ros.simulation import simulate
from hsv_ros.trim import trim

CASES = (*PAPER_CASES, *(f'random{i}' for i in range(5)))
DOCS = Path(__file__).resolve().parents[1] / 'docs' / 'grids'
BASE = configuration.load_file(configuration.default_params_file())
MAP_GAMMA0 = tuple(round(-0.03 + 0.005 * i, 3) for i in range(13))
MAP_V0 = tuple(3500.0 + 250.0 * i for i in range(9))
MAP_V_STEP = tuple(-400.0 + 100.0 * i for i in range(9))
MAP_H_STEP = tuple(-4000.0 + 1000.0 * i for i in range(9))
#: The maps fly these cases unless --case says otherwise: the paper's, and its two hardest for the start.
MAP_CASES = ('nominal', 'minus40', 'moment_low_lift_high')
MAPS = {'map-start': ('gamma0', 'V0', 'gamma0 (rad), theta0 = gamma0', 'V0 (m/s)'),
        'map-steps': ('V_step', 'h_step', 'V_step (m/s)', 'h_step (m)')}
G0 = 9.80665  #: m/s^2, only to express a climb as the acceleration it costs


def points(grid: str) -> Iterator[tuple[str, dict[str, Any]]]:
    """``(label, overrides)`` of every point of ``grid``."""
    if grid == 'G1':
        for dV, dh in itertools.product((-200.0, -100.0, 0.0, 100.0, 200.0), (-2000.0, -1000.0, 0.0, 1000.0, 2000.0)):
            yield f'V_step {dV:+.0f}, h_step {dh:+.0f}', {'V_step': dV, 'h_step': dh, 'duration': 500.0}
    elif grid == 'G2':
        for g0, dtheta, q0 in itertools.product((-0.01, -0.005, 0.005, 0.01), (0.0, 0.0312), (-0.01, 0.0, 0.01)):
            yield (f'gamma0 {g0:+.3f}, theta0 gamma0{dtheta:+.4f}, Q0 {q0:+.2f}',
                   {'gamma0': g0, 'theta0': g0 + dtheta, 'Q0': q0, 'duration': 200.0})
    elif grid == 'G3':
        for V0, h0 in itertools.product((4200.0, 4590.3, 5000.0), (31000.0, 33528.0, 36000.0)):
            yield f'V0 {V0:g}, h0 {h0:g}', {'V0': V0, 'h0': h0, 'duration': 200.0}
    elif grid == 'paper':
        yield 'paper scenario', {'duration': 200.0}
    elif grid == 'map-start':  # beyond G2 and G3: engagement flight-path angle against speed
        for g0, V0 in itertools.product(MAP_GAMMA0, MAP_V0):
            yield f'gamma0 {g0:+.4f}, V0 {V0:g}', {'gamma0': g0, 'theta0': g0, 'V0': V0, 'duration': 200.0}
    elif grid == 'map-steps':  # beyond G1
        for dV, dh in itertools.product(MAP_V_STEP, MAP_H_STEP):
            yield f'V_step {dV:+.0f}, h_step {dh:+.0f}', {'V_step': dV, 'h_step': dh, 'duration': 600.0}
    else:
        raise ValueError(f'unknown grid {grid!r}')


def saturated(m: dict[str, Any]) -> bool:
    """An actuator sat at a limit for more than 1 s."""
    return m['beta_saturated_s'] > 1.0 or m['delta_e_saturated_s'] > 1.0


def violations(grid: str, values: dict[str, Any], m: dict[str, Any]) -> list[str]:
    """The bounds of ``grid`` that run ``m`` misses (empty: it meets them)."""
    bad = []
    if not m['converged']:
        bad.append(f'not converged ({m["reason"] or _why_not(m)})')
    if m['max_abs_alpha_deg'] > 10.0:
        bad.append(f'max |alpha| {m["max_abs_alpha_deg"]:.1f} deg > 10')
    if m['max_abs_Q_deg_s'] > 10.0:
        bad.append(f'max |Q| {m["max_abs_Q_deg_s"]:.1f} deg/s > 10')
    for name in ('V', 'h'):  # issue 10, item 2: no overshoot beyond 5 % of the step, saturated or not
        if not m[f'{name}_overshoot_pct'] <= 5.0:
            bad.append(f'{name} overshoot {m[f"{name}_overshoot_pct"]:.1f} % > 5')
    if grid in MAPS:
        pass
    elif grid == 'G1':
        if not saturated(m):
            h_bound = 30.0 * max(1.0, abs(values['h_step']) / 1000.0)
            if m['peak_abs_V_error'] > 2.0:
                bad.append(f'peak |V - V_c| {m["peak_abs_V_error"]:.2f} > 2')
            if m['peak_abs_h_error'] > h_bound:
                bad.append(f'peak |h - h_c| {m["peak_abs_h_error"]:.1f} > {h_bound:g}')
    elif grid == 'G2':
        if m['peak_abs_h_error'] > 50.0:
            bad.append(f'peak |h - h_c| {m["peak_abs_h_error"]:.1f} > 50')
        if m['peak_abs_V_error'] > 2.0 and m['beta_saturated_s'] <= 1.0:
            bad.append(f'peak |V - V_c| {m["peak_abs_V_error"]:.2f} > 2')
    else:  # G3 and the paper: the bounds of tests/test_acceptance.py
        limited = m['beta_upper_saturated_s'] > 1.0
        for key, bound, label in (('peak_abs_h_error', 30.0, 'peak |h - h_c|'),
                                  ('final_abs_h_error', 0.5, 'final |h - h_c|'),
                                  ('peak_abs_V_error', 15.0 if limited else 2.0, 'peak |V - V_c|'),
                                  ('final_abs_V_error', 0.05, 'final |V - V_c|'),
                                  ('V_c_98pct_s', 100.0, 'V_c 98 % at'), ('h_c_98pct_s', 100.0, 'h_c 98 % at')):
            if not m[key] <= bound:
                bad.append(f'{label} {m[key]:.3g} > {bound:g}')
    return bad


def _why_not(m: dict[str, Any]) -> str:
    if m['final_abs_V_cmd_error'] > metrics.CONVERGED_V_CMD_ERROR:
        return f'ends {m["final_abs_V_cmd_error"]:.3g} m/s from V_cmd'
    if m['final_abs_h_cmd_error'] > metrics.CONVERGED_H_CMD_ERROR:
        return f'ends {m["final_abs_h_cmd_error"]:.3g} m from h_cmd'
    return 'final error against the reference'


def feasibility(values: dict[str, Any]) -> dict[str, float]:
    """What the vehicle can do against what the paper's prefilter asks (level-flight trim, true model).

    ``accel_max``/``accel_min``: V' at full/minimum thrust with the trim alpha and elevator, at the
    start and at the target; ``asked_max``/``asked_min``: the extremes of ``V_c' + g h_c' / V_c`` of the
    ungoverned reference (a climb costs ``g h' / V`` of acceleration at constant thrust).
    """
    p = configuration.Config.of(values)
    vehicle = components.make_plant(p).vehicle
    out: dict[str, float] = {}
    for where, V, h in (('start', p.V0, p.h0), ('target', p.V0 + p.V_step, p.h0 + p.h_step)):
        try:
            point = trim(vehicle, V, h)
        except RuntimeError:
            out[f'trim_beta_{where}'] = math.nan
            continue
        out[f'trim_beta_{where}'] = point.beta
        for bound, beta in (('max', p.beta_max), ('min', p.beta_min)):
            out[f'accel_{bound}_{where}'] = vehicle.derivatives(point.state(), point.delta_e, beta)[0]
    s0 = components.make_plant(p).output()
    gen = components.make_reference(p.replace(paper_literal=True), s0)  # its V_c, h_c do not depend on the state
    asked = []
    for _ in range(p.step_count):
        r = gen.step(s0)
        asked.append(r.V_c_dot + G0 * r.h_c_dot / r.V_c)
    out['asked_max'], out['asked_min'] = max(asked), min(asked)
    return out


def _row(job: tuple[str, str, str, dict[str, Any]], m: dict[str, Any]) -> dict[str, Any]:
    grid, label, case, overrides = job
    values = {**BASE, **overrides, 'uncertainty_case': case}
    row = {'grid': grid, 'point': label, 'case': case, 'overrides': overrides, 'metrics': m,
           'violations': violations(grid, values, m)}
    if row['violations'] or saturated(m):
        row['feasibility'] = feasibility(values)
    return row


def _values(job: tuple[str, str, str, dict[str, Any]]) -> dict[str, Any]:
    return {**BASE, **job[3], 'uncertainty_case': job[2]}


def fly(job: tuple[str, str, str, dict[str, Any]]) -> dict[str, Any]:
    """One run with the direct engine."""
    values = _values(job)
    return _row(job, metrics.compute(simulate(values), values))


def fly_batch(jobs: list[tuple[str, str, str, dict[str, Any]]]) -> list[dict[str, Any]]:
    """Runs together with the batch engine (the same metrics as :func:`fly`, tests/test_batch*.py)."""
    return [_row(job, run.metrics) for job, run in zip(jobs, simulate_batch([_values(j) for j in jobs]))]


def _fmt(x: float, spec: str) -> str:
    return format(x, spec) if isinstance(x, (int, float)) and math.isfinite(x) else '-'


def markdown(grid: str, rows: list[dict[str, Any]], command: str, wall: float, engine: str) -> str:
    """The table of one grid: one line per run, the bounds it misses, and the feasibility numbers."""
    ok = sum(not r['violations'] for r in rows)
    lines = [f'# Grid {grid}: {ok} of {len(rows)} runs meet the bounds', '',
             f'`{command}` ({wall:.0f} s wall time). {engine.capitalize()} engine, shipped parameters '
             '(config/hsv_params.yaml, additions on). Errors against the references; `sat s` is the time '
             'beta / delta_e spent at a limit, `gov s` the time a governor was active. For a run with an '
             "actuator at a limit: `a max/min` is V' at full / minimum thrust at the start, target trim; "
             "`asked` the range of V_c' + g h_c'/V_c the paper's prefilter asks.", '',
             '| point | case | ok | peak dV | peak dh | max alpha | max Q | beta sat s | de sat s | gov s | '
             'V 98 % s | h 98 % s | V over % | h over % | a max (start, target) | a min (start, target) | asked | '
             'misses |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        m, f = r['metrics'], r.get('feasibility', {})
        a_max = f'{_fmt(f.get("accel_max_start"), ".2f")}, {_fmt(f.get("accel_max_target"), ".2f")}' if f else ''
        a_min = f'{_fmt(f.get("accel_min_start"), ".2f")}, {_fmt(f.get("accel_min_target"), ".2f")}' if f else ''
        asked = f'[{_fmt(f.get("asked_min"), ".2f")}, {_fmt(f.get("asked_max"), ".2f")}]' if f else ''
        lines.append(
            f'| {r["point"]} | {r["case"]} | {"yes" if not r["violations"] else "NO"} | '
            f'{_fmt(m["peak_abs_V_error"], ".2f")} | {_fmt(m["peak_abs_h_error"], ".1f")} | '
            f'{_fmt(m["max_abs_alpha_deg"], ".2f")} | {_fmt(m["max_abs_Q_deg_s"], ".2f")} | '
            f'{m["beta_saturated_s"]:.1f} | {m["delta_e_saturated_s"]:.1f} | {m["governor_active_s"]:.1f} | '
            f'{_fmt(m["V_98pct_s"], ".0f")} | {_fmt(m["h_98pct_s"], ".0f")} | '
            f'{_fmt(m["V_overshoot_pct"], ".2f")} | {_fmt(m["h_overshoot_pct"], ".2f")} | '
            f'{a_max} | {a_min} | {asked} | '
            f'{"; ".join(r["violations"])} |')
    return '\n'.join(lines) + '\n'


def figure(grid: str, rows: list[dict[str, Any]], path: Path) -> None:
    """One panel per case: each point a marker, filled by its peak |h - h_c|, a cross where it failed."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    xname, yname, xlabel, ylabel = MAPS[grid]
    cases = list(dict.fromkeys(r['case'] for r in rows))
    fig, axes = plt.subplots(1, len(cases), figsize=(5.0 * len(cases), 4.2), squeeze=False)
    for ax, case in zip(axes[0], cases):
        mine = [r for r in rows if r['case'] == case]
        good = [r for r in mine if r['metrics']['converged']]
        bad = [r for r in mine if not r['metrics']['converged']]
        sc = ax.scatter([r['overrides'][xname] for r in good], [r['overrides'][yname] for r in good],
                        c=[r['metrics']['peak_abs_h_error'] for r in good], cmap='viridis', s=120, vmin=0.0)
        ax.scatter([r['overrides'][xname] for r in bad], [r['overrides'][yname] for r in bad], marker='x',
                   c='r', s=120, label='not converged')
        fig.colorbar(sc, ax=ax, label='peak |h - h_c| (m), converged runs')
        ax.set(title=case, xlabel=xlabel, ylabel=ylabel)
        ax.legend(loc='upper left', bbox_to_anchor=(0.0, -0.13), fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--grid', action='append', choices=('G1', 'G2', 'G3', 'paper', *MAPS), required=True)
    ap.add_argument('--case', action='append', choices=CASES, help='only these cases (default: all ten)')
    ap.add_argument('--only', help='only the points whose label contains this (then nothing is written)')
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--engine', choices=('batch', 'direct'), default='batch',
                    help='batch: numpy arrays over runs, one batch per job (default); direct: one run at a time')
    ap.add_argument('--set', action='append', default=[], metavar='NAME:=VALUE',
                    help='override a parameter for every run (then nothing is written)')
    ap.add_argument('--controller', default='ii', help='fly this controller (another than ii writes '
                    'docs/grids/<controller>-<grid>.*)')
    args = ap.parse_args()
    overrides = {}
    for item in args.set:
        name, _, text = item.partition(':=')
        overrides[name] = json.loads(text) if text not in ('true', 'false') else text == 'true'
    configuration.validate({**overrides, 'controller': args.controller}, '--set')
    write = not overrides and not args.only
    prefix = '' if args.controller == 'ii' else f'{args.controller}-'
    if args.controller != 'ii':
        overrides['controller'] = args.controller
    for grid in args.grid:
        cases = args.case or (MAP_CASES if grid in MAPS else CASES)
        jobs = [(grid, label, case, {**ov, **overrides}) for label, ov in points(grid) for case in cases
                if not args.only or args.only in label]
        start = time.perf_counter()
        with get_context('fork').Pool(args.jobs) as pool:
            rows = []
            if args.engine == 'batch':  # one batch per job, rows back in grid order
                parts = [jobs[i::args.jobs] for i in range(args.jobs)]
                flown = pool.map(fly_batch, parts)
                done = [flown[n % args.jobs][n // args.jobs] for n in range(len(jobs))]
            else:
                done = list(pool.imap(fly, jobs))
            for row in done:
                rows.append(row)
                flag = 'ok ' if not row['violations'] else 'NO '
                print(f'{grid} {flag} {row["point"]:44s} {row["case"]:22s} ' + '; '.join(row['violations']), flush=True)
        wall = time.perf_counter() - start
        ok = sum(not r['violations'] for r in rows)
        print(f'{grid}: {ok} of {len(rows)} runs meet the bounds ({wall:.0f} s wall, {args.jobs} jobs)')
        if write:
            DOCS.mkdir(parents=True, exist_ok=True)
            (DOCS / f'{prefix}{grid}.json').write_text(json.dumps(rows, indent=1, default=float) + '\n')
            command = ' '.join(['.venv/bin/python bench/envelope.py --grid', grid, '--jobs', str(args.jobs),
                                *(['--engine', args.engine] if args.engine != 'batch' else []),
                                *(['--controller', args.controller] if prefix else []),
                                *(f'--case {c}' for c in args.case or ())])
            (DOCS / f'{prefix}{grid}.md').write_text(markdown(grid, rows, command, wall, args.engine))
            if grid in MAPS:
                figure(grid, rows, DOCS.parent / 'figures' / f'envelope-{grid}.png')


if __name__ == '__main__':
    main()
