"""``hsv_plant_node``: the plant on topics; owns simulation time.

Publishes ``/clock`` and ``/hsv/state`` and applies ``/hsv/actuator_cmd``
(DESIGN.md "Stepping"):

- lock-step (``lockstep: true``): after its peers have matched it publishes
  ``state(t_k)``, waits for ``actuator_cmd(t_k)``, integrates to ``t_{k+1}`` and
  publishes again. A missing command is asked for again by re-publishing
  ``state(t_k)``; after ``command_timeout`` (wall clock) ``timeout_policy`` decides:
  ``hold`` the last command and go on, or ``abort`` the run.
- free-run: a steady-clock timer steps at ``real_time_factor`` times real time with
  the latest command held; late and missing commands and the command latency are
  measured (:attr:`PlantNode.free_run_stats`).

The node itself runs on the steady clock, never on sim time: it is the clock.
It logs one line at start (what it will fly) and one at the end (how the run went);
to say whether the run converged as :func:`hsv_ros.metrics.compute` would, it keeps
the states and ``/hsv/reference`` messages of the final window (decoded at the end).
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from functools import partial
from typing import Any

import numpy as np
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rclpy.timer import Timer
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from hsv_ros import components, metrics, signals
from hsv_ros.control import ActuatorCommand
from hsv_ros.outcome import Outcome
from hsv_ros.parameters import PLANT, Config, ConfigError, specs_for
from hsv_ros.plant import PlantState
from hsv_ros.ros import command_line, topics
from hsv_ros.ros.inputs import LOG_THROTTLE, InputChecks
from hsv_ros.ros.messages import JointStateCodec, clock_bytes
from hsv_ros.ros.node_params import EXIT_ABORTED, EXIT_OK, declare_parameters, non_defaults, run, user_overrides

#: Peers the plant waits for: reference and controller subscribe to the state
#: (more when a recorder or collector must see every sample), the controller
#: publishes commands.
STATE_SUBSCRIBERS = 2
COMMAND_PUBLISHERS = 1
PEER_POLL_PERIOD = 0.01  #: s, steady clock
RETRY_INTERVAL_MAX = 0.1  #: s without a command before ``state(t_k)`` is published again
WATCHDOG_PERIOD_MIN = 0.001  #: s; the command watchdog never polls faster


class PlantNode(InputChecks, Node):
    """The plant of :func:`hsv_ros.components.make_plant` stepped by messages or by a timer.

    :ivar finished: completes when the run is over (all steps, divergence or abort).
    :ivar abort_reason: why the run was aborted, else ``None``.
    :ivar diverged: the state stopped being finite (the run ends, as in the direct engine).
    :ivar rejected: commands refused as malformed or out of order.
    :ivar stale: answers to a state already integrated (a repeat after a re-sent state,
        or a late answer after a ``hold`` timeout); ignored.
    :ivar timeouts: lock-step periods in which the command timed out.
    :ivar free_run_stats: command latency and lateness of a free run, once it is over.
    """

    def __init__(self, *, state_subscribers: int = STATE_SUBSCRIBERS, outcome: str | None = None,
                 **kwargs: Any) -> None:
        """:param state_subscribers: subscriptions of ``/hsv/state`` to wait for before the first step.
        :param outcome: a file to write the run's :class:`~hsv_ros.outcome.Outcome` to when it is over.
        :param kwargs: passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
        :raises ConfigError: a bad parameter value.
        """
        super().__init__(PLANT, **user_overrides(PLANT, [s.name for s in specs_for(PLANT)], kwargs))
        self.state_subscribers = state_subscribers
        self.outcome_path = outcome
        if self.get_parameter('use_sim_time').value:
            raise ConfigError(f'{PLANT}: use_sim_time must be false: the plant publishes /clock')
        self.config = declare_parameters(self, PLANT, self._apply)
        self.plant = components.make_plant(self.config)
        self.period_ns = self.config.control_period_ns
        self.steps = self.config.step_count
        self.lockstep = self.config.lockstep
        self.k = 0  # index of the last published state
        self.finished = Future()
        self.abort_reason: str | None = None
        self.diverged = False
        self.rejected = 0
        self.stale = 0
        self.timeouts = 0
        self.free_run_stats: dict[str, float] | None = None

        s0 = self.plant.output()
        self._held = (s0.delta_e, s0.beta)  # zero-order hold before the first command: stay put
        self._last_cmd_ns = -1
        self._state_codec = JointStateCodec(topics.STATE.signals)
        self._command_codec = JointStateCodec()
        self._state_bytes = b''
        self._published_at = 0.0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._latency: list[float] = []
        self._publish_times: dict[int, float] = {}
        self._missed = 0
        self._late = 0
        self._stepping_since: float | None = None
        # What the convergence verdict needs (hsv_ros.metrics): states and references of the final
        # window, by stamp (references stay encoded until the end), and the peak |alpha| of the run.
        final_ns = (self.steps - 1) * self.period_ns
        self._window_from_ns = final_ns - round(metrics.FINAL_WINDOW * 1e9)
        self._window_states: dict[int, list[float]] = {}
        self._window_references: list[bytes] = []
        self._peak_alpha = 0.0

        self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK.name, topics.CLOCK.qos)
        self._state_pub = self.create_publisher(JointState, topics.STATE.name, topics.STATE.qos)
        self._cmd_sub = self.create_subscription(
            JointState, topics.COMMAND.name,
            self._on_command_lockstep if self.lockstep else self._on_command_free_run, topics.COMMAND.qos, raw=True)
        self.create_subscription(JointState, topics.REFERENCE.name, self._keep_reference, topics.LATEST, raw=True)
        self._timer: Timer | None = None
        self._start_wait = time.monotonic()
        self._peer_timer: Timer | None = self.create_timer(PEER_POLL_PERIOD, self._wait_for_peers, clock=self._steady)
        self.get_logger().info(self.plan())

    def plan(self) -> str:
        """One line: what this plant will fly."""
        c = self.config
        if self.lockstep:
            stepping = f'lock-step (command_timeout {c.command_timeout:g} s, then {c.timeout_policy})'
        else:
            stepping = f'free-run at {c.real_time_factor:g}x real time'
        line = (f'flying {c.uncertainty_case} for {c.duration:g} s at {c.control_rate_hz:g} Hz '
                f'({self.steps} steps), {stepping}, from V0 {c.V0:g} m/s, h0 {c.h0:g} m, '
                f'gamma0 {c.gamma0:g} rad, theta0 {c.theta0:g} rad, Q0 {c.Q0:g} rad/s')
        others = non_defaults(c, PLANT, exclude=(
            'uncertainty_case', 'duration', 'control_rate_hz', 'lockstep', 'command_timeout', 'timeout_policy',
            'real_time_factor', 'V0', 'h0', 'gamma0', 'theta0', 'Q0'))
        return line + (f'; also {others}' if others else '')

    # -- start-up ---------------------------------------------------------------

    def _peers_matched(self) -> bool:
        """Reference and controller matched, and every state subscriber the graph knows of."""
        subs = self._state_pub.get_subscription_count()
        pubs = self._cmd_sub.get_publisher_count()
        return (subs >= max(self.state_subscribers, self.count_subscribers(topics.STATE.name))
                and pubs >= max(COMMAND_PUBLISHERS, self.count_publishers(topics.COMMAND.name)))

    def _wait_for_peers(self) -> None:
        waited = time.monotonic() - self._start_wait
        if not self._peers_matched():
            if waited < self.config.peer_wait_timeout:
                return
            self.get_logger().warning(
                f'peers not matched after {waited:.1f} s (state subscribers: '
                f'{self._state_pub.get_subscription_count()}, command publishers: '
                f'{self._cmd_sub.get_publisher_count()}); starting anyway')
        if self._peer_timer is not None:
            self.destroy_timer(self._peer_timer)
        self._peer_timer = None
        self._stepping_since = time.monotonic()
        self._publish(self.plant.output())
        self._start_stepping()

    def _start_stepping(self) -> None:
        if self.finished.done():
            return
        if self.lockstep:
            period = max(WATCHDOG_PERIOD_MIN, self._retry_interval() / 2)
            self._timer = self.create_timer(period, self._watchdog, clock=self._steady)
        else:
            period = self.period_ns * 1e-9 / self.config.real_time_factor
            self._timer = self.create_timer(period, self._tick, clock=self._steady)

    def _retry_interval(self) -> float:
        """Wall-clock s after which an unanswered state is published again."""
        return min(RETRY_INTERVAL_MAX, self.config.command_timeout / 3)

    def _apply(self, config: Config, changed: dict[str, Any]) -> None:
        """Run-time parameter changes: timeouts apply at once, a new speed restarts the timer."""
        self.config = config
        if self._timer is not None and ('real_time_factor' in changed or 'command_timeout' in changed):
            self.destroy_timer(self._timer)
            self._timer = None
            self._start_stepping()

    # -- publishing and stepping ----------------------------------------------

    def _publish(self, s: PlantState) -> None:
        """Publish ``/clock`` and the state ``s`` at the current step."""
        ns = self.k * self.period_ns
        values = signals.state_values(s)
        self._peak_alpha = max(self._peak_alpha, abs(s.alpha))
        if ns >= self._window_from_ns:
            self._window_states[ns] = values
        self._state_bytes = self._state_codec.encode(ns, values)
        try:
            self._clock_pub.publish(clock_bytes(ns))
            self._state_pub.publish(self._state_bytes)
        except RCLError:
            if self.context.ok():
                raise
            return  # SIGINT/SIGTERM shut the context down under this callback: the node is stopping
        self._published_at = now = time.monotonic()
        self._next_retry = now + self._retry_interval()
        if not self.lockstep:
            self._publish_times[ns] = now

    def _advance(self, delta_e_cmd: float, beta_cmd: float) -> None:
        """Integrate one period with the command held, then publish the new state or finish."""
        self.plant.step(delta_e_cmd, beta_cmd)
        self.k += 1
        s = self.plant.output()
        if not s.is_finite():
            self.diverged = True
            self.get_logger().warning(f'state not finite at step {self.k}: run ends (diverged)')
            self._finish()
            return
        if self.k >= self.steps:  # a run of N steps publishes state(t_0) ... state(t_{N-1})
            self._finish()
            return
        self._publish(s)

    def _finish(self, abort_reason: str | None = None) -> None:
        if self.finished.done():
            return
        self.abort_reason = abort_reason
        for timer in (self._timer, self._peer_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self._timer = self._peer_timer = None
        if not self.lockstep:
            self.free_run_stats = self._stats()
            self.get_logger().info('free run: ' + ', '.join(f'{k} {v:.6g}' for k, v in self.free_run_stats.items()))
        if abort_reason:
            self.get_logger().error(f'run aborted: {abort_reason}')
        self.get_logger().info(self.outcome_line())
        if self.outcome_path is not None:
            Outcome(self.exit_code(), abort_reason, self.diverged, self.k).write(self.outcome_path)
        self.finished.set_result(abort_reason is None)

    def _keep_reference(self, data: bytes) -> None:
        if self.k * self.period_ns >= self._window_from_ns:  # the reference of a state in the window
            self._window_references.append(data)

    def _pace(self) -> str:
        """Steps so far, simulated and wall time, real-time factor."""
        wall = time.monotonic() - self._stepping_since if self._stepping_since is not None else 0.0
        simulated = self.k * self.period_ns * 1e-9
        factor = f'real-time factor {simulated / wall:.3g}' if wall > 0 else 'real-time factor n/a'
        return f'{self.k} of {self.steps} steps ({simulated:g} s simulated) in {wall:.3f} s wall, {factor}'

    def _convergence(self) -> str:
        """The verdict of :func:`hsv_ros.metrics.compute`: finished, finite, and within its bounds
        (peak |V - V_c| and |h - h_c| over the final window, peak |alpha| over the run)."""
        codec = JointStateCodec()
        e_V = e_h = 0.0
        matched = 0
        for data in self._window_references:
            try:
                ns, names, values = codec.decode(data)
                state = self._window_states[ns]
                V_c, h_c = signals.lookup(names, values, ('V_c', 'h_c'))
            except (ValueError, KeyError):  # a reference of no state of the window, or not one at all
                continue
            e_V = max(e_V, abs(state[signals.STATE.index('V')] - V_c))
            e_h = max(e_h, abs(state[signals.STATE.index('h')] - h_c))
            matched += 1
        if not matched:
            return 'convergence unknown (no reference received for the final window)'
        alpha_deg = math.degrees(self._peak_alpha)
        converged = (self.k >= self.steps and not self.diverged and not self.abort_reason
                     and e_V <= metrics.CONVERGED_V_ERROR and e_h <= metrics.CONVERGED_H_ERROR
                     and alpha_deg <= metrics.CONVERGED_ALPHA_DEG)
        return (f'{"converged" if converged else "not converged"} (final {metrics.FINAL_WINDOW:g} s: '
                f'|V - V_c| <= {e_V:.3g} m/s, |h - h_c| <= {e_h:.3g} m; |alpha| <= {alpha_deg:.3g} deg)')

    def outcome_line(self) -> str:
        """One line: how the run went (steps, wall time, real-time factor, convergence, completeness)."""
        if self.abort_reason:
            head = 'run aborted'
        elif self.diverged:
            head = 'run diverged'
        elif self.finished.done() or self.k >= self.steps:
            head = 'run over'
        else:
            head = 'run stopped early'
        if self.lockstep:
            answered = ('every state answered in time' if not self.timeouts
                        else f'incomplete: {self.timeouts} states not answered in time (command held or run aborted)')
        else:
            answered = f'{self._missed} commands missed, {self._late} late'
        return f'{head}: {self._pace()}, {self._convergence()}, {answered}'

    def interrupt(self, signum: int) -> None:
        """The run was stopped by ``signum`` before its end: say so (on the console: /rosout is gone)."""
        from rclpy.logging import get_logger

        get_logger(f'{PLANT}.console').warning(
            f'run interrupted by {signal.Signals(signum).name}, incomplete: {self._pace()}')

    def _command(self, data: bytes) -> tuple[int, ActuatorCommand] | None:
        """A checked command and its stamp, or ``None`` (not stepping, rejected, or a repeat)."""
        if self.finished.done() or self._peer_timer is not None:
            return None
        checked = self._checked(self._command_codec, data, signals.command_from, 'command')
        if checked is None:
            return None
        ns, cmd = checked
        if ns == self._last_cmd_ns:
            self.stale += 1
            return None
        if ns < self._last_cmd_ns:
            self._reject(f'command stamp {ns} ns goes back (last {self._last_cmd_ns} ns)')
            return None
        if ns > self.k * self.period_ns:
            self._reject(f'command stamp {ns} ns is ahead of the state ({self.k * self.period_ns} ns)')
            return None
        return ns, cmd

    # -- lock-step --------------------------------------------------------------

    def _on_command_lockstep(self, data: bytes) -> None:
        checked = self._command(data)
        if checked is None:
            return
        ns, cmd = checked
        if ns != self.k * self.period_ns:
            self.stale += 1
            return
        self._last_cmd_ns = ns
        self._held = (cmd.delta_e_cmd, cmd.beta_cmd)
        self._advance(*self._held)

    def _watchdog(self) -> None:
        """Wall-clock supervision of the pending command: ask again, then apply the policy."""
        now = time.monotonic()
        waited = now - self._published_at
        timeout = self.config.command_timeout
        if waited >= timeout:
            self.timeouts += 1
            t = self.k * self.period_ns * 1e-9
            if self.config.timeout_policy == 'abort':
                self._finish(f'no command for t={t:.3f} s within command_timeout={timeout:g} s')
                return
            self.get_logger().warning(f'no command for t={t:.3f} s within {timeout:g} s: holding the last one',
                                      throttle_duration_sec=LOG_THROTTLE)
            self._advance(*self._held)
        elif now >= self._next_retry:
            self._next_retry = now + self._retry_interval()
            self._state_pub.publish(self._state_bytes)

    # -- free-run ---------------------------------------------------------------

    def _on_command_free_run(self, data: bytes) -> None:
        now = time.monotonic()
        checked = self._command(data)
        if checked is None:
            return
        ns, cmd = checked
        self._last_cmd_ns = ns
        self._held = (cmd.delta_e_cmd, cmd.beta_cmd)
        sent = self._publish_times.pop(ns, None)
        if sent is not None:
            self._latency.append(now - sent)
        if ns < self.k * self.period_ns:
            self._late += 1

    def _tick(self) -> None:
        if self._last_cmd_ns != self.k * self.period_ns:
            self._missed += 1
        self._advance(*self._held)

    def _stats(self) -> dict[str, float]:
        lat = np.array(self._latency) if self._latency else np.array([math.nan])
        return {'steps': self.k, 'commands': len(self._latency), 'missed': self._missed, 'late': self._late,
                'latency_median': float(np.median(lat)), 'latency_p99': float(np.percentile(lat, 99)),
                'latency_max': float(np.max(lat))}

    # -- exit -------------------------------------------------------------------

    def exit_code(self) -> int:
        """Process exit code of the finished run: 0, or 1 when aborted."""
        return EXIT_ABORTED if self.abort_reason else EXIT_OK


def main(args: list[str] | None = None) -> int:
    """Run the plant node; exit code 0 when the run is over, 1 when aborted, 2 on a bad parameter,
    130 or 143 when SIGINT or SIGTERM stopped it before the end.

    :param args: command line with the program name (default ``sys.argv``); ``--ros-args`` pass to rclpy.
    """
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog='hsv_plant_node', description='The hsv plant: owns simulation time.')
    parser.add_argument('--state-subscribers', type=int, default=STATE_SUBSCRIBERS, metavar='N',
                        help='lock-step: wait for N subscriptions of /hsv/state before the first step '
                             f'(default {STATE_SUBSCRIBERS}: reference and controller; add one per recorder)')
    parser.add_argument('--outcome', metavar='FILE',
                        help='write how the run ended (exit code, abort reason, steps) to FILE as JSON')
    options = parser.parse_args(command_line.program_args(argv)[1:])
    return run(partial(PlantNode, state_subscribers=options.state_subscribers, outcome=options.outcome), argv,
               owns_run=True)


if __name__ == '__main__':
    raise SystemExit(main())
