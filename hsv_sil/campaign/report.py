"""A flown campaign on disk: ``campaign.json``, ``runs.csv``, ``report.md`` and figures.

Each run's row: its index, case and controller, every varied parameter, every
metric of :func:`hsv_ros.metrics.compute`, its ``outcome`` (``converged``, ``not
converged`` or ``diverged``) and, unless it converged, the ``reason``.

When the campaign varies the controller (a grid axis or variants), report.md sets
the controllers side by side (:func:`side_by_side`): one column per combination of
the varied parameters (the controller, say, times ``adaptation_gain_factor``), one
row per metric of :data:`COMPARISON_METRICS`, each cell the median, 90th
percentile and worst value over the runs of that column, and each column's worst
run with the command that flies it alone.
"""
from __future__ import annotations

import csv
import json
import math
import shlex
from pathlib import Path
from typing import Any

import numpy as np

from hsv_ros.parameters import value_text
from hsv_sil.campaign.spec import CampaignSpec, Run

#: Metrics quoted as percentiles in report.md.
ERROR_METRICS = ('peak_abs_V_error', 'final_abs_V_error', 'rms_V_error', 'peak_abs_h_error', 'final_abs_h_error',
                 'rms_h_error', 'max_abs_alpha_deg', 'max_abs_Q_deg_s', 'beta_saturated_s', 'beta_upper_saturated_s',
                 'delta_e_saturated_s', 'governor_active_s', 'final_abs_V_cmd_error', 'final_abs_h_cmd_error')
PERCENTILES = (50, 90, 99)
#: Metrics of the controllers' side-by-side table (docs/comparison.md), with their units.
COMPARISON_METRICS = (
    ('peak_abs_V_error', 'm/s'), ('peak_abs_gamma_error_deg', 'deg'), ('peak_abs_h_error', 'm'),
    ('ise_V_error', 'm^2/s'), ('iae_V_error', 'm'), ('ise_gamma_error', 'rad^2 s'), ('iae_gamma_error', 'rad s'),
    ('ise_h_error', 'm^2 s'), ('iae_h_error', 'm s'),
    ('V_error_settled_s', 's'), ('gamma_error_settled_s', 's'), ('h_error_settled_s', 's'),
    ('oracle_L2_V', 'm/s s^0.5'), ('oracle_L2_gamma', 'rad s^0.5'), ('oracle_L2_h', 'm s^0.5'),
    *((f'{v}_error_{at}', '') for v in ('P_V', 'P_gamma', 'P_Q') for at in ('1s', '10s', '100s', 'final')),
    ('effort_delta_e', 'rad^2 s'), ('effort_beta', 's'), ('tv_delta_e_cmd', 'rad'), ('tv_beta_cmd', ''),
    ('beta_saturated_s', 's'), ('delta_e_saturated_s', 's'), ('max_abs_alpha_deg', 'deg'), ('max_abs_Q_deg_s', 'deg/s'),
)
#: The paper scenario's acceptance bounds (tests/test_acceptance.py): a run's badness is its worst ratio.
V_SCALE, H_SCALE = 2.0, 30.0  #: m/s, m
WORST = 10


def outcome(m: dict[str, Any]) -> tuple[str, str | None]:
    """``(outcome, reason)`` of a run from its metrics."""
    if not m['completed']:
        return 'diverged', m.get('reason') or f'stopped after {m["samples"]} samples, t < {m["duration_s"]:.2f} s'
    if not m['converged']:
        return 'not converged', (f'final |V - V_c| = {m["final_abs_V_error"]:.3g} m/s, final |h - h_c| = '
                                 f'{m["final_abs_h_error"]:.3g} m, max |alpha| = {m["max_abs_alpha_deg"]:.3g} deg, '
                                 f'final |V - V_cmd| = {m["final_abs_V_cmd_error"]:.3g} m/s, final |h - h_cmd| = '
                                 f'{m["final_abs_h_cmd_error"]:.3g} m')
    return 'converged', None


def rows(runs: list[Run], results: list[dict[str, Any]], base: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """One flat row per run (campaign.json's ``runs``, runs.csv's lines); ``base`` (the campaign's common
    values) gives the controller of runs that do not vary it."""
    out = []
    for run, m in zip(runs, results):
        kind, reason = outcome(m)
        variant = {} if run.variant is None else {'variant': run.variant}
        controller = run.varied.get('controller', (base or {}).get('controller', 'ii'))
        out.append({'index': run.index, 'case': run.case, 'controller': controller, **variant, **run.varied, **m,
                    'outcome': kind, 'reason': reason})
    return out


def column(run: Run, spec: CampaignSpec) -> str:
    """The side-by-side column of a run: its variant and grid values (not its case or sampled values)."""
    parts = [run.variant] if run.variant is not None else []
    parts += [f'{n}={value_text(run.varied[n])}' for n in spec.grid]
    return ', '.join(parts) or 'all runs'


def compares_controllers(spec: CampaignSpec) -> bool:
    return 'controller' in spec.grid or any('controller' in v for v in spec.variants.values())


def side_by_side(table: list[dict[str, Any]], runs: list[Run], spec: CampaignSpec, parameters: dict[str, Any]) -> str:
    """Markdown: the runs' metrics per column (:func:`column`), median / p90 / worst of each."""
    columns: dict[str, list[dict[str, Any]]] = {}
    for row in table:
        columns.setdefault(column(runs[row['index']], spec), []).append(row)
    names = list(columns)
    lines = ['| metric | ' + ' | '.join(names) + ' |', '|---|' + '---|' * len(names)]
    lines.append('| runs: converged / not / diverged | ' + ' | '.join(
        '{converged} / {not converged} / {diverged}'.format(**counts(rs)) for rs in columns.values()) + ' |')
    for name, unit in COMPARISON_METRICS:
        cells = []
        for rs in columns.values():
            x = np.array([r.get(name, math.nan) for r in rs if r['outcome'] != 'diverged'], dtype=float)
            x = x[np.isfinite(x)]
            cells.append(' / '.join(f'{v:.3g}' for v in (*np.percentile(x, (50, 90)), x.max())) if len(x) else '-')
        if any(c != '-' for c in cells):
            lines.append(f'| {name}' + (f' ({unit})' if unit else '') + ' | ' + ' | '.join(cells) + ' |')
    lines += ['', 'Each column\'s worst run (as in "The worst runs" below):', '']
    for label, rs in columns.items():
        row = worst(rs, 1)[0]
        lines.append(f'- {label}: run {row["index"]} ({row["case"]}, {row["outcome"]}, peak dV '
                     f'{row["peak_abs_V_error"]:.4g} m/s, peak dh {row["peak_abs_h_error"]:.4g} m): '
                     f'`{reproduce_command(spec, runs[row["index"]], parameters)}`')
    return '\n'.join(lines)


def badness(row: dict[str, Any]) -> tuple[int, float]:
    """Sort key of the worst runs: diverged, then not converged, then the larger normalised peak error."""
    rank = {'diverged': 2, 'not converged': 1, 'converged': 0}[row['outcome']]
    peak = max(row['peak_abs_V_error'] / V_SCALE, row['peak_abs_h_error'] / H_SCALE)
    return rank, peak if math.isfinite(peak) else math.inf


def worst(table: list[dict[str, Any]], k: int) -> list[dict[str, Any]]:
    return sorted(table, key=badness, reverse=True)[:k]


def reproduce_command(spec: CampaignSpec, run: Run, base: dict[str, Any]) -> str:
    """The ``hsv sil`` command that flies ``run`` alone with the direct engine."""
    words = ['hsv', 'sil', '--engine', 'direct', '--case', run.case, '--duration', repr(run.values(base)['duration'])]
    if spec.params:
        words += ['--params', spec.params]
    for name, value in {**spec.set, **run.varied}.items():
        if name != 'duration':
            words += ['-p', f'{name}:={value_text(value)}']
    return shlex.join(words + ['--out', f'runs/campaign-run-{run.index}'])


def write_json(path: Path, document: dict[str, Any]) -> None:
    """``document`` as JSON, its objects indented and every list an item a line (a run of ``runs`` a line):
    each item through json's C encoder (``indent=`` takes its Python one: 0.21 against 0.11 s for a thousand
    runs). An object with keys that are not strings is written as json writes it, on one line."""
    def text(value: Any, pad: str) -> str:
        inner = pad + ' '
        if isinstance(value, dict) and value and all(isinstance(k, str) for k in value):
            return '{\n' + ',\n'.join(f'{inner}{json.dumps(k)}: {text(v, inner)}' for k, v in value.items()) \
                + f'\n{pad}}}'
        if isinstance(value, list) and value:
            return '[\n' + ',\n'.join(inner + json.dumps(v) for v in value) + f'\n{pad}]'
        return json.dumps(value)

    path.write_text(text(document, '') + '\n')


def write_csv(path: Path, table: list[dict[str, Any]]) -> None:
    names = list(dict.fromkeys(k for row in table for k in row))
    with path.open('w', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=names)
        writer.writeheader()
        writer.writerows({k: repr(v) if isinstance(v, float) else v for k, v in row.items()} for row in table)


def counts(table: list[dict[str, Any]]) -> dict[str, int]:
    return {kind: sum(r['outcome'] == kind for r in table) for kind in ('converged', 'not converged', 'diverged')}


def percentile_table(table: list[dict[str, Any]]) -> str:
    """Markdown: min, percentiles and max of every error metric over the runs that completed."""
    done = [r for r in table if r['outcome'] != 'diverged']
    head = ['metric', 'min', *(f'p{p}' for p in PERCENTILES), 'max']
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for name in ERROR_METRICS:
        x = np.array([r[name] for r in done], dtype=float)
        x = x[np.isfinite(x)]
        cells = [f'{v:.4g}' for v in (x.min(), *np.percentile(x, PERCENTILES), x.max())] if len(x) else ['-'] * 5
        lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def report_markdown(document: dict[str, Any], table: list[dict[str, Any]], runs: list[Run], spec: CampaignSpec,
                    figures: list[str]) -> str:
    c = counts(table)
    varied = spec.varied_names()
    lines = [
        '# Campaign report', '',
        f'{len(table)} runs ({len(spec.cases)} case(s)'
        + (f' x {len(spec.variants)} variants' if spec.variants else '')
        + (f' x {", ".join(varied)}' if varied else '') + f'), {document["duration_s"]:g} s each, '
        f'engine {document["engine"]}, {document["workers"]} worker(s) ({document["scheduler"]}): '
        f'{document["wall_time_s"]:.1f} s wall, {len(table) / document["wall_time_s"]:.1f} runs/s.', '',
        f'- converged: {c["converged"]}', f'- not converged: {c["not converged"]}', f'- diverged: {c["diverged"]}', '',
        *(['## Controllers side by side', '',
           'Median / 90th percentile / worst over the runs that completed (every case of the column); '
           'metrics: hsv_ros/metrics.py.', '', side_by_side(table, runs, spec, document['parameters']), '']
          if compares_controllers(spec) else []),
        f'## Error metrics over the {len(table) - c["diverged"]} runs that completed', '',
        percentile_table(table), '',
        f'## The {min(WORST, len(table))} worst runs', '',
        'Diverged first, then not converged, then by max(peak |V - V_c| / 2 m/s, peak |h - h_c| / 30 m).', '',
        '| run | case | ' + ('variant | ' if spec.variants else '') + ''.join(f'{n} | ' for n in varied)
        + 'outcome | peak dV m/s | peak dh m | max alpha deg | reproduce alone |',
        '|' + '---|' * (7 + bool(spec.variants) + len(varied)),
    ]
    for row in worst(table, WORST):
        run = runs[row['index']]
        lines.append(f'| {row["index"]} | {row["case"]} | ' + (f'{run.variant} | ' if spec.variants else '')
                     + ''.join(f'{_cell(row[n])} | ' for n in varied)
                     + f'{row["outcome"]} | {row["peak_abs_V_error"]:.4g} | {row["peak_abs_h_error"]:.4g} | '
                     f'{row["max_abs_alpha_deg"]:.3g} | `{reproduce_command(spec, run, document["parameters"])}` |')
    if figures:
        lines += ['', '## Figures', ''] + [f'![{Path(f).stem}]({Path(f).name})' for f in figures]
    return '\n'.join(lines) + '\n'


def _cell(value: Any) -> str:
    """A varied value in a table: a number to six digits, anything else (a controller's name) as it is."""
    return f'{value:.6g}' if isinstance(value, float) else value_text(value)


def figures(table: list[dict[str, Any]], varied: list[str], out: Path) -> list[Path]:
    """``peak_errors.png`` (histograms, one per controller when the controller varies) and, with two
    varied numeric parameters, ``map.png`` (outcome map)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from hsv_ros.plots import save_figure
    paths = []
    done = [r for r in table if r['outcome'] != 'diverged']
    controllers = list(dict.fromkeys(r['controller'] for r in table))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, name, unit in zip(axes, ('peak_abs_V_error', 'peak_abs_h_error'), ('m/s', 'm')):
        x = np.array([r[name] for r in done], dtype=float)
        bins = np.histogram_bin_edges(x[np.isfinite(x)], bins=min(50, max(5, len(x) // 5)))
        if len(controllers) == 1:
            ax.hist(x[np.isfinite(x)], bins=bins, color='tab:blue')
        else:
            for c in controllers:
                xc = np.array([r[name] for r in done if r['controller'] == c], dtype=float)
                ax.hist(xc[np.isfinite(xc)], bins=bins, histtype='step', lw=1.5, label=c)
            ax.legend(title='controller')
        ax.set_xlabel(f'{name} ({unit})')
        ax.set_ylabel('runs')
    fig.suptitle(f'Peak tracking errors of the {len(done)} runs that completed ({len(table) - len(done)} diverged)')
    paths.append(save_figure(fig, out / 'peak_errors.png', dpi=110))
    numeric = [n for n in varied if all(isinstance(r[n], (int, float)) and not isinstance(r[n], bool) for r in table)]
    if len(numeric) >= 2:
        x_name, y_name = numeric[:2]
        points: dict[tuple[float, float], list[dict[str, Any]]] = {}
        for r in table:
            points.setdefault((r[x_name], r[y_name]), []).append(r)
        xy = np.array(list(points), dtype=float)
        share = np.array([sum(r['outcome'] == 'converged' for r in rs) / len(rs) for rs in points.values()])
        lost = np.array([any(r['outcome'] == 'diverged' for r in rs) for rs in points.values()])
        fig, ax = plt.subplots(figsize=(6.4, 5))
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=share, cmap='RdYlGn', vmin=0, vmax=1, s=60, edgecolors='k')
        if lost.any():
            ax.scatter(xy[lost, 0], xy[lost, 1], marker='x', c='k', s=30, label='a run diverged')
            ax.legend(loc='best')
        fig.colorbar(sc, ax=ax, label='share of runs converged')
        ax.set_xlabel(x_name)
        ax.set_ylabel(y_name)
        per = len(table) // max(1, len(points))
        ax.set_title(f'Outcome over {x_name} and {y_name} ({per} run(s) a point)')
        paths.append(save_figure(fig, out / 'map.png', dpi=110))
    return paths
