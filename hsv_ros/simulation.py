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

from hsv_ros import components, envelope, plant, reference, sensors, signals
from hsv_ros.control.base import CompiledController, Controller
from hsv_ros.jit import CONTROL_STEP, interpreted, jit, ready
from hsv_ros.parameters import Config
from hsv_ros.plant import PlantState
from hsv_ros.reference import Reference
from hsv_ros.run_record import RunRecord, TopicTrace

#: Segments a run is flown in when its progress is reported.
PROGRESS_SEGMENTS = 100


@jit('i8(f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], f8[::1], control_t, f8[::1], f8[::1], f8[::1], '
     'f8[::1], f8[::1], f8[:, ::1], i8, i8, f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[:, ::1])',
     types={'control_t': CONTROL_STEP})
def fly(plant_x: np.ndarray, plant_p: np.ndarray, faults: np.ndarray, wind: np.ndarray, ref_x: np.ndarray,
        ref_p: np.ndarray, control: Callable[..., None], ctrl_x: np.ndarray, ctrl_p: np.ndarray, limits: np.ndarray,
        sensor_p: np.ndarray, sensor_x: np.ndarray, sensor_rnd: np.ndarray, k0: int, k1: int, truths: np.ndarray,
        states: np.ndarray, refs: np.ndarray, cmds: np.ndarray, internals: np.ndarray) -> int:
    """Fly control periods ``k0 .. k1 - 1``, writing row ``k`` of each trace; every state advances in place.

    The envelope watches the truth (``truths[k]``, :func:`hsv_ros.plant.output`); reference and controller
    see the measurement (``states[k]``, :func:`hsv_ros.sensors.measure`); the period is flown with its
    faults and wind (:func:`hsv_ros.plant.environment`).

    :return: the first ``k`` whose true state left the envelope, else ``k1``.
    """
    for k in range(k0, k1):
        truth = truths[k]
        plant.output(plant_x, plant_p, truth)
        if envelope.departure(truth, limits) != envelope.INSIDE:
            return k
        y = states[k]
        sensors.measure(sensor_p, sensor_x, k, truth, sensor_rnd, y)
        reference.step(ref_x, ref_p, y, refs[k])
        control(ctrl_x, ctrl_p, y, refs[k], cmds[k], internals[k])
        plant.environment(plant_p, faults, wind, k)
        plant.step(plant_x, plant_p, cmds[k, 0], cmds[k, 1])
    return k1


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

    def get(self, name: str, rows: int, width: int) -> np.ndarray:
        """A C-contiguous ``(rows, width)`` view of this thread's array ``name``."""
        a = self.arrays.get(name)
        if a is None or len(a) < rows or a.shape[1] != width:
            a = self.arrays[name] = np.empty((max(rows, len(a) if a is not None else 0), width))
        return a[:rows]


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
    ref = components.make_reference(config, PlantState(0.0, *(float(v) for v in sensor.first(p.output().array()))))
    controller = components.make_controller(config)
    n = config.step_count
    period_ns = config.control_period_ns
    def traces(name: str, rows: int, width: int) -> np.ndarray:
        return _SCRATCH.get(name, rows, width) if scratch else np.empty((rows, width))

    truths = traces('truths', n + 1, len(signals.STATE))
    states = traces('states', n + 1, len(signals.STATE))
    refs = traces('refs', n, len(signals.REFERENCE))
    cmds = traces('cmds', n, len(signals.COMMAND))
    internals = traces('internals', n, len(controller.INTERNALS))
    if isinstance(controller, CompiledController):
        loop, step, ctrl_x, ctrl_p = ready(fly), ready(type(controller).STEP), controller.x, controller.p
    else:
        note_not_compiled(config.controller)
        loop, step, ctrl_x, ctrl_p = interpreted(fly), PythonStep(controller, period_ns), np.zeros(0), np.zeros(0)
    limits = envelope.Envelope.from_config(config).array()
    segments = PROGRESS_SEGMENTS if progress is not None else 1
    k = 0
    for i in range(1, segments + 1):
        end = n * i // segments
        k = loop(p.x, p.p, p.faults, p.wind, ref.x, ref.p, step, ctrl_x, ctrl_p, limits, sensor.p, sensor.x,
                 sensor.rnd, k, end, truths, states, refs, cmds, internals)
        if k < end:
            break
        if progress is not None:
            progress(end * period_ns * 1e-9)
    if k == n:  # the state integrated to t_N is checked too
        plant.output(p.x, p.p, truths[n])
    samples = k
    code = int(envelope.departure(truths[k], limits))
    why = envelope.reason(code, truths[k], k * period_ns * 1e-9)
    t = np.arange(samples) * period_ns * 1e-9
    topics = {signals.TOPIC_STATE: TopicTrace(signals.STATE, t, states[:samples]),
              signals.TOPIC_REFERENCE: TopicTrace(signals.REFERENCE, t, refs[:samples]),
              signals.TOPIC_COMMAND: TopicTrace(signals.COMMAND, t, cmds[:samples]),
              signals.TOPIC_INTERNALS: TopicTrace(tuple(controller.INTERNALS), t, internals[:samples])}
    if sensor.on:
        topics[signals.TOPIC_STATE_TRUE] = TopicTrace(signals.STATE, t, truths[:samples])
    meta = {'engine': 'direct', 'parameters': config.values(), 'steps': samples, 'diverged': why is not None,
            'reason': why}
    return RunRecord(topics, meta)

