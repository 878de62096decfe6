"""Evidence for renewing the ``paper_literal`` digests: the compiled core against the Python core it replaced.

The Python core of revision 379f087 (the last before the compiled one) flies a run and, at
every control period, hands its plant, reference and controller states to the compiled
steps of this checkout, which take one period from there. The relative difference of each
one-period result (next plant state, reference, command, internals, next states) is the local
error of the port: libm-sized if both implement the same equations in the same order, but
for summation order (BLAS dot products and matrix products in 379f087, index-order sums
here). The whole-run difference then shows how the closed loop grows those last bits.

    .venv/bin/python bench/compiled_vs_python.py [--old DIR]   # DIR: a checkout of 379f087

Prints one line per run: the largest local relative difference of any quantity over all
steps, and the largest whole-run relative difference of any published signal.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

RUNS: dict[str, dict[str, object]] = {
    'thrust_low_drag_high 40 s, paper_literal': {'duration': 40.0, 'uncertainty_case': 'thrust_low_drag_high',
                                                 'paper_literal': True},
    'off-trim 1 s, paper_literal': {'duration': 1.0, 'gamma0': 0.005, 'Q0': 0.01, 'paper_literal': True},
    'minus40 200 s, additions on': {'duration': 200.0, 'uncertainty_case': 'minus40'},
}

#: Run inside the old checkout: every period's states before the step and what the step produced.
OLD = r'''
import json, sys
import numpy as np
from hsv_ros import components, signals
from hsv_ros.configuration import Config
values = json.loads(sys.argv[1])
c = Config.of(values)
plant = components.make_plant(c)
ref = components.make_reference(c, plant.output())
ctl = components.make_controller(c)
rows = {k: [] for k in ('plant', 'ref_x', 'ctl_x', 'y', 'r', 'cmd', 'int', 'plant_next', 'ref_next', 'ctl_next')}
def ref_state(g):
    return [*g.V_filter.filter.x, *g.h_filter.filter.x, *g.engagement.x, g.V_cmd, g.h_cmd, g.integral]
def ctl_state(k):
    out = []
    for m in (k.velocity, k.fpa, k.pitch_rate):
        out += [m.e_f, *m.phi_f, *m.P_hat]
    return out + [k.theta_err_f, *k.command_filter.x, float(k.started)]
for step in range(c.step_count):
    s = plant.output()
    rows['plant'].append(list(plant.x)); rows['ref_x'].append(ref_state(ref)); rows['ctl_x'].append(ctl_state(ctl))
    r = ref.step(s)
    out = ctl.step(s, r)
    plant.step(out.command.delta_e_cmd, out.command.beta_cmd)
    rows['y'].append(signals.state_values(s)); rows['r'].append(signals.reference_values(r))
    rows['cmd'].append(signals.command_values(out.command)); rows['int'].append(list(out.internal_values()))
    rows['plant_next'].append(list(plant.x)); rows['ref_next'].append(ref_state(ref))
    rows['ctl_next'].append(ctl_state(ctl))
np.savez(sys.argv[2], **{k: np.array(v) for k, v in rows.items()})
'''


def _relative(a: np.ndarray, b: np.ndarray, scale: np.ndarray) -> float:
    """Largest ``|a - b|`` relative to each quantity's largest magnitude over the run (``scale``):
    many quantities cross zero, where an element-wise relative difference says nothing."""
    diff = np.abs(a - b)
    if not diff.size:
        return 0.0
    return float(np.max(np.where(diff == 0.0, 0.0, diff / np.where(scale == 0.0, 1.0, scale))))


def compare(old_dir: Path, values: dict[str, object]) -> tuple[float, float, str]:
    from hsv_ros import components, plant, reference, signals
    from hsv_ros.configuration import Config
    from hsv_ros.control.base import CompiledController
    from hsv_ros.simulation import simulate

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'old.npz'
        subprocess.run([sys.executable, '-c', OLD, json.dumps(values), str(path)], check=True,
                       env={**os.environ, 'PYTHONPATH': str(old_dir)}, cwd=old_dir)
        old = dict(np.load(path))
    c = Config.of(values)
    p = components.make_plant(c)
    g = components.make_reference(c, p.output())
    k = components.make_controller(c)
    assert isinstance(k, CompiledController)
    worst, where = 0.0, ''
    scale = {key: np.max(np.abs(v), axis=0) for key, v in old.items()}
    y, r, cmd, internals = np.empty(9), np.empty(8), np.empty(2), np.empty(len(k.INTERNALS))
    for i in range(len(old['plant'])):
        px, rx, cx = old['plant'][i].copy(), old['ref_x'][i].copy(), old['ctl_x'][i].copy()
        plant.output(px, p.p, y)
        reference.step(rx, g.p, y, r)
        type(k).STEP(cx, k.p, y, r, cmd, internals)
        plant.step(px, p.p, cmd[0], cmd[1])
        for name, new, key in (('state', y, 'y'), ('reference', r, 'r'), ('command', cmd, 'cmd'),
                               ('internals', internals, 'int'), ('next plant state', px, 'plant_next'),
                               ('next reference state', rx, 'ref_next'), ('next controller state', cx, 'ctl_next')):
            e = _relative(new, old[key][i], scale[key])
            if e > worst:
                worst, where = e, f'{name} at step {i}'
    record = simulate(values)
    run = max(_relative(record[t].values, old[key], scale[key]) for t, key in ((signals.TOPIC_STATE, 'y'),
              (signals.TOPIC_REFERENCE, 'r'), (signals.TOPIC_COMMAND, 'cmd'), (signals.TOPIC_INTERNALS, 'int')))
    return worst, run, where


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--old', type=Path, help='a checkout of revision 379f087 (default: a temporary worktree)')
    args = parser.parse_args()
    repo = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as tmp:
        old_dir = args.old
        if old_dir is None:
            old_dir = Path(tmp) / 'old'
            subprocess.run(['git', '-C', str(repo), 'worktree', 'add', '--detach', str(old_dir), '379f087'],
                           check=True, capture_output=True)
        try:
            for name, values in RUNS.items():
                local, run, where = compare(old_dir, values)
                print(f'{name}: largest one-period relative difference {local:.2e} ({where}); '
                      f'whole run {run:.2e}')
        finally:
            if args.old is None:
                subprocess.run(['git', '-C', str(repo), 'worktree', 'remove', '--force', str(old_dir)],
                               check=False, capture_output=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
