"""A flown campaign on disk: ``campaign.json``, ``runs.csv``, ``report.md`` and figures.

They are built from the campaign's results file (:mod:`hsv_sil.campaign.store`) a row at
a time: :func:`write_tables` streams the rows into ``campaign.json`` and ``runs.csv``
and gathers into a :class:`Summary` what the report and the figures quote (counts,
the quoted metrics' values, the worst runs, the map's points), so that the memory a
report takes grows by 8 bytes a run per quoted metric, not by the runs' rows.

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
import heapq
import json
import math
import shlex
from array import array
from collections.abc import Iterable
from dataclasses import dataclass, field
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


def side_by_side(summary: Summary, parameters: dict[str, Any]) -> str:
    """Markdown: the runs' metrics per column (:func:`column`), median / p90 / worst of each."""
    spec = summary.spec
    columns = summary.columns
    names = list(columns)
    lines = ['| metric | ' + ' | '.join(names) + ' |', '|---|' + '---|' * len(names)]
    lines.append('| runs: converged / not / diverged | ' + ' | '.join(
        '{converged} / {not converged} / {diverged}'.format(**c.counts) for c in columns.values()) + ' |')
    for name, unit in COMPARISON_METRICS:
        cells = []
        for c in columns.values():
            x = np.frombuffer(c.values[name], dtype=float)
            cells.append(' / '.join(f'{v:.3g}' for v in (*np.percentile(x, (50, 90)), x.max())) if len(x) else '-')
        if any(c != '-' for c in cells):
            lines.append(f'| {name}' + (f' ({unit})' if unit else '') + ' | ' + ' | '.join(cells) + ' |')
    lines += ['', 'Each column\'s worst run (as in "The worst runs" below):', '']
    for label, c in columns.items():
        row = c.worst.rows()[0]
        lines.append(f'- {label}: run {row["index"]} ({row["case"]}, {row["outcome"]}, peak dV '
                     f'{row["peak_abs_V_error"]:.4g} m/s, peak dh {row["peak_abs_h_error"]:.4g} m): '
                     f'`{reproduce_command(spec, spec.run(row["index"]), parameters)}`')
    return '\n'.join(lines)


def badness(row: dict[str, Any]) -> tuple[int, float]:
    """Sort key of the worst runs: diverged, then not converged, then the larger normalised peak error."""
    rank = {'diverged': 2, 'not converged': 1, 'converged': 0}[row['outcome']]
    peak = max(row['peak_abs_V_error'] / V_SCALE, row['peak_abs_h_error'] / H_SCALE)
    return rank, peak if math.isfinite(peak) else math.inf


class Worst:
    """The ``k`` worst rows seen (:func:`badness`; of two as bad, the earlier run), kept as they come."""

    def __init__(self, k: int) -> None:
        self.k = k
        self._heap: list[tuple[tuple[int, float], int, dict[str, Any]]] = []

    def add(self, row: dict[str, Any]) -> None:
        item = (badness(row), -row['index'], row)
        if len(self._heap) < self.k:
            heapq.heappush(self._heap, item)
        elif item[:2] > self._heap[0][:2]:
            heapq.heapreplace(self._heap, item)

    def rows(self) -> list[dict[str, Any]]:
        """Worst first."""
        return [row for *_, row in sorted(self._heap, key=lambda item: item[:2], reverse=True)]


def reproduce_command(spec: CampaignSpec, run: Run, base: dict[str, Any]) -> str:
    """The ``hsv sil`` command that flies ``run`` alone with the direct engine."""
    words = ['hsv', 'sil', '--engine', 'direct', '--case', run.case, '--duration', repr(run.values(base)['duration'])]
    if spec.params:
        words += ['--params', spec.params]
    for name, value in {**spec.set, **run.varied}.items():
        if name != 'duration':
            words += ['-p', f'{name}:={value_text(value)}']
    return shlex.join(words + ['--out', f'runs/campaign-run-{run.index}'])


def _json_text(value: Any, pad: str) -> str:
    """``value`` as JSON, its objects indented and every list an item a line, each item through json's C
    encoder (``indent=`` takes its Python one: 0.21 against 0.11 s for a thousand runs). An object with keys
    that are not strings is written as json writes it, on one line."""
    inner = pad + ' '
    if isinstance(value, dict) and value and all(isinstance(k, str) for k in value):
        return '{\n' + ',\n'.join(f'{inner}{json.dumps(k)}: {_json_text(v, inner)}' for k, v in value.items()) \
            + f'\n{pad}}}'
    if isinstance(value, list) and value:
        return '[\n' + ',\n'.join(inner + json.dumps(v) for v in value) + f'\n{pad}]'
    return json.dumps(value)


def write_tables(out: Path, document: dict[str, Any], rows: Iterable[tuple[Run, dict[str, Any]]],
                 names: list[str], summary: Summary) -> None:
    """``campaign.json`` (``document`` and, last, its ``runs``: a run a line) and ``runs.csv`` (columns
    ``names``), written a row at a time; each row also goes into ``summary``.

    :param rows: every run with its row, in index order.
    """
    head = _json_text(document, '')
    with (out / 'campaign.json').open('w') as js, (out / 'runs.csv').open('w', newline='') as f:
        js.write(head[:-2] + ',\n "runs": [')  # the document's last line is its closing brace
        writer = csv.DictWriter(f, fieldnames=names)
        writer.writeheader()
        sep = '\n'
        for run, row in rows:
            summary.add(run, row)
            js.write(sep + '  ' + json.dumps(row))
            sep = ',\n'
            writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
        js.write('\n ]\n}\n')


def percentile_table(summary: Summary) -> str:
    """Markdown: min, percentiles and max of every error metric over the runs that completed."""
    head = ['metric', 'min', *(f'p{p}' for p in PERCENTILES), 'max']
    lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for name in ERROR_METRICS:
        x = np.frombuffer(summary.errors[name], dtype=float)
        cells = [f'{v:.4g}' for v in (x.min(), *np.percentile(x, PERCENTILES), x.max())] if len(x) else ['-'] * 5
        lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def _counts() -> dict[str, int]:
    return {'converged': 0, 'not converged': 0, 'diverged': 0}


def _finite(x: float) -> bool:
    return isinstance(x, float) and math.isfinite(x)


@dataclass
class Column:
    """A column of the side-by-side table: its counts, each comparison metric's finite values over the runs
    that completed, its worst run."""

    counts: dict[str, int] = field(default_factory=_counts)
    values: dict[str, array] = field(default_factory=lambda: {n: array('d') for n, _ in COMPARISON_METRICS})
    worst: Worst = field(default_factory=lambda: Worst(1))


class Summary:
    """What report.md, the printed table and the figures quote of a campaign, gathered a row at a time
    (:meth:`add`, in index order)."""

    def __init__(self, spec: CampaignSpec, worst: int = WORST) -> None:
        self.spec = spec
        self.runs = 0
        self.counts = _counts()
        #: Each error metric's finite values over the runs that completed.
        self.errors = {name: array('d') for name in ERROR_METRICS}
        self.worst = Worst(max(WORST, worst))  #: the report's worst runs (and those ``--mcap-worst`` re-flies)
        #: Side-by-side columns (:func:`column`), when the campaign varies the controller.
        self.columns: dict[str, Column] = {}
        #: Per controller (in order of appearance), the peak errors of its runs that completed.
        self.peaks: dict[str, dict[str, array]] = {}
        grid_numeric = [n for n in spec.grid if all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                      for v in spec.grid[n])]
        #: The map's two axes (the first two numeric varied parameters) and, per point, runs, converged, diverged.
        self.map_axes = [n for n in spec.varied_names() if n in spec.sample or n in grid_numeric][:2]
        self.points: dict[tuple[float, float], list[int]] = {}

    @classmethod
    def of(cls, spec: CampaignSpec, table: Iterable[dict[str, Any]]) -> Summary:
        """The summary of a whole table (``campaign.json``'s ``runs``)."""
        summary = cls(spec)
        for run, row in zip(spec.iter_runs(), table, strict=True):
            summary.add(run, row)
        return summary

    def add(self, run: Run, row: dict[str, Any]) -> None:
        self.runs += 1
        kind = row['outcome']
        self.counts[kind] += 1
        self.worst.add(row)
        done = kind != 'diverged'
        if done:
            for name, values in self.errors.items():
                if _finite(row[name]):
                    values.append(row[name])
            peaks = self.peaks.setdefault(row['controller'], {'peak_abs_V_error': array('d'),
                                                              'peak_abs_h_error': array('d')})
            for name, values in peaks.items():
                values.append(row[name])
        else:
            self.peaks.setdefault(row['controller'], {'peak_abs_V_error': array('d'), 'peak_abs_h_error': array('d')})
        if compares_controllers(self.spec):
            c = self.columns.setdefault(column(run, self.spec), Column())
            c.counts[kind] += 1
            c.worst.add(row)
            if done:
                for name, values in c.values.items():
                    if _finite(row.get(name, math.nan)):
                        values.append(row[name])
        if len(self.map_axes) == 2:
            point = self.points.setdefault((row[self.map_axes[0]], row[self.map_axes[1]]), [0, 0, 0])
            point[0] += 1
            point[1] += kind == 'converged'
            point[2] += kind == 'diverged'


def report_markdown(document: dict[str, Any], summary: Summary, figures: list[str]) -> str:
    c = summary.counts
    spec = summary.spec
    n = summary.runs
    flown = document.get('runs_flown', n)
    varied = spec.varied_names()
    lines = [
        '# Campaign report', '',
        f'{n} runs ({len(spec.cases)} case(s)'
        + (f' x {len(spec.variants)} variants' if spec.variants else '')
        + (f' x {", ".join(varied)}' if varied else '') + f'), {document["duration_s"]:g} s each, '
        f'engine {document["engine"]}, {document["workers"]} worker(s) ({document["scheduler"]}): '
        f'{document["wall_time_s"]:.1f} s wall, {flown / document["wall_time_s"]:.1f} runs/s'
        + (f' (the {flown} runs flown by the last command; {n - flown} were flown before it stopped)'
           if flown != n else '') + '.', '',
        f'- converged: {c["converged"]}', f'- not converged: {c["not converged"]}', f'- diverged: {c["diverged"]}', '',
        *(['## Controllers side by side', '',
           'Median / 90th percentile / worst over the runs that completed (every case of the column); '
           'metrics: hsv_ros/metrics.py.', '', side_by_side(summary, document['parameters']), '']
          if compares_controllers(spec) else []),
        f'## Error metrics over the {n - c["diverged"]} runs that completed', '',
        percentile_table(summary), '',
        f'## The {min(WORST, n)} worst runs', '',
        'Diverged first, then not converged, then by max(peak |V - V_c| / 2 m/s, peak |h - h_c| / 30 m).', '',
        '| run | case | ' + ('variant | ' if spec.variants else '') + ''.join(f'{n} | ' for n in varied)
        + 'outcome | peak dV m/s | peak dh m | max alpha deg | reproduce alone |',
        '|' + '---|' * (7 + bool(spec.variants) + len(varied)),
    ]
    for row in summary.worst.rows()[:WORST]:
        run = spec.run(row['index'])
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


def figures(summary: Summary, out: Path) -> list[Path]:
    """``peak_errors.png`` (histograms, one per controller when the controller varies) and, with two
    varied numeric parameters, ``map.png`` (outcome map)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from hsv_ros.plots import save_figure
    paths = []
    done = summary.runs - summary.counts['diverged']
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, name, unit in zip(axes, ('peak_abs_V_error', 'peak_abs_h_error'), ('m/s', 'm')):
        per = {c: np.frombuffer(p[name], dtype=float) for c, p in summary.peaks.items()}
        x = np.concatenate(list(per.values()))
        bins = np.histogram_bin_edges(x[np.isfinite(x)], bins=min(50, max(5, len(x) // 5)))
        if len(per) == 1:
            ax.hist(x[np.isfinite(x)], bins=bins, color='tab:blue')
        else:
            for c, xc in per.items():
                ax.hist(xc[np.isfinite(xc)], bins=bins, histtype='step', lw=1.5, label=c)
            ax.legend(title='controller')
        ax.set_xlabel(f'{name} ({unit})')
        ax.set_ylabel('runs')
    fig.suptitle(f'Peak tracking errors of the {done} runs that completed ({summary.runs - done} diverged)')
    paths.append(save_figure(fig, out / 'peak_errors.png', dpi=110))
    if len(summary.map_axes) == 2:
        x_name, y_name = summary.map_axes
        xy = np.array(list(summary.points), dtype=float)
        tallies = np.array(list(summary.points.values()), dtype=float).reshape(-1, 3)
        share = tallies[:, 1] / tallies[:, 0]
        lost = tallies[:, 2] > 0
        fig, ax = plt.subplots(figsize=(6.4, 5))
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=share, cmap='RdYlGn', vmin=0, vmax=1, s=60, edgecolors='k')
        if lost.any():
            ax.scatter(xy[lost, 0], xy[lost, 1], marker='x', c='k', s=30, label='a run diverged')
            ax.legend(loc='best')
        fig.colorbar(sc, ax=ax, label='share of runs converged')
        ax.set_xlabel(x_name)
        ax.set_ylabel(y_name)
        per_point = summary.runs // max(1, len(summary.points))
        ax.set_title(f'Outcome over {x_name} and {y_name} ({per_point} run(s) a point)')
        paths.append(save_figure(fig, out / 'map.png', dpi=110))
    return paths
