"""The direct engine: the closed loop of one run in one compiled loop, no ROS.

Each control period ``k`` does exactly what the lock-step node suite does
(DESIGN.md "Stepping"): ``state(t_k) -> reference(t_k) -> command(t_k) -> plant
integrates to t_{k+1}``, calling the same compiled steps the nodes call
(:func:`hsv_ros.plant.step`, :func:`hsv_ros.reference.step` and the
controller's ``STEP``), so a lock-step SIL run reproduces it bit for bit.
:func:`fly` is that loop; the batch engine (:mod:`hsv_ros.batch`) flies many
runs through the same function.

A controller without a compiled step (:class:`hsv_ros.control.base.Controller`
with only a Python ``step``) flies the same loop interpreted
(:func:`hsv_ros.jit.interpreted`), its step called once a period.
"""
from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hsv_ros import components, envelope, navigation, plant, reference, sensors, signals
from hsv_ros.configuration import Config
from hsv_ros.control.base import CompiledController, Controller
from hsv_ros.jit import CONTROL_STEP, interpreted, jit, ready
from hsv_ros.plant import N_OUTPUT, PlantState
from hsv_ros.reference import N_REFERENCE, Reference
from hsv_ros.run_record import RunRecord, TopicTrace

#: Segments a run is flown in when its progress is reported.
PROGRESS_SEGMENTS = 100


@jit('i8(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], control_t, f8[::1], f8[::1], f8[::1], '
     'f8[::1], f8[::1], f8[:, ::1], f8[::1], f8[::1], i8, i8, f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], '
     'f8[:, ::1], f8[:, ::1], f8[::1])',
     types={'control_t': CONTROL_STEP})
def fly(plant_x: np.ndarray, plant_p: np.ndarray, faults: np.ndarray, wind: np.ndarray, ref_x: np.ndarray,
        ref_p: np.ndarray, control: Callable[..., None], ctrl_x: np.ndarray, ctrl_p: np.ndarray, limits: np.ndarray,
        sensor_p: np.ndarray, sensor_x: np.ndarray, sensor_rnd: np.ndarray, nav_x: np.ndarray, nav_p: np.ndarray,
        k0: int, k1: int, truths: np.ndarray, states: np.ndarray, refs: np.ndarray, cmds: np.ndarray,
        internals: np.ndarray, navs: np.ndarray, work: np.ndarray) -> int:
    """Fly control periods ``k0 .. k1 - 1``, writing sample ``k`` of each trace; every state advances in place.

    The envelope watches the truth (:func:`hsv_ros.plant.output`); reference and controller see the
    measurement (:func:`hsv_ros.sensors.measure`), or with the navigation filter on its estimate
    (:func:`hsv_ros.navigation.step`, fed the command of the period before; ``navs`` its trace, empty when
    it is off); the period is flown with its faults and wind
    (:func:`hsv_ros.plant.environment`). The traces are a row per signal (``truths[:, k]`` is the truth at
    ``t_k``): a signal's samples lie side by side, as the metrics read them (a record's ``values`` are
    their transposes, no copy); the steps write into vectors of ``work`` (:func:`work_size` entries).

    :return: the first ``k`` whose true state left the envelope (or whose filter diverged:
        :func:`hsv_ros.navigation.diverged`), else ``k1``.
    """
    truth, y = work[:N_OUTPUT], work[N_OUTPUT:2 * N_OUTPUT]
    ref = work[2 * N_OUTPUT:2 * N_OUTPUT + N_REFERENCE]
    cmd = work[2 * N_OUTPUT + N_REFERENCE:2 * N_OUTPUT + N_REFERENCE + 2]
    nav = work[2 * N_OUTPUT + N_REFERENCE + 2:2 * N_OUTPUT + N_REFERENCE + 2 + navigation.N_OUT]
    internal = work[2 * N_OUTPUT + N_REFERENCE + 2 + navigation.N_OUT:]
    filtered = nav_p[navigation.N_ON] != 0.0
    for k in range(k0, k1):
        plant.output(plant_x, plant_p, truth)
        for i in range(N_OUTPUT):
            truths[i, k] = truth[i]
        if envelope.departure(truth, limits) != envelope.INSIDE:
            return k
        sensors.measure(sensor_p, sensor_x, k, truth, sensor_rnd, y)
        seen = y
        if filtered:
            navigation.step(nav_x, nav_p, y, cmd, nav)
            for i in range(navigation.N_OUT):
                navs[i, k] = nav[i]
            if navigation.diverged(nav_x, nav_p):
                return k
            seen = nav[:N_OUTPUT]
        reference.step(ref_x, ref_p, seen, ref)
        control(ctrl_x, ctrl_p, seen, ref, cmd, internal)
        for i in range(N_OUTPUT):
            states[i, k] = y[i]
        for i in range(N_REFERENCE):
            refs[i, k] = ref[i]
        cmds[0, k], cmds[1, k] = cmd[0], cmd[1]
        for i in range(internal.shape[0]):
            internals[i, k] = internal[i]
        plant.environment(plant_p, faults, wind, k)
        plant.step(plant_x, plant_p, cmd[0], cmd[1])
    return k1


def work_size(internals: int) -> int:
    """Entries of :func:`fly`'s ``work``: true and measured output, reference, command, the navigation
    filter's output and ``internals``."""
    return 2 * N_OUTPUT + N_REFERENCE + 2 + navigation.N_OUT + internals


@dataclass
class PythonStep:
    """A controller's Python ``step`` in the shape of a compiled one, for the interpreted loop."""

    controller: Controller
    period_ns: int
    k: int = 0

    def __call__(self, x: np.ndarray, p: np.ndarray, y: np.ndarray, ref: np.ndarray, cmd: np.ndarray,
                 internals: np.ndarray) -> None:
        t = self.k * self.period_ns * 1e-9
        out = self.controller.step(PlantState(t, *(float(v) for v in y)), Reference(t, *(float(v) for v in ref)))
        cmd[0], cmd[1] = out.command.delta_e_cmd, out.command.beta_cmd
        internals[:] = out.internal_values()
        self.k += 1


_NOTED: set[str] = set()


def note_not_compiled(name: str, *, said: bool = False) -> None:
    """Say once per process that controller ``name`` flies interpreted.

    :param said: only remember it as said (a caller that says it in its own words: ``hsv campaign``).
    """
    if name not in _NOTED:
        _NOTED.add(name)
        if not said:
            print(f'hsv_ros: controller {name!r} has no compiled step: it flies interpreted '
                  '(one Python call a period)', file=sys.stderr)


class _Scratch(threading.local):
    """One thread's reusable trace arrays (:func:`simulate`'s ``scratch``), grown as runs need."""

    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, width: int, samples: int) -> np.ndarray:
        """This thread's C-contiguous array ``name`` of ``width`` rows and at least ``samples`` columns."""
        a = self.arrays.get(name)
        if a is None or a.shape[1] < samples or len(a) != width:
            a = self.arrays[name] = np.empty((width, max(samples, a.shape[1] if a is not None else 0)))
        return a


_SCRATCH = _Scratch()


def simulate(values: Mapping[str, Any] | Config, progress: Callable[[float], None] | None = None,
             scratch: bool = False) -> RunRecord:
    """Fly one run with the given parameter values (over defaults) or configuration.

    A run of ``N`` steps holds ``N`` samples of every topic: state, reference, command
    and internals at ``t_0 ... t_{N-1}`` (the state integrated to ``t_N`` is not a
    sample, as the plant node does not publish it). The run stops early at the first
    state outside the envelope (:mod:`hsv_ros.envelope`), which is not a sample either;
    then ``meta['diverged']`` is set and ``meta['reason']`` says where and when.

    The controller is the configured one (parameter ``controller``); the internals'
    trace has its names (:attr:`~hsv_ros.control.base.Controller.INTERNALS`).

    :param values: parameter values or a configuration (see :mod:`hsv_ros.parameters`).
    :param progress: called now and then with the simulated time.
    :param scratch: write the traces into arrays this thread keeps for the next scratch run, instead of
        new ones: the record is valid only until this thread's next scratch run (the batch engine's
        metrics-only runs: a 200 s run's 9 MB of new traces cost ~2200 page faults, ~6 us each on the
        development VM, a third of the run; docs/campaigns.md, "How fast").
    :raises ConfigError: a bad parameter value.
    """
    config = Config.of(values)
    p = components.make_plant(config)
    sensor = sensors.Sensor(config)
    nav = navigation.Navigation(config)
    first, held = nav.align(config, sensor, p.output().array())  # the sample of t_0, or the aligned estimate
    ref = components.make_reference(config, PlantState(0.0, *(float(v) for v in first)))
    controller = components.make_controller(config)
    n = config.step_count
    period_ns = config.control_period_ns
    def traces(name: str, width: int, samples: int) -> np.ndarray:
        """A row per signal, a column per sample (:func:`fly`)."""
        return _SCRATCH.get(name, width, samples) if scratch else np.empty((width, samples))

    truths = traces('truths', len(signals.STATE), n + 1)
    states = traces('states', len(signals.STATE), n)
    refs = traces('refs', len(signals.REFERENCE), n)
    cmds = traces('cmds', len(signals.COMMAND), n)
    internals = traces('internals', len(controller.INTERNALS), n)
    navs = traces('navs', len(signals.NAVIGATION), n) if nav.on else np.zeros((0, 0))
    if isinstance(controller, CompiledController):
        loop, step, ctrl_x, ctrl_p = ready(fly), ready(type(controller).STEP), controller.x, controller.p
    else:
        note_not_compiled(config.controller)
        loop, step, ctrl_x, ctrl_p = interpreted(fly), PythonStep(controller, period_ns), np.zeros(0), np.zeros(0)
    limits = envelope.Envelope.from_config(config).array()
    work = np.empty(work_size(len(controller.INTERNALS)))
    work[2 * N_OUTPUT + N_REFERENCE:2 * N_OUTPUT + N_REFERENCE + 2] = held  # the command before t_0 (the filter's)
    segments = PROGRESS_SEGMENTS if progress is not None else 1
    k = 0
    for i in range(1, segments + 1):
        end = n * i // segments
        k = loop(p.x, p.p, p.faults, p.wind, ref.x, ref.p, step, ctrl_x, ctrl_p, limits, sensor.p, sensor.x,
                 sensor.rnd, nav.x, nav.p, k, end, truths, states, refs, cmds, internals, navs, work)
        if k < end:
            break
        if progress is not None:
            progress(end * period_ns * 1e-9)
    last = np.empty(len(signals.STATE))  # the truth at t_k: the first outside, or the state integrated to t_N
    if k == n:
        plant.output(p.x, p.p, last)
    else:
        last[:] = truths[:, k]
    samples = k
    code = int(envelope.departure(last, limits))
    why = envelope.reason(code, last, k * period_ns * 1e-9)
    if why is None and k < n:
        why = navigation.reason(nav.x, nav.p, k * period_ns * 1e-9)
    t = np.arange(samples) * period_ns * 1e-9
    topics = {signals.TOPIC_STATE: TopicTrace(signals.STATE, t, states[:, :samples].T),
              signals.TOPIC_REFERENCE: TopicTrace(signals.REFERENCE, t, refs[:, :samples].T),
              signals.TOPIC_COMMAND: TopicTrace(signals.COMMAND, t, cmds[:, :samples].T),
              signals.TOPIC_INTERNALS: TopicTrace(tuple(controller.INTERNALS), t, internals[:, :samples].T)}
    if sensor.on:
        topics[signals.TOPIC_STATE_TRUE] = TopicTrace(signals.STATE, t, truths[:, :samples].T)
    if nav.on:
        topics[signals.TOPIC_NAVIGATION] = TopicTrace(signals.NAVIGATION, t, navs[:, :samples].T)
    meta = {'engine': 'direct', 'parameters': config.values(), 'steps': samples, 'diverged': why is not None,
            'reason': why}
    return RunRecord(topics, meta)

