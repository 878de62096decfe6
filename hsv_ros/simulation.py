"""The direct engine: the closed loop stepped in one Python loop, no ROS.

Each control period ``k`` does exactly what the lock-step node suite does
(DESIGN.md "Stepping"): ``state(t_k) -> reference(t_k) -> command(t_k) -> plant
integrates to t_{k+1}``, so a lock-step SIL run must reproduce it sample for sample.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from hsv_ros import components, signals
from hsv_ros.parameters import Config
from hsv_ros.run_record import RunRecord, TraceBuilder


def simulate(values: Mapping[str, Any] | Config, progress: Callable[[float], None] | None = None) -> RunRecord:
    """Fly one run with the given parameter values (over defaults) or configuration.

    A run of ``N`` steps holds ``N`` samples of every topic: state, reference, command
    and internals at ``t_0 ... t_{N-1}`` (the state integrated to ``t_N`` is not a
    sample, as the plant node does not publish it). The run stops early, with
    ``meta['diverged']`` set, when the state stops being finite.

    The controller is the configured one (parameter ``controller``); the internals'
    trace has its names (:attr:`~hsv_ros.control.base.Controller.INTERNALS`).

    :param values: parameter values or a configuration (see :mod:`hsv_ros.parameters`).
    :param progress: called now and then with the simulated time.
    :raises ConfigError: a bad parameter value.
    """
    config = Config.of(values)
    plant = components.make_plant(config)
    s0 = plant.output()
    reference = components.make_reference(config, s0.V, s0.h)
    controller = components.make_controller(config)
    traces = {signals.TOPIC_STATE: TraceBuilder(signals.STATE),
              signals.TOPIC_REFERENCE: TraceBuilder(signals.REFERENCE),
              signals.TOPIC_COMMAND: TraceBuilder(signals.COMMAND),
              signals.TOPIC_INTERNALS: TraceBuilder(controller.INTERNALS)}
    state_tr, ref_tr = traces[signals.TOPIC_STATE], traces[signals.TOPIC_REFERENCE]
    cmd_tr, int_tr = traces[signals.TOPIC_COMMAND], traces[signals.TOPIC_INTERNALS]
    n = config.step_count
    diverged = False
    every = max(1, n // 100)
    for k in range(n):
        s = plant.output()
        if not s.is_finite():
            diverged = True
            break
        state_tr.append(s.t, signals.state_values(s))
        r = reference.step(s)
        ref_tr.append(r.t, signals.reference_values(r))
        out = controller.step(s, r)
        cmd_tr.append(s.t, signals.command_values(out.command))
        int_tr.append(s.t, out.internal_values())
        plant.step(out.command.delta_e_cmd, out.command.beta_cmd)
        if progress is not None and k % every == 0:
            progress(s.t)
    else:
        diverged = not plant.output().is_finite()
    meta = {'engine': 'direct', 'parameters': config.values(), 'steps': len(cmd_tr.t), 'diverged': diverged}
    return RunRecord({topic: tb.build() for topic, tb in traces.items()}, meta)
