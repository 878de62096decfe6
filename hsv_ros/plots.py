"""The paper's Figs. 1-3 from recorded runs (matplotlib, headless).

- fig1: V and h with their prefiltered references, every case overlaid, and the
  tracking errors ``V - V_c``, ``h - h_c``.
- fig2: each state the loop commands against its command, one column per case (the
  paper shows gamma, theta, Q against gamma_c, theta_c, Q_c for an uncertain and the
  nominal model). A state's command is the signal named ``<state>_c`` of
  ``/hsv/reference`` or of the controller's internals: whatever controller flew the
  run, its own INTERNALS say what it commands (docs/controllers.md).
- fig3: delta_e and beta with their limits, every case overlaid.
- internals: every internal of every run's controller, by the names its recording
  carries, one panel a name (runs of different controllers overlay the names they share).

With a sensor model on (a run with ``/hsv/state_true``) the lines are the truth and what the
sensors delivered (``/hsv/state``) is drawn under them, thin and grey, labelled ``measured``; with the
navigation filter on (a run with ``/hsv/navigation``) its estimate, what the controller saw, is drawn
over that, thin and green, labelled ``estimated``.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

from hsv_ros.configuration import Config
from hsv_ros.run_record import RunRecord, TopicTrace
from hsv_ros.signals import STATE, TOPIC_INTERNALS, TOPIC_NAVIGATION, TOPIC_REFERENCE, TOPIC_STATE, TOPIC_STATE_TRUE

DPI = 120
FIGSIZE = (10.0, 7.5)
DEG = 180.0 / math.pi


def _style(case: str, i: int) -> dict[str, Any]:
    return {'color': 'k' if case == 'nominal' else f'C{i}', 'lw': 1.2, 'label': case}


MEASURED = {'color': '0.6', 'lw': 0.6}
ESTIMATED = {'color': 'g', 'lw': 0.6}


def _truth(record: RunRecord) -> tuple[TopicTrace, TopicTrace | None]:
    """The true state, and the measured one when they differ (a sensor model was on)."""
    truth = record.topics.get(TOPIC_STATE_TRUE)
    return (record[TOPIC_STATE], None) if truth is None else (truth, record[TOPIC_STATE])


def _estimate(record: RunRecord) -> TopicTrace | None:
    """The navigation filter's estimate (:data:`hsv_ros.signals.NAVIGATION`), when it flew."""
    return record.topics.get(TOPIC_NAVIGATION)


def _limits(record: RunRecord) -> Config:
    """The run's configuration but its controller, which need not be installed where its recording is drawn."""
    return Config.of({k: v for k, v in record.meta.get('parameters', {}).items() if k != 'controller'})


def _controller(record: RunRecord) -> str:
    return str(record.meta.get('parameters', {}).get('controller', Config().controller))


def fig1(runs: dict[str, RunRecord], path: Path) -> Path:
    """Response to the altitude and velocity command (the paper's Fig. 1)."""
    fig, ax = plt.subplots(2, 2, figsize=FIGSIZE, sharex=True)
    for i, (case, rec) in enumerate(runs.items()):
        (s, seen), r = _truth(rec), rec[TOPIC_REFERENCE]
        n = len(r)
        st = _style(case, i)
        if seen is not None:
            for a, name in ((ax[0, 0], 'V'), (ax[0, 1], 'h')):
                a.plot(seen.t, seen[name], **MEASURED, label=f'{name} measured ({case})')
        est = _estimate(rec)
        if est is not None:
            for a, name in ((ax[0, 0], 'V'), (ax[0, 1], 'h')):
                a.plot(est.t, est[name], **ESTIMATED, label=f'{name} estimated ({case})')
        ax[0, 0].plot(s.t, s['V'], **st)
        ax[0, 1].plot(s.t, s['h'], **st)
        ax[1, 0].plot(r.t, s['V'][:n] - r['V_c'], **st)
        ax[1, 1].plot(r.t, s['h'][:n] - r['h_c'], **st)
        if i == 0:
            ax[0, 0].plot(r.t, r['V_c'], 'r--', lw=1.0, label='V_c (prefiltered)')
            ax[0, 1].plot(r.t, r['h_c'], 'r--', lw=1.0, label='h_c (prefiltered)')
    for a, title in zip(ax.flat, ('V (m/s)', 'h (m)', 'V - V_c (m/s)', 'h - h_c (m)')):
        a.set_title(title)
        a.grid(True, alpha=0.3)
    for a in ax[1]:
        a.set_xlabel('t (s)')
    ax[0, 0].legend(fontsize=8)
    fig.suptitle('Fig. 1: response to the altitude and velocity command')
    return save_figure(fig, path)


#: States fig1 shows already; fig2 shows the others that have a command.
_FIG1_STATES = ('V', 'h')
_UNITS = {'gamma': 'deg', 'theta': 'deg', 'alpha': 'deg', 'Q': 'deg/s', 'delta_e': 'deg'}


def commanded(rec: RunRecord) -> list[tuple[str, Any, np.ndarray]]:
    """``(state, times, command)`` of every state signal (beyond V and h) with a ``<state>_c`` signal on
    ``/hsv/reference`` or in the controller's internals, in the state's signal order."""
    out = []
    for name in STATE:
        if name in _FIG1_STATES:
            continue
        for topic in (TOPIC_REFERENCE, TOPIC_INTERNALS):
            trace = rec.topics.get(topic)
            if trace is not None and f'{name}_c' in trace.names:
                out.append((name, trace.t, trace[f'{name}_c']))
                break
    return out


def _scale(name: str) -> tuple[float, str]:
    unit = _UNITS.get(name, '')
    return (DEG, f' ({unit})') if unit.startswith('deg') else (1.0, '')


def fig2(runs: dict[str, RunRecord], path: Path) -> Path:
    """Each commanded state against its command (the paper's Fig. 2: FPA, pitch angle and pitch rate)."""
    cols = len(runs)
    per_run = {case: commanded(rec) for case, rec in runs.items()}
    rows = max(1, max(len(c) for c in per_run.values()))
    fig, ax = plt.subplots(rows, cols, figsize=(max(FIGSIZE[0], 3.2 * cols), max(FIGSIZE[1], 2.5 * rows)),
                           sharex=True, squeeze=False)
    for j, (case, rec) in enumerate(runs.items()):
        (s, seen), est = _truth(rec), _estimate(rec)
        for i, (name, tc, xc) in enumerate(per_run[case]):
            scale, unit = _scale(name)
            a = ax[i, j]
            if seen is not None:
                a.plot(seen.t, seen[name] * scale, **MEASURED, label=f'{name} measured')
            if est is not None:
                a.plot(est.t, est[name] * scale, **ESTIMATED, label=f'{name} estimated')
            a.plot(s.t, s[name] * scale, 'b', lw=1.2, label=name)
            a.plot(tc, xc * scale, 'r--', lw=1.0, label=f'{name}_c')
            a.grid(True, alpha=0.3)
            a.set_ylabel(name + unit)
            if j == 0 or i == 0:
                a.legend(fontsize=8, loc='upper right')
        ax[0, j].set_title(f'{chr(ord("a") + j)}) {case}')
        ax[-1, j].set_xlabel('t (s)')
    fig.suptitle('Fig. 2: tracking of the commanded states')
    return save_figure(fig, path)


def internals(runs: dict[str, RunRecord], path: Path, columns: int = 4) -> Path:
    """Every internal of each run's controller over time, one panel a name, runs overlaid."""
    names: list[str] = []
    for rec in runs.values():
        names += [n for n in rec[TOPIC_INTERNALS].names if n not in names] if TOPIC_INTERNALS in rec.topics else []
    rows = max(1, math.ceil(len(names) / columns))
    fig, ax = plt.subplots(rows, columns, figsize=(3.2 * columns, 1.9 * rows + 1.0), sharex=True, squeeze=False)
    for k, name in enumerate(names):
        a = ax.flat[k]
        for i, (case, rec) in enumerate(runs.items()):
            trace = rec.topics.get(TOPIC_INTERNALS)
            if trace is not None and name in trace.names:
                a.plot(trace.t, trace[name], **{**_style(case, i), 'lw': 1.0})
        a.set_title(name, fontsize=9)
        a.tick_params(labelsize=7)
        a.grid(True, alpha=0.3)
    for a in list(ax.flat)[len(names):]:
        a.set_visible(False)
    if names:
        ax.flat[0].legend(fontsize=7)
    controllers = sorted({_controller(rec) for rec in runs.values()})
    fig.suptitle(f'Internals of the controller{"s" if len(controllers) > 1 else ""} {", ".join(controllers)} '
                 '(/hsv/controller/internals)')
    return save_figure(fig, path)


def fig3(runs: dict[str, RunRecord], path: Path) -> Path:
    """Control inputs delta_e and beta with their limits (the paper's Fig. 3)."""
    fig, ax = plt.subplots(2, 1, figsize=FIGSIZE, sharex=True)
    limits = _limits(next(iter(runs.values())))
    for i, (case, rec) in enumerate(runs.items()):
        s = _truth(rec)[0]
        ax[0].plot(s.t, s['delta_e'] * DEG, **_style(case, i))
        ax[1].plot(s.t, s['beta'], **_style(case, i))
    for y in (-limits.elevator_limit_deg, limits.elevator_limit_deg):
        ax[0].axhline(y, color='gray', ls=':', lw=1.0)
    for y in (limits.beta_min, limits.beta_max):
        ax[1].axhline(y, color='gray', ls=':', lw=1.0)
    ax[0].set_ylabel('delta_e (deg)')
    ax[1].set_ylabel('beta')
    ax[1].set_xlabel('t (s)')
    for a in ax:
        a.grid(True, alpha=0.3)
    ax[0].legend(fontsize=8)
    ax[0].set_title('limits dotted')
    fig.suptitle('Fig. 3: control inputs')
    return save_figure(fig, path)


def save_figure(fig: Any, path: Path, dpi: int = DPI) -> Path:
    """Lay ``fig`` out, write it to ``path`` (its folder made) and close it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def all_figures(runs: dict[str, RunRecord], out: Path) -> list[Path]:
    """fig1.png, fig2.png, fig3.png and internals.png in ``out``; cases in the order given (internals.png only
    when a run has internals: a controller of another make need not publish them)."""
    if not runs:
        raise ValueError('no runs to plot')
    for case, rec in runs.items():
        if not len(rec[TOPIC_STATE]) or not np.all(np.isfinite(rec[TOPIC_STATE].values)):
            raise ValueError(f'run {case!r} has no finite state samples to plot')
    out = Path(out)
    figures = [fig1(runs, out / 'fig1.png'), fig2(runs, out / 'fig2.png'), fig3(runs, out / 'fig3.png')]
    if any(TOPIC_INTERNALS in rec.topics for rec in runs.values()):
        figures.append(internals(runs, out / 'internals.png'))
    return figures
