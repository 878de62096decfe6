"""Robust I&I adaptation under realistic conditions (issue 22, item 6): which modification flies what.

For each variant (a set of the robust-adaptation parameters of docs/design.md, "Robust adaptation")
flies, on the batch engine, 200 s each: the paper set under ``sensor_profile: ins_grade`` with
three sensor seeds; the three realistic events of item 6 under ins_grade (1-cos gust of 10 m/s,
50 % elevator effectiveness loss, 30 % thrust loss, each at t = 50 s) in nominal and minus40 (sensor seed 0;
``--sensor-seed N-M``: these seeds for the paper set and the events alike);
and the noise-free paper set, for the cost. A run counts when it meets the paper grid's bounds of
issue 10 on the truth (``bench/envelope.py``'s ``violations``). Prints one markdown table.

    .venv/bin/python bench/robust.py                         # every variant
    .venv/bin/python bench/robust.py --variant paper_law --variant alpha_c_2
    .venv/bin/python bench/robust.py --variant alpha_c_2 --grid G3 --grid G2 --grid G1 --grid random
    .venv/bin/python bench/robust.py --threads 1 --variant observer_0.4_innovation_3_rate_aware --grid G2 \
        --sensor-seed 1
    .venv/bin/python bench/robust.py --variant observer_0.4_innovation_3_rate_aware --grid G2 --sensor-seed 0-9 \
        --set r_Q=30 --misses   # ten noise draws, a parameter changed on top of the variant, every miss listed
    .venv/bin/python bench/robust.py --variant observer_0.4_innovation_3_rate_aware_engagement_3 --sensor-seed 0-9
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from envelope import violations

from hsv_ros import configuration, parameters
from hsv_ros.batch import simulate_batch
from hsv_ros.scenarios import PAPER_CASES

BASE = configuration.load_file(configuration.default_params_file())
#: The issue-10 controller: the defaults before the issue-22 setting shipped (issue 32, item 1). The variants of
#: issue 22's study below are changes to it, as they were measured.
ISSUE10 = {'gamma_observer_wn': 0.0, 'gamma_observer_innovation_wn': 0.0, 'rate_aware_adaptation': False,
           'bumpless_order': 2, 'bumpless_wn': 0.07}
#: The issue-22 setting (docs/design.md section 5, "The setting for item 6"): the shipped defaults since issue 32.
ITEM6 = {'gamma_observer_wn': 0.4, 'gamma_observer_innovation_wn': 3.0, 'rate_aware_adaptation': True,
         'bumpless_order': 3, 'bumpless_wn': 0.08}
STUDY: dict[str, dict[str, Any]] = {
    'issue10': {},
    'normalised_off': {'normalised_adaptation': False},
    'dead_zone_gamma_1e-5': {'dead_zone_gamma': 1e-5},
    'projection': {'estimate_projection': True},
    'reference_filter_2': {'fpa_reference_filter_wn': 2.0},
    'reference_2_gamma_5': {'fpa_reference_filter_wn': 2.0, 'gamma_filter_wn': 5.0},
    'alpha_c_5': {'alpha_c_filter_wn': 5.0},
    'alpha_c_3': {'alpha_c_filter_wn': 3.0},
    'alpha_c_2': {'alpha_c_filter_wn': 2.0},
    'alpha_c_2_dead_zone': {'alpha_c_filter_wn': 2.0, 'dead_zone_gamma': 1e-5},
    'alpha_c_5_reference_2': {'alpha_c_filter_wn': 5.0, 'fpa_reference_filter_wn': 2.0},
    'command_filter_6': {'command_filter_wn': 6.0},
    'observer_1_lift_1': {'gamma_observer_wn': 1.0, 'gamma_observer_lift': 1.0, 'h_observer_gain': 0.5},
    'observer_0.5_lift_0.8': {'gamma_observer_wn': 0.5, 'gamma_observer_lift': 0.8, 'h_observer_gain': 1.0},
    'observer_0.4_lift_0.7': {'gamma_observer_wn': 0.4, 'gamma_observer_lift': 0.7, 'h_observer_gain': 1.0},
    'observer_0.7_lift_0.8': {'gamma_observer_wn': 0.7, 'gamma_observer_lift': 0.8, 'h_observer_gain': 1.0},
    'observer_0.4_innovation_3': {'gamma_observer_wn': 0.4, 'gamma_observer_innovation_wn': 3.0},
    'observer_0.4_rate_aware': {'gamma_observer_wn': 0.4, 'rate_aware_adaptation': True},
    'observer_0.4_innovation_3_rate_aware': {'gamma_observer_wn': 0.4, 'gamma_observer_innovation_wn': 3.0,
                                             'rate_aware_adaptation': True},
    'observer_0.4_innovation_3_rate_aware_engagement_3': ITEM6,
    'observer_0.4_innovation_3_rate_aware_engagement_3_ekf': {**ITEM6, 'navigation': 'ekf'},
    'engagement_3_ekf': {'bumpless_order': 3, 'bumpless_wn': 0.08, 'navigation': 'ekf'},
    'rate_aware_engagement_3_ekf': {'rate_aware_adaptation': True, 'bumpless_order': 3, 'bumpless_wn': 0.08,
                                    'navigation': 'ekf'},
    'alpha_c_2_rate_aware_engagement_3_ekf': {'alpha_c_filter_wn': 2.0, 'rate_aware_adaptation': True,
                                              'bumpless_order': 3, 'bumpless_wn': 0.08, 'navigation': 'ekf'},
}
#: Each variant as the parameters it sets over the shipped file: ``paper_law``, ``shipped`` (the issue-22 setting)
#: and issue 22's study on the issue-10 controller.
VARIANTS: dict[str, dict[str, Any]] = {'paper_law': {'paper_literal': True}, 'shipped': {},
                                       **{name: {**ISSUE10, **v} for name, v in STUDY.items()}}
SEEDS = (0, 1, 2)
EVENTS = {'gust': {'gust_amplitude': 10.0, 'gust_onset': 50.0},
          'elevator_50': {'fault_elevator_effectiveness': 0.5, 'fault_elevator_effectiveness_onset': 50.0},
          'thrust_70': {'fault_thrust_effectiveness': 0.7, 'fault_thrust_onset': 50.0}}


#: Final-error bounds under ins_grade noise (m/s, m): 3 sigma of the profile's V and h noise. The loop
#: follows its measurement; at the end the truth sits a filtered noise away from the reference, so the
#: paper grid's 0.05 m/s and 0.5 m (and the convergence test's 0.05 m/s, 0.5 m from the targets) are
#: replaced by these for noisy runs; every other bound of issue 10 is unchanged.
NOISY_FINAL_V, NOISY_FINAL_H = 0.3, 3.0
#: The same per sensor profile (``--profile``): bounds on the final ``|V - V_c|``, ``|V - V_cmd|``, ``|h - h_c|``,
#: ``|h - h_cmd|``. ``air_data_poor``: its V and h carry a bias ``b`` and a drift (``sigma_d``, 60 s) no filter
#: can remove (nothing else measures speed or altitude; docs/design.md, "Navigation"), so the truth ends up to
#: ``|b| + 4 sigma_d`` from the reference the loop tracks (1 + 4 x 1 m/s, 5 + 4 x 10 m); the targets are set
#: from the first sample (``h_cmd = h_m(0) + h_step``; with the filter from its aligned estimate, the white noise
#: averaged out), so against them the bias cancels and the drift's change over 200 s and the first sample's white
#: noise remain: ``4 sqrt(2 sigma_d^2 + sigma_w^2)`` (9.8 m/s, 69 m; with the filter the noise term is smaller).
#: Four sigmas: a run misses one by chance with a probability below 1e-4.
NOISY_FINAL = {'ins_grade': (NOISY_FINAL_V,) * 2 + (NOISY_FINAL_H,) * 2, 'air_data_poor': (5.0, 9.8, 45.0, 69.0)}
#: The part no navigation filter can remove (the bias plus 4 drift sigmas of V and h): the truth sits up to this
#: far from the signal the loop tracks all along, so under air_data_poor the peak-error and overshoot bounds of
#: issue 10 are judged on the errors less it (each grid's bounds as written).
UNOBSERVABLE = {'ins_grade': (0.0, 0.0), 'air_data_poor': (5.0, 45.0)}
PROFILE = 'ins_grade'  #: the sensor profile of the noisy runs (``--profile``)
MISSED: dict[str, int] = {}
THREADS: int | None = None  #: the batch engine's threads (``--threads``; None: one per core)
SENSOR_SEEDS: tuple[int, ...] = (0,)  #: the sensor seeds of the grids and the events (``--sensor-seed``)
OVERRIDES: dict[str, Any] = {}  #: parameters set on top of every variant (``--set``)
LIST_MISSES = False  #: list every run that misses a bound (``--misses``)


def judge(m: dict[str, Any], diverged: bool, noisy: bool, grid: str = 'paper',
          values: dict[str, Any] | None = None) -> bool:
    """Whether run ``m`` meets the bounds of issue 10 of ``grid`` (``bench/envelope.py``; the paper grid's for
    the paper set and the random cases) on the truth, the final ones noise-sized for a noisy run; counts what it
    misses in :data:`MISSED`."""
    if noisy and UNOBSERVABLE[PROFILE][0]:  # the truth sits up to the unobservable error from what the loop tracks
        offset_v, offset_h = UNOBSERVABLE[PROFILE]
        v = values or {}
        steps = abs(v.get('V_step', BASE['V_step'])), abs(v.get('h_step', BASE['h_step']))
        allowed = {'peak_abs_V_error': offset_v, 'peak_abs_h_error': offset_h,  # no overshoot of a step of 0
                   'V_overshoot_pct': 100.0 * offset_v / steps[0] if steps[0] else 0.0,
                   'h_overshoot_pct': 100.0 * offset_h / steps[1] if steps[1] else 0.0}
        m = {**m, **{k: max(0.0, m[k] - a) for k, a in allowed.items()}}
    bounds = violations(grid, values or {}, m)
    if not noisy:
        bad = bounds
    else:
        final_v, final_v_cmd, final_h, final_h_cmd = NOISY_FINAL[PROFILE]
        bad = [b for b in bounds if not b.startswith(('final |', 'not converged ('))]
        if diverged or not m['completed']:
            bad.append('not completed')
        for key, bound in (('final_abs_V_error', final_v), ('final_abs_V_cmd_error', final_v_cmd),
                           ('final_abs_h_error', final_h), ('final_abs_h_cmd_error', final_h_cmd)):
            if not m[key] <= bound:
                bad.append(f'{key} > {bound:g}')
    for b in bad:
        words = b.split(' ')
        key = ' '.join(words[:2]) if b.startswith(('final', 'peak', 'max', 'V_c', 'h_c')) else words[0]
        MISSED[key] = MISSED.get(key, 0) + 1
    return not bad


def fly(runs: list[dict[str, Any]], grid: str = 'paper') -> list[tuple[bool, bool, dict[str, Any]]]:
    """``(meets the bounds of grid, left the envelope, metrics)`` of each run."""
    out = []
    for v, r in zip(runs, simulate_batch([{**BASE, **v} for v in runs], threads=THREADS)):
        noisy = v.get('sensor_profile', 'ideal') != 'ideal'
        out.append((judge(r.metrics, r.diverged, noisy, grid, v), r.diverged, r.metrics))
    return out


def count(results: list[tuple[bool, bool, dict[str, Any]]]) -> str:
    meets = sum(ok for ok, _, _ in results)
    out = sum(d for _, d, _ in results)
    return f'{meets}/{len(results)}' + (f' ({out} out)' if out else '')


def grids(name: str, which: list[str], random_cases: int) -> None:
    """Variant ``name`` over issue 10's grids (``bench/envelope.py``'s points and cases) and ``random_cases``
    seeded random +-40 % cases of the paper scenario, all under ins_grade (sensor seed ``--sensor-seed``), judged by
    :func:`judge` with each grid's own bounds (the paper grid's for the random cases); prints one line per grid."""
    from envelope import CASES, points
    v = {**VARIANTS[name], **OVERRIDES}
    for grid in which:
        if grid == 'random':
            runs = [({**v, 'uncertainty_case': f'random{i}', 'duration': 200.0}, f'random{i}')
                    for i in range(random_cases)]
        else:
            runs = [({**v, **ov, 'uncertainty_case': c}, f'{label}, {c}') for label, ov in points(grid) for c in CASES]
        runs = [({**r, 'sensor_profile': PROFILE, 'sensor_seed': seed}, f'seed {seed}: {label}')
                for seed in SENSOR_SEEDS for r, label in runs]
        start = time.perf_counter()
        res = fly([r for r, _ in runs], 'paper' if grid == 'random' else grid)
        worst = {k: max(m[k] for _, d, m in res if not d) if any(not d for _, d, _ in res) else float('nan')
                 for k in ('max_abs_alpha_deg', 'max_abs_Q_deg_s', 'peak_abs_h_error', 'final_abs_h_error',
                           'final_abs_V_error')}
        seeds = (f'seed {SENSOR_SEEDS[0]}' if len(SENSOR_SEEDS) == 1
                 else f'seeds {SENSOR_SEEDS[0]}-{SENSOR_SEEDS[-1]}')
        print(f'| {name}{"".join(f", {k}={val}" for k, val in OVERRIDES.items())} | {grid} ({PROFILE}, {seeds}) | '
              f'{count(res)} | '
              f'alpha {worst["max_abs_alpha_deg"]:.2f} deg, '
              f'Q {worst["max_abs_Q_deg_s"]:.2f} deg/s, peak dh {worst["peak_abs_h_error"]:.1f} m, final dh '
              f'{worst["final_abs_h_error"]:.2f} m, final dV {worst["final_abs_V_error"]:.3f} m/s | '
              f'{time.perf_counter() - start:.0f} s | {dict(sorted(MISSED.items()))} |', flush=True)
        MISSED.clear()
        if LIST_MISSES:
            for (ok, diverged, m), (r, label) in zip(res, runs):
                if not ok:
                    judge(m, diverged, True, 'paper' if grid == 'random' else grid, r)
                    print(f'<!-- miss: {label}{" (left the envelope)" if diverged else ""}: '
                          f'{", ".join(sorted(MISSED))}; max |Q| {m["max_abs_Q_deg_s"]:.2f} deg/s, '
                          f'peak dh {m["peak_abs_h_error"]:.1f} m -->')
                    MISSED.clear()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--variant', action='append', choices=tuple(VARIANTS))
    ap.add_argument('--duration', type=float, default=200.0)
    ap.add_argument('--grid', action='append', choices=('G1', 'G2', 'G3', 'random'),
                    help='fly the variant(s) over these grids under ins_grade instead (random: --random cases)')
    ap.add_argument('--random', type=int, default=200)
    ap.add_argument('--threads', type=int, help='batch threads (default: one per core)')
    ap.add_argument('--sensor-seed', metavar='N[-M]',
                    help="the sensor seed, or a range of them, of every noisy run (default: 0 for the grids and the "
                         "events, 0-2 for the paper set)")
    ap.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                    help='a parameter on top of every variant (VALUE as JSON, else text: 30, true, ideal; repeatable)')
    ap.add_argument('--misses', action='store_true', help='with --grid: list every run that misses a bound')
    ap.add_argument('--profile', choices=tuple(NOISY_FINAL), default='ins_grade',
                    help='the sensor profile of the noisy runs (default ins_grade)')
    args = ap.parse_args()
    global THREADS, SENSOR_SEEDS, LIST_MISSES, PROFILE
    THREADS, LIST_MISSES, PROFILE = args.threads, args.misses, args.profile
    try:
        first, _, last = (args.sensor_seed or '0').partition('-')
        if not (first.isdigit() and (last.isdigit() or not last)):
            raise ValueError(f'--sensor-seed {args.sensor_seed}: expected N or N-M')
        SENSOR_SEEDS = tuple(range(int(first), int(last or first) + 1))
        for item in args.set:
            key, sep, text = item.partition('=')
            if not sep:
                raise ValueError(f'--set {item}: expected NAME=VALUE')
            try:
                OVERRIDES[key] = json.loads(text)
            except ValueError:
                OVERRIDES[key] = text  # a name: ideal, ins_grade
    except ValueError as exc:
        ap.error(str(exc))
    if not SENSOR_SEEDS:
        ap.error(f'--sensor-seed {args.sensor_seed}: an empty range')
    paper_seeds = SENSOR_SEEDS if args.sensor_seed else SEEDS
    try:
        configuration.Config.of({**BASE, **OVERRIDES})
    except parameters.ConfigError as exc:
        ap.error(f'--set: {exc}')
    if args.grid:
        print('| variant | grid | meet the bounds | worst (runs that flew) | wall | missed |')
        print('|---|---|---|---|---|---|')
        for name in args.variant or VARIANTS:
            grids(name, args.grid, args.random)
        return
    print(f'| variant | {PROFILE}, paper set x {len(paper_seeds)} seeds | gust | elevator -50 % | thrust -30 % | '
          'noise-free paper set | noise-free worst: peak dV, peak dh, alpha, Q |')
    print('|---|---|---|---|---|---|---|')
    for name in args.variant or VARIANTS:
        v = {**VARIANTS[name], **OVERRIDES, 'duration': args.duration}
        start = time.perf_counter()
        noisy = fly([{**v, 'uncertainty_case': c, 'sensor_profile': PROFILE, 'sensor_seed': s}
                     for c in PAPER_CASES for s in paper_seeds])
        events = {e: fly([{**v, **ev, 'uncertainty_case': c, 'sensor_profile': PROFILE, 'sensor_seed': s}
                          for c in ('nominal', 'minus40') for s in SENSOR_SEEDS]) for e, ev in EVENTS.items()}
        clean = fly([{**v, 'uncertainty_case': c, 'navigation': 'none'} for c in PAPER_CASES])  # no sensors to filter
        worst = [max(m[k] for _, _, m in clean) for k in
                 ('peak_abs_V_error', 'peak_abs_h_error', 'max_abs_alpha_deg', 'max_abs_Q_deg_s')]
        label = name + ''.join(f', {k}={val}' for k, val in OVERRIDES.items())
        print(f'| {label} | {count(noisy)} | {count(events["gust"])} | {count(events["elevator_50"])} | '
              f'{count(events["thrust_70"])} | {count(clean)} | {worst[0]:.2f} m/s, {worst[1]:.1f} m, '
              f'{worst[2]:.2f} deg, {worst[3]:.2f} deg/s |', flush=True)
        print(f'<!-- {name}: {time.perf_counter() - start:.0f} s; missed: {dict(sorted(MISSED.items()))} -->',
              flush=True)
        MISSED.clear()


if __name__ == '__main__':
    main()
