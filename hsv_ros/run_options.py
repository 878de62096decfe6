"""The run's own parameters: the control rate and the run's length, lock-step or free-run, what the plant
does when a command is late or a peer goes away, and the switch that flies the paper's law exactly.

These belong to no model: every engine reads the rate and the length; the stepping options are the
plant node's side of the lock-step protocol (docs/architecture.md); ``paper_literal`` turns off every
addition to the paper (:meth:`hsv_ros.configuration.Config.addition`).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from hsv_ros.parameters import COMMON, PLANT, ParamSpec, table

if TYPE_CHECKING:
    from hsv_ros.parameters import Values

#: The longest run (s): a simulated day.
MAX_DURATION = 86400.0
#: The run's parameters.
PARAMETERS = table('run', (
    ParamSpec(name='control_rate_hz', default=100.0, section=COMMON,
              description='Control rate: plant, reference and controller step at it (Hz).',
              low=1.0, high=10000.0),
    ParamSpec(name='paper_literal', default=False, section=COMMON,
              description="Fly the paper's law exactly: turns off bumpless_start, reference_governor, "
                          'saturation_aware_adaptation and normalised_adaptation whatever their values '
                          '(docs/design.md).'),
    ParamSpec(name='duration', default=200.0, section=PLANT,
              description='Simulated run length (s): at least one control period, at most a simulated day (a '
                          "direct run's traces take 0.4 kB a period).",
              positive=True, high=MAX_DURATION),
    ParamSpec(name='lockstep', default=True, section=PLANT,
              description='Lock-step (wait for each command) instead of free-run on a wall-clock timer.'),
    ParamSpec(name='real_time_factor', default=1.0, section=PLANT,
              description='Free-run speed as a multiple of real time.',
              positive=True, read_only=False),
    ParamSpec(name='command_timeout', default=5.0, section=PLANT,
              description='Lock-step: wall-clock seconds to wait for a command before the timeout policy.',
              positive=True, read_only=False),
    ParamSpec(name='timeout_policy', default='abort', section=PLANT,
              description='Lock-step, when a command times out: hold (apply the last command and go on) or abort '
                          '(end the run).',
              read_only=False, choices=('hold', 'abort')),
    ParamSpec(name='max_held_commands', default=10, section=PLANT,
              description='Lock-step with timeout_policy hold: periods in a row flown on a held command before the '
                          'run is aborted.',
              low=1, high=1000000, read_only=False),
    ParamSpec(name='peer_change_policy', default='abort', section=PLANT,
              description='When the controller or reference disappears or restarts while the plant steps: abort '
                          '(end the run) or report (log it and go on).',
              read_only=False, choices=('abort', 'report')),
    ParamSpec(name='peer_wait_timeout', default=30.0, section=PLANT,
              description='Wall-clock seconds to wait for reference and controller to match.',
              positive=True),
))


def at_least_one_period(config: Values) -> str:
    """A run flies at least one control period (its first state)."""
    if config.step_count < 1:
        return (f'duration ({config.duration:g} s) must be at least one control period '
                f'({1 / config.control_rate_hz:g} s at control_rate_hz {config.control_rate_hz:g})')
    return ''


#: The checks of a whole configuration (:data:`hsv_ros.configuration.CHECKS`).
CHECKS = (at_least_one_period,)
