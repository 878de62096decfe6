"""docs/comparison.md's numbers and figures from a flown ``config/campaigns/ii-vs-ce.yaml``.

Reads the campaign's ``campaign.json``, writes its report again with this
checkout's report code (``report.md``, figures), and prints the tables of
docs/comparison.md: the controllers side by side over every case, the paper set
case by case, and the I&I law against the CE law case by case (paired: the same
case, both at their shipped gains). ``--figures DIR`` also draws the comparison's
figures: the distribution of the peak errors and of the distance to the oracle
over the random cases, and the nominal case's time histories flown again by the
direct engine for the three controllers. ``--summary FILE`` writes the tables' numbers as JSON.

    .venv/bin/hsv campaign --spec config/campaigns/ii-vs-ce.yaml --out runs/ii-vs-ce
    .venv/bin/python bench/comparison.py runs/ii-vs-ce --figures docs/figures --summary docs/comparison.json

``--noise FOLDER`` adds the ins_grade variants when they were flown as a campaign of their own
(the spec's ins_grade variants alone), with their report written there too.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hsv_ros.scenarios import PAPER_CASES
from hsv_sil.campaign import report
from hsv_sil.campaign.spec import CampaignSpec

#: The columns compared head to head: each law at its shipped adaptation gains.
II, CE, ORACLE = 'ii x1', 'ce x1', 'oracle'
#: The ins_grade columns compared head to head: each law as shipped.
NOISY_II, NOISY_CE, NOISY_ORACLE = 'ii ins_grade', 'ce ins_grade', 'oracle ins_grade'
#: Metrics of the head-to-head table (lower is better for all of them).
PAIRED = ('peak_abs_V_error', 'peak_abs_h_error', 'peak_abs_gamma_error_deg', 'ise_V_error', 'ise_h_error',
          'iae_gamma_error', 'oracle_L2_V', 'oracle_L2_h', 'max_abs_Q_deg_s', 'tv_delta_e_cmd', 'tv_beta_cmd',
          'effort_delta_e', 'beta_saturated_s', 'P_V_error_final', 'P_gamma_error_final', 'P_Q_error_final')
PAPER_COLUMNS = (('outcome', '{}'), ('peak_abs_V_error', '{:.2f}'), ('peak_abs_h_error', '{:.1f}'),
                 ('ise_V_error', '{:.3g}'), ('ise_h_error', '{:.3g}'), ('oracle_L2_h', '{:.3g}'),
                 ('max_abs_Q_deg_s', '{:.2f}'), ('tv_delta_e_cmd', '{:.3g}'), ('beta_saturated_s', '{:.2f}'))


def load(folder: Path) -> tuple[dict[str, Any], CampaignSpec]:
    document = json.loads((folder / 'campaign.json').read_text())
    return document, CampaignSpec.from_mapping(document['spec'], str(folder / 'campaign.json'))


def paper_table(table: list[dict[str, Any]]) -> str:
    lines = ['| case | controller | ' + ' | '.join(n for n, _ in PAPER_COLUMNS) + ' |',
             '|---|---|' + '---|' * len(PAPER_COLUMNS)]
    for case in PAPER_CASES:
        for variant in (II, CE, ORACLE):
            row = next((r for r in table if r['case'] == case and r.get('variant') == variant), None)
            if row is None:
                continue
            cells = [fmt.format(row[n]) if isinstance(row[n], str) or math.isfinite(row[n]) else '-'
                     for n, fmt in PAPER_COLUMNS]
            lines.append(f'| {case} | {variant} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def head_to_head(table: list[dict[str, Any]], ii: str = II, ce: str = CE,
                 oracle: str = ORACLE) -> tuple[str, dict[str, Any]]:
    """I&I against CE on every case both completed: the share of cases in which I&I's value is lower."""
    by = {(r['case'], r.get('variant')): r for r in table}
    cases = sorted({r['case'] for r in table})
    both = [c for c in cases if by[(c, ii)]['outcome'] != 'diverged' and by[(c, ce)]['outcome'] != 'diverged']
    out: dict[str, Any] = {'variants': [ii, ce], 'cases': len(cases), 'both_completed': len(both),
                           'converged': {v: sum(by[(c, v)]['outcome'] == 'converged' for c in cases)
                                         for v in (ii, ce, oracle)},
                           'diverged': {v: sum(by[(c, v)]['outcome'] == 'diverged' for c in cases)
                                        for v in (ii, ce, oracle)},
                           'metrics': {}}
    lines = ['| metric | I&I lower in | median ratio CE / I&I | I&I median | CE median |', '|---|---|---|---|---|']
    for name in PAIRED:
        a = np.array([by[(c, ii)][name] for c in both], dtype=float)
        b = np.array([by[(c, ce)][name] for c in both], dtype=float)
        ok = np.isfinite(a) & np.isfinite(b)
        a, b = a[ok], b[ok]
        if not len(a):
            continue
        lower = float(np.mean(a < b))
        with np.errstate(divide='ignore', invalid='ignore'):
            ratio = float(np.median(b / a)) if np.all(a > 0) else math.nan
        out['metrics'][name] = {'ii_lower_share': lower, 'median_ratio_ce_over_ii': ratio,
                                'ii_median': float(np.median(a)), 'ce_median': float(np.median(b)), 'n': len(a)}
        lines.append(f'| {name} | {100 * lower:.1f} % of {len(a)} | {ratio:.3g} | {np.median(a):.3g} | '
                     f'{np.median(b):.3g} |')
    return '\n'.join(lines), out


def draw(table: list[dict[str, Any]], parameters: dict[str, Any], out: Path) -> list[Path]:
    """``comparison-distributions.png`` and ``comparison-nominal.png`` in ``out``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    from hsv_ros import signals
    from hsv_ros.control.truth import true_parameters
    from hsv_ros.plots import save_figure
    from hsv_ros.simulation import simulate
    from hsv_ros.uncertainty import get_case
    truth = true_parameters(get_case('nominal').apply())
    random_rows = [r for r in table if r['case'].startswith('random') and r['outcome'] != 'diverged']
    names = (('peak_abs_V_error', 'peak |V - V_c| (m/s)'), ('peak_abs_h_error', 'peak |h - h_c| (m)'),
             ('oracle_L2_h', 'L2 distance to the oracle, h (m s^0.5)'), ('max_abs_Q_deg_s', 'max |Q| (deg/s)'))
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    for ax, (name, label) in zip(axes.flat, names):
        for variant, style in ((II, 'C0-'), ('ii x0.1', 'C0:'), (CE, 'C3-'), ('ce x0.1', 'C3:'), (ORACLE, 'k-')):
            x = np.sort([r[name] for r in random_rows if r.get('variant') == variant])
            if len(x) and not (name.startswith('oracle') and variant == ORACLE):
                ax.plot(x, np.arange(1, len(x) + 1) / len(x), style, lw=1.4, label=f'{variant} ({len(x)})')
        ax.set_xscale('log')
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel(label)
        ax.set_ylabel('share of random cases')
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8, title='runs that completed')
    fig.suptitle('1000 random ±40 % cases, paper scenario: distributions (x1: shipped gains, x0.1: all adaptation '
                 'gains / 10)')
    paths = [save_figure(fig, out / 'comparison-distributions.png', dpi=110)]

    records = {c: simulate({**parameters, 'controller': c, 'uncertainty_case': 'nominal'})
               for c in ('ii', 'ce', 'oracle')}
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    for c, rec in records.items():
        s, r, i = rec[signals.TOPIC_STATE], rec[signals.TOPIC_REFERENCE], rec[signals.TOPIC_INTERNALS]
        st = {'ii': ('C0', 'ii (I&I)'), 'ce': ('C3', 'ce (CE)'), 'oracle': ('k', 'oracle')}[c]
        kw = {'color': st[0], 'lw': 1.1, 'label': st[1]}
        axes[0, 0].plot(s.t, s['V'] - r['V_c'], **kw)
        axes[0, 1].plot(s.t, s['h'] - r['h_c'], **kw)
        axes[1, 0].plot(s.t, np.degrees(s['Q']), **kw)
        axes[1, 1].plot(s.t, s['beta'], **kw)
        axes[2, 0].plot(s.t, np.degrees(s['delta_e']), **kw)
        if c != 'oracle':
            for vector, ls in (('P_V', '-'), ('P_Q', '--')):
                est = np.column_stack([i[f'{vector}_{k}'] for k in range(len(truth[vector]))])
                err = np.linalg.norm(est - truth[vector], axis=1) / np.linalg.norm(truth[vector])
                axes[2, 1].plot(s.t, err, color=st[0], ls=ls, lw=1.1, label=f'{st[1]}: {vector}')
    for ax, title in zip(axes.flat, ('V - V_c (m/s)', 'h - h_c (m)', 'Q (deg/s)', 'beta', 'delta_e (deg)',
                                     '|P_hat - P| / |P|')):
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('t (s)')
    axes[0, 0].legend(fontsize=8)
    axes[2, 1].legend(fontsize=7)
    fig.suptitle('Nominal case, paper scenario, shipped gains: the three controllers')
    paths.append(save_figure(fig, out / 'comparison-nominal.png', dpi=110))
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('folder', type=Path, help='the campaign output folder (campaign.json)')
    ap.add_argument('--figures', type=Path, help='also draw the comparison figures into this folder')
    ap.add_argument('--summary', type=Path, help='write the numbers as JSON')
    ap.add_argument('--noise', type=Path, help='also the ins_grade variants, flown as a campaign of their own')
    args = ap.parse_args()
    document, spec = load(args.folder)
    table = document['runs']
    gathered = report.Summary.of(spec, table)
    figures = [str(p) for p in report.figures(gathered, args.folder)]
    (args.folder / 'report.md').write_text(report.report_markdown(document, gathered, figures))
    side = report.side_by_side(gathered, document['parameters'])
    paired, summary = head_to_head(table)
    print('## Side by side, every case\n\n' + side + '\n\n## The paper set\n\n' + paper_table(table)
          + '\n\n## I&I against CE, case by case (shipped gains)\n\n' + paired)
    print(f"\n{len(table)} runs, {document['wall_time_s']:.0f} s wall, engine {document['engine']}, "
          f"{document['workers']} worker(s), revision {document['git_revision']}")
    noise: dict[str, Any] = {}
    if args.noise:
        noisy, noisy_spec = load(args.noise)
        noisy_gathered = report.Summary.of(noisy_spec, noisy['runs'])
        noise_figures = [str(p) for p in report.figures(noisy_gathered, args.noise)]
        (args.noise / 'report.md').write_text(report.report_markdown(noisy, noisy_gathered, noise_figures))
        paired_noise, noise = head_to_head(noisy['runs'], NOISY_II, NOISY_CE, NOISY_ORACLE)
        print('\n## ins_grade, side by side\n\n' + report.side_by_side(noisy_gathered, noisy['parameters'])
              + f'\n\n## ins_grade: {NOISY_II} against {NOISY_CE}\n\n' + paired_noise)
        print(f"\n{len(noisy['runs'])} runs, {noisy['wall_time_s']:.0f} s wall")
        noise['wall_time_s'] = noisy['wall_time_s']
    if args.figures:
        for path in draw(table, document['parameters'], args.figures):
            print(f'wrote {path}')
    if args.summary:
        args.summary.write_text(json.dumps({'wall_time_s': document['wall_time_s'], 'runs': len(table),
                                            'git_revision': document['git_revision'], **summary,
                                            **({'ins_grade': noise} if noise else {})}, indent=1) + '\n')
        print(f'wrote {args.summary}')


if __name__ == '__main__':
    main()
