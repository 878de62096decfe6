"""Issue 32, item 5: the I&I controller's observers in the law or in a navigation stage after the filter.

Flies the issue-22 setting with ``navigation: ekf`` under air_data_poor through a loop of the compiled steps (the
direct engine's order: plant, sensor model, filter, reference, controller), in one of two placements:

- ``law``: the observers in the controller's step (as shipped), the reference fed the filter's estimate;
- ``stage``: the same :func:`hsv_ros.control.observers.observe` run on the filter's estimate, the reference and the
  controller (its observers off) fed ``gamma_hat``, ``theta - gamma_hat`` and ``h_hat`` in place of the estimate's.

Judged as ``bench/robust.py`` judges (issue 10's bounds on the truth, noise-sized finals). ``law`` reproduces the
batch engine's counts (a check of this loop); docs/design.md, "Navigation", has the numbers.

    .venv/bin/python bench/observer_stage.py law
    .venv/bin/python bench/observer_stage.py stage                # the paper set and the events, seeds 0-9
    .venv/bin/python bench/observer_stage.py stage --grid G3 --grid G2   # the grids, seed 0
"""
from __future__ import annotations

import argparse
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import robust

from hsv_ros import components, envelope, metrics, navigation, plant, reference, sensors, signals
from hsv_ros.configuration import Config
from hsv_ros.control import controller, layout, observers
from hsv_ros.control.base import CompiledController
from hsv_ros.plant import PlantState
from hsv_ros.run_record import RunRecord, TopicTrace
from hsv_ros.scenarios import PAPER_CASES

SETTING = {**robust.VARIANTS['observer_0.4_innovation_3_rate_aware_engagement_3_ekf'],
           'sensor_profile': 'air_data_poor'}


def fly(values: dict[str, Any], stage: bool) -> RunRecord:
    """One run of the issue-22 setting (``values`` on top), the observers in the law or (``stage``) after the filter."""
    c = Config.of({**robust.BASE, **SETTING, **values, **({'gamma_observer_wn': 0.0} if stage else {})})
    p_obs = controller.IIController.from_config(Config.of({**robust.BASE, **SETTING, **values})).p
    q = np.ascontiguousarray(p_obs[layout.P_GAMMA_OBSERVER:layout.P_RATE_AWARE])
    constants = np.ascontiguousarray(p_obs[layout.P_CONSTANTS:layout.P_COMMAND_FILTER])
    p = components.make_plant(c)
    sensor, nav = sensors.Sensor(c), navigation.Navigation(c)
    first, held = nav.align(c, sensor, p.output().array())
    o, seen, no_reference = np.zeros(observers.N_STATE), np.empty(plant.N_OUTPUT), np.zeros(len(signals.REFERENCE))
    o[observers.O_GAMMA_HAT], o[observers.O_H_HAT] = first[plant.Y_GAMMA], first[plant.Y_H]
    ref = components.make_reference(c, PlantState(0.0, *(float(v) for v in first)))
    ctrl = components.make_controller(c)
    assert isinstance(ctrl, CompiledController)
    step = type(ctrl).STEP
    n, dt = c.step_count, c.control_period
    truths, states = np.empty((n, plant.N_OUTPUT)), np.empty((n, plant.N_OUTPUT))
    refs, cmds, internals = np.empty((n, len(signals.REFERENCE))), np.empty((n, 2)), np.empty((n, len(ctrl.INTERNALS)))
    truth, r, cmd, internal = np.empty(plant.N_OUTPUT), np.empty(len(signals.REFERENCE)), held.copy(), \
        np.empty(len(ctrl.INTERNALS))
    limits = envelope.Envelope.from_config(c).array()
    k = 0
    while k < n:
        plant.output(p.x, p.p, truth)
        truths[k] = truth
        if envelope.departure(truth, limits) != envelope.INSIDE:
            break
        y = sensor.measure(k, truth)
        view = nav.step(y, cmd)[:plant.N_OUTPUT].copy()
        if navigation.diverged(nav.x, nav.p):
            break
        if stage:
            h_hat = o[observers.O_H_HAT]
            observers.observe(o, q, view, no_reference, constants, dt, True, seen)
            view = seen.copy()
            view[plant.Y_H] = h_hat
        reference.step(ref.x, ref.p, view, r)
        step(ctrl.x, ctrl.p, view, r, cmd, internal)
        states[k], refs[k], cmds[k], internals[k] = y, r, cmd, internal
        plant.environment(p.p, p.faults, p.wind, k)
        p.step(cmd[0], cmd[1])
        k += 1
    t = np.arange(k) * dt
    return RunRecord({signals.TOPIC_STATE: TopicTrace(signals.STATE, t, states[:k]),
                      signals.TOPIC_REFERENCE: TopicTrace(signals.REFERENCE, t, refs[:k]),
                      signals.TOPIC_COMMAND: TopicTrace(signals.COMMAND, t, cmds[:k]),
                      signals.TOPIC_INTERNALS: TopicTrace(tuple(ctrl.INTERNALS), t, internals[:k]),
                      signals.TOPIC_STATE_TRUE: TopicTrace(signals.STATE, t, truths[:k])},
                     {'engine': 'direct', 'parameters': c.values(), 'steps': k, 'diverged': k < n, 'reason': None})


def count(runs: list[dict[str, Any]], stage: bool, grid: str) -> str:
    def one(v: dict[str, Any]) -> tuple[bool, bool]:
        rec = fly(v, stage)
        diverged = bool(rec.meta['diverged'])
        return robust.judge(metrics.compute(rec, Config.of({**robust.BASE, **SETTING, **v})), diverged, True, grid,
                            v), diverged
    with ThreadPoolExecutor(2) as pool:
        res = list(pool.map(one, runs))
    out = f'{sum(ok for ok, _ in res)}/{len(res)} ({sum(d for _, d in res)} out) {dict(sorted(robust.MISSED.items()))}'
    robust.MISSED.clear()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('placement', choices=('law', 'stage'))
    ap.add_argument('--grid', action='append', choices=('G1', 'G2', 'G3'))
    args = ap.parse_args()
    robust.PROFILE = 'air_data_poor'
    stage = args.placement == 'stage'
    if args.grid:
        from envelope import CASES, points
        for grid in args.grid:
            runs = [{**ov, 'uncertainty_case': c, 'sensor_seed': 0} for _, ov in points(grid) for c in CASES]
            print(args.placement, grid, count(runs, stage, grid), flush=True)
        return
    print(args.placement, 'paper set', count([{'uncertainty_case': c, 'sensor_seed': s} for c in PAPER_CASES
                                              for s in range(10)], stage, 'paper'), flush=True)
    for name, event in robust.EVENTS.items():
        runs = [{**event, 'uncertainty_case': c, 'sensor_seed': s} for c in ('nominal', 'minus40') for s in range(10)]
        print(args.placement, name, count(runs, stage, 'paper'), flush=True)


if __name__ == '__main__':
    main()
