"""Robustness of one gain set: the paper set plus 20 random ±40 % cases under variations.

Prints a markdown table (one row per variation) and writes
``bench/results/robustness-<date>-<host>.json``. Direct engine, 200 s runs.

    .venv/bin/python bench/robustness.py [--jobs 2] [--variant NAME ...]
"""
from __future__ import annotations

import argparse
import json
import platform
import socket
import time
from datetime import date
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from hsv_ros import metrics, parameters
from hsv_ros.scenarios import SCENARIOS
from hsv_ros.simulation import simulate

CASES = (*SCENARIOS['paper'].cases, 'thrust_low', 'lift_low_drag_high', *SCENARIOS['random'].cases)
BASE = parameters.load_file(parameters.default_params_file())
R = ('r_V', 'r_gamma', 'r_Q')
VARIANTS = {
    'baseline (config/hsv_params.yaml)': {},
    'all r x 0.5': {k: BASE[k] * 0.5 for k in R},
    'all r x 3': {k: BASE[k] * 3.0 for k in R},
    'lambda 10': {'lam': 10.0},
    'lambda 40': {'lam': 40.0},
    'h prefilter wn 0.1': {'h_wn': 0.1},
    'V prefilter wn 0.06': {'V_wn': 0.06},
    'command filter 15 rad/s': {'command_filter_wn': 15.0},
}


def _fly(job):
    name, case, overrides = job
    values = {**BASE, **overrides, 'uncertainty_case': case, 'duration': 200.0}
    return name, case, metrics.compute(simulate(values), values)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--variant', action='append', choices=list(VARIANTS))
    args = ap.parse_args()
    names = args.variant or list(VARIANTS)
    jobs = [(n, c, VARIANTS[n]) for n in names for c in CASES]
    start = time.perf_counter()
    with get_context('fork').Pool(args.jobs) as pool:
        flown = pool.map(_fly, jobs)
    rows: dict[str, dict[str, Any]] = {}
    for name in names:
        ms = {c: m for n, c, m in flown if n == name}
        ok = [m for m in ms.values() if m['converged']]
        unlimited = [m for m in ok if m['beta_upper_saturated_s'] <= 1.0]
        rows[name] = {
            'overrides': VARIANTS[name], 'cases': len(ms), 'converged': len(ok),
            'diverged_cases': sorted(c for c, m in ms.items() if not m['converged']),
            'thrust_limited_cases': sorted(c for c, m in ms.items() if m['beta_upper_saturated_s'] > 1.0),
            'worst_peak_V_error_not_thrust_limited': max((m['peak_abs_V_error'] for m in unlimited), default=None),
            'worst_peak_V_error': max((m['peak_abs_V_error'] for m in ok), default=None),
            'worst_peak_h_error': max((m['peak_abs_h_error'] for m in ok), default=None),
            'worst_final_h_error': max((m['final_abs_h_error'] for m in ok), default=None),
            'worst_alpha_deg': max((m['max_abs_alpha_deg'] for m in ok), default=None),
            'worst_Q_deg_s': max((m['max_abs_Q_deg_s'] for m in ok), default=None),
        }
    print('| variation | converged | thrust-limited | worst peak dV (m/s), not limited / all | '
          'worst peak dh (m) | worst max alpha (deg) | worst max Q (deg/s) |')
    print('|---|---|---|---|---|---|---|')
    for name, r in rows.items():
        def f(v, fmt):
            return (fmt.format(v) if v is not None else '-')
        print(f"| {name} | {r['converged']}/{r['cases']} | {len(r['thrust_limited_cases'])} | "
              f"{f(r['worst_peak_V_error_not_thrust_limited'], '{:.2f}')} / {f(r['worst_peak_V_error'], '{:.2f}')} | "
              f"{f(r['worst_peak_h_error'], '{:.1f}')} | {f(r['worst_alpha_deg'], '{:.2f}')} | "
              f"{f(r['worst_Q_deg_s'], '{:.2f}')} |")
    host = socket.gethostname()
    out = Path(__file__).parent / 'results' / f'robustness-{date.today()}-{host}.json'
    out.write_text(json.dumps({'machine': platform.platform(), 'cpus': __import__('os').cpu_count(),
                               'wall_time_s': time.perf_counter() - start, 'variants': rows}, indent=2) + '\n')
    print(f'\nwrote {out} ({time.perf_counter() - start:.0f} s)')


if __name__ == '__main__':
    main()
