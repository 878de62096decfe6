"""Fly a batch of runs together: ``state -> reference -> command -> plant`` for all runs per period.

:func:`simulate_batch` is the batch counterpart of :func:`hsv_ros.simulation.simulate`:
the same pieces are built for each run by :mod:`hsv_ros.components`, their
parameters and initial states gathered into columns, and every control period
does what the direct engine does for one run. A run whose state leaves its
envelope (:mod:`hsv_ros.envelope`; a state that stops being finite is outside)
stops with the direct engine's reason (its column is dropped) without
disturbing the others. Runs are grouped by what must be shared (control rate,
substeps, duration); the results come back in input order.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import groupby
from typing import Any, ClassVar, TypeVar

import numpy as np

from hsv_ros import components, signals
from hsv_ros.actuators import ActuatorLimits
from hsv_ros.batch.envelope import BatchEnvelope
from hsv_ros.batch.loop import BatchController, BatchLimits, BatchReference
from hsv_ros.batch.metrics import OnlineMetrics
from hsv_ros.batch.plant import BatchPlant
from hsv_ros.control import IIController
from hsv_ros.envelope import Envelope
from hsv_ros.parameters import CONTROLLER, REFERENCE, SPECS, Config, ConfigError
from hsv_ros.reference import ReferenceGenerator
from hsv_ros.run_record import RunRecord, TopicTrace

#: Parameters the batch engine reads (through :mod:`hsv_ros.components`).
IMPLEMENTED = frozenset({'controller', 'paper_literal',
    'control_rate_hz', 'uncertainty_case', 'plant_substeps', 'duration', 'V0', 'h0', 'gamma0', 'theta0', 'Q0',
    'elevator_time_constant', 'elevator_limit_deg', 'elevator_rate_limit_deg_s', 'engine_wn', 'engine_zeta',
    'beta_min', 'beta_max', 'envelope_alpha_deg', 'envelope_Q_deg_s', 'envelope_V_min', 'envelope_V_max',
    'envelope_h_min', 'envelope_h_max',
    'k_h', 'k_i', 'V_wn', 'V_zeta', 'h_wn', 'h_zeta', 'V_step', 'h_step',
    'bumpless_start', 'bumpless_wn', 'reference_governor', 'governor_gain',
    'lam', 'k_V', 'r_V', 'k_gamma', 'r_gamma', 'k_theta', 'k_Q', 'r_Q', 'command_filter_wn',
    'saturation_aware_adaptation', 'normalised_adaptation', 'adaptation_q_ref', 'adaptation_r_Q_factor'})
#: Parameters of the ROS nodes' stepping only: they do not change what a run computes.
NOT_APPLICABLE = frozenset({'lockstep', 'real_time_factor', 'command_timeout', 'timeout_policy',
                            'max_held_commands', 'peer_change_policy', 'peer_wait_timeout'})
#: Values the batch engine can fly of parameters that choose an implementation.
ONLY = {'controller': ('ii',)}
#: Runs that must be stepped in separate batches when these differ.
SHARED = ('control_rate_hz', 'plant_substeps', 'duration')


class UnsupportedError(ConfigError):
    """A run the batch engine cannot fly as the direct engine would."""


def unsupported_parameters() -> list[str]:
    """Parameters of the table the batch engine does not implement (empty: it implements them all)."""
    return sorted(s.name for s in SPECS if s.name not in IMPLEMENTED | NOT_APPLICABLE)


def check_supported(configs: Sequence[Config] = ()) -> None:
    """:raises UnsupportedError: naming the parameters (or the values of ``configs``) the batch engine
        does not implement."""
    missing = unsupported_parameters()
    if missing:
        raise UnsupportedError(f'the batch engine does not implement parameter(s) {", ".join(missing)}; '
                               'fly with --engine direct')
    for name, allowed in ONLY.items():
        other = sorted({getattr(c, name) for c in configs} - set(allowed))
        if other:
            raise UnsupportedError(f'the batch engine flies {name} {", ".join(allowed)} only, not '
                                   f'{", ".join(other)}; fly with --engine direct')


@dataclass
class BatchRun:
    """One run's outcome: its metrics (:func:`hsv_ros.metrics.compute` keys, ``reason`` says why a run
    stopped) and, if asked, its record."""

    metrics: dict[str, Any]
    diverged: bool
    record: RunRecord | None = None


class _History:
    """Every signal of every sample, for :func:`simulate_batch` with ``record=True`` (tests, re-plots)."""

    NAMES: ClassVar[dict[str, tuple[str, ...]]] = {
        signals.TOPIC_STATE: signals.STATE, signals.TOPIC_REFERENCE: signals.REFERENCE,
        signals.TOPIC_COMMAND: signals.COMMAND, signals.TOPIC_INTERNALS: IIController.INTERNALS}

    def __init__(self, n: int, steps: int) -> None:
        self.rows = {topic: np.full((steps, len(names), n), np.nan) for topic, names in self.NAMES.items()}

    def add(self, k: int, cols: np.ndarray, state: np.ndarray, reference: np.ndarray, command: np.ndarray,
            internals: np.ndarray) -> None:
        for topic, values in ((signals.TOPIC_STATE, state), (signals.TOPIC_REFERENCE, reference),
                              (signals.TOPIC_COMMAND, command), (signals.TOPIC_INTERNALS, internals)):
            self.rows[topic][k][:, cols] = values

    def record(self, i: int, samples: int, stamps: np.ndarray, meta: dict[str, Any]) -> RunRecord:
        return RunRecord({topic: TopicTrace(self.NAMES[topic], stamps[:samples].copy(),
                                            values[:samples, :, i].copy())
                          for topic, values in self.rows.items()}, meta)


T = TypeVar('T')


def _shared(make: Callable[[Config], T], values: list[Config], key: Callable[[Config], tuple[Any, ...]]) -> list[T]:
    """``make(c)`` for each run, built once per distinct ``key(c)`` (filters cost an ``expm``)."""
    built: dict[tuple[Any, ...], T] = {}
    out = []
    for c in values:
        k = key(c)
        if k not in built:
            built[k] = make(c)
        out.append(built[k])
    return out


def _reference_key(c: Config) -> tuple[Any, ...]:
    """What a reference generator is built from: its node's parameters and the initial state it starts at."""
    return (*c.section(REFERENCE).values(), c.V0, c.h0, c.gamma0, c.theta0, c.Q0)


def _controller_key(c: Config) -> tuple[Any, ...]:
    return tuple(c.section(CONTROLLER).values())


def _reference(c: Config) -> ReferenceGenerator:
    """The direct engine's generator: started on the plant's first output."""
    return components.make_reference(c, components.make_plant(c).output())


def _ii_controller(c: Config) -> IIController:
    controller = components.make_controller(c)
    assert isinstance(controller, IIController)  # check_supported admits no other
    return controller


def _fly_group(values: list[Config], record: bool, progress: Callable[[int, int], None] | None) -> list[BatchRun]:
    plant = BatchPlant([components.make_plant(c) for c in values])
    reference = BatchReference(_shared(_reference, values, _reference_key))
    controller = BatchController(_shared(_ii_controller, values, _controller_key))
    limits = BatchLimits([ActuatorLimits.from_config(c) for c in values])
    envelope = BatchEnvelope([Envelope.from_config(c) for c in values])
    n_runs = len(values)
    steps = values[0].step_count
    online = OnlineMetrics(values, plant.period_ns)
    history = _History(n_runs, steps) if record else None
    stamps = np.array([k * plant.period_ns * 1e-9 for k in range(steps)])
    active = np.arange(n_runs)  #: original index of each column
    samples = np.zeros(n_runs, dtype=np.int64)
    diverged = np.zeros(n_runs, dtype=bool)
    results: list[BatchRun | None] = [None] * n_runs

    def finish(c: int, k: int, reason: str | None) -> None:
        i = int(active[c])
        samples[i], diverged[i] = k, reason is not None
        results[i] = BatchRun(online.result(c, k, reason is not None, reason), reason is not None)

    def drop(stopped: np.ndarray) -> None:
        nonlocal active
        keep = ~stopped
        for part in (plant, reference, controller, limits, envelope, online):
            part.take(keep)
        active = active[keep]

    with np.errstate(all='ignore'):
        for k in range(steps):
            s = plant.output()
            left = envelope.departures(s, plant.t)
            if left:
                stopped = np.zeros(len(active), dtype=bool)
                for c, reason in left.items():
                    finish(c, k, reason)
                    stopped[c] = True
                drop(stopped)
                s = s[:, ~stopped]
                if not len(active):
                    break
            aero = plant.aero(plant.x)
            sides = limits.saturation(s)
            ref = reference.step(s, aero, sides)
            online.add(k, s, ref)
            command, internals = controller.step(s, aero, ref, sides, internals=history is not None)
            if history is not None and internals is not None:
                history.add(k, active, s, ref, command, internals)
            plant.step(command[0], command[1], aero)
            if progress is not None:
                progress(k + 1, steps)
        else:
            left = envelope.departures(plant.output(), plant.t)
            for c in range(len(active)):
                finish(c, steps, left.get(c))
    out = []
    for i, run in enumerate(results):
        assert run is not None
        if history is not None:
            meta = {'engine': 'batch', 'parameters': values[i].values(), 'steps': int(samples[i]),
                    'diverged': bool(diverged[i]), 'reason': run.metrics['reason']}
            run.record = history.record(i, int(samples[i]), stamps, meta)
        out.append(run)
    return out


def _share(progress: Callable[[float], None], before: int, runs: int, total: int) -> Callable[[int, int], None]:
    """A group's ``(k, steps)`` progress as the fraction of a batch's run-steps done."""
    return lambda k, steps: progress((before + k * runs) / total)


def simulate_batch(runs: Sequence[Mapping[str, Any] | Config], record: bool = False,
                   progress: Callable[[float], None] | None = None) -> list[BatchRun]:
    """Fly every run (parameter values over defaults) and return their outcomes in input order.

    :param record: also keep every signal of every sample (a :class:`RunRecord` per run).
    :param progress: called after each control period with the fraction of the work done
        (control periods times runs, over all groups).
    :raises UnsupportedError: if the parameter table has parameters this engine does not implement,
        or a run asks for a value of one it does not (another controller).
    :raises ConfigError: a bad parameter value.
    """
    merged = [Config.of(v) for v in runs]
    check_supported(merged)

    def shared(i: int) -> tuple[Any, ...]:
        return tuple(getattr(merged[i], k) for k in SHARED)

    order = sorted(range(len(merged)), key=shared)
    out: list[BatchRun | None] = [None] * len(merged)
    groups = [list(g) for _, g in groupby(order, key=shared)]
    work = [len(idx) * merged[idx[0]].step_count for idx in groups]
    for g, idx in enumerate(groups):
        report = None if progress is None else _share(progress, sum(work[:g]), len(idx), sum(work))
        for i, run in zip(idx, _fly_group([merged[i] for i in idx], record, report)):
            out[i] = run
    return out  # type: ignore[return-value]
