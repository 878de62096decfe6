"""The navigation node's cost to a lock-step run: stepping time with and without it, interleaved.

Flies the same in-process, authenticated lock-step run (``--duration`` s, nominal, ``sensor_profile:
ins_grade``, the issue-22 controller setting of docs/realism.md) with ``navigation: none`` and ``ekf`` in
turn, ``--reps`` times, and prints the stepping time per control period (wall time from the first state to
the last) of each, the ratio of the medians and each pair's ratio; then the filter's compiled step alone.

    .venv/bin/python bench/navigation.py --reps 6
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from hsv_ros import components, navigation, plant, sensors
from hsv_ros.configuration import Config
from hsv_ros.ros.domain import lease
from hsv_sil.inproc import run_inproc

#: The issue-22 setting, which flies ins_grade (the shipped gains do not: docs/realism.md).
VALUES = {'uncertainty_case': 'nominal', 'sensor_profile': 'ins_grade', 'gamma_observer_wn': 0.4,
          'gamma_observer_innovation_wn': 3.0, 'rate_aware_adaptation': True, 'bumpless_order': 3,
          'bumpless_wn': 0.08}


def filter_step_us(samples: int = 5000) -> float:
    """Mean time of one :func:`hsv_ros.navigation.step` call fusing a new sample, in us (Python call included)."""
    c = Config.of({**VALUES, 'navigation': 'ekf'})
    p, sensor, nav = components.make_plant(c), sensors.Sensor(c), navigation.Navigation(c)
    y, cmd = np.empty(plant.N_OUTPUT), np.array([0.0, 0.2])
    plant.output(p.x, p.p, y)
    measured = [sensor.measure(k, y).copy() for k in range(samples + 1)]
    nav.step(measured[0], cmd)
    start = time.perf_counter()
    for z in measured[1:]:
        nav.step(z, cmd)
    return (time.perf_counter() - start) / samples * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=5.0)
    parser.add_argument('--reps', type=int, default=6)
    options = parser.parse_args()
    steps = round(options.duration * 100)
    per_period: dict[str, list[float]] = {'none': [], 'ekf': []}
    with lease() as held:
        for _ in range(options.reps):
            for nav in per_period:
                record = run_inproc({**VALUES, 'duration': options.duration, 'navigation': nav},
                                    domain_id=held.domain_id, authenticate=True)
                assert record.meta['steps'] == steps and record.meta['complete'], record.meta
                per_period[nav].append(record.meta['stepping_time'] / steps * 1e6)
    for nav, us in per_period.items():
        runs = ' '.join(f'{t:.0f}' for t in us)
        print(f'navigation {nav:4s}: {statistics.median(us):6.1f} us a period (median; {runs})')
    print(f'ekf / none: {statistics.median(per_period["ekf"]) / statistics.median(per_period["none"]):.2f} '
          f'(pairs: {" ".join(f"{a / b:.2f}" for a, b in zip(per_period["ekf"], per_period["none"]))})')
    print(f'the filter step alone: {filter_step_us():.1f} us')


if __name__ == '__main__':
    main()
