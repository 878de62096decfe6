"""``hsv_plant_node``: the plant on topics; owns simulation time.

Publishes ``/clock`` and ``/hsv/state`` and applies ``/hsv/actuator_cmd``
(DESIGN.md "Stepping"):

- lock-step (``lockstep: true``): after its peers have matched it publishes
  ``state(t_k)``, waits for ``actuator_cmd(t_k)``, integrates to ``t_{k+1}`` and
  publishes again. A missing command is asked for again by re-publishing
  ``state(t_k)``; after ``command_timeout`` (wall clock) ``timeout_policy`` decides:
  ``hold`` the last command and go on (at most ``max_held_commands`` in a row), or
  ``abort`` the run.
- free-run: a steady-clock timer steps at ``real_time_factor`` times real time with
  the latest command held; late and missing commands and the command latency are
  measured (:attr:`PlantNode.free_run_stats`).

The node itself runs on the steady clock, never on sim time: it is the clock.

It starts stepping once the peers it needs are there by node name (reference and
controller, and whoever else ``--wait-for`` names) and matched; a recorder it waits
for must also have said (on :data:`~hsv_ros.ros.topics.READY`) that it matched the
suite's publishers, those the plant sees, on every topic it records, else the run
ends before its first step (exit 1) after ``peer_wait_timeout``; at the end of a lock-step
run it waits (up to :data:`HELD_WAIT`) for the recorder's word that it holds every stamp
before it exits, so that what the recorder lacks can still be sent again. Commands are checked
(:mod:`hsv_ros.ros.inputs`): a second, different command for the stamp it integrated
stops the run (exit 1, naming the publishers). A controller or reference whose
publishers disappear or change while it steps (killed, restarted) is reported and,
with ``peer_change_policy: abort`` (the default), ends the run.
Its run-time parameters (timeouts, real-time factor, policies) act at once, from the state
it is on; every parameter change of a suite node it hears of on ``/hsv/parameter_changes``
(:mod:`hsv_ros.ros.parameter_changes`) is in its outcome line.
Once a second it reports on ``/diagnostics`` (:mod:`hsv_ros.ros.diagnostics`): steps per
second, refused commands by reason, peers, foreign publishers and, in a free run, command
latency and missed commands: WARN below 90 % of the target step rate, for a missed command
in the period or a latency p99 over one control period; ERROR when more than half the
period's commands were missed, or when the run was aborted or diverged.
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
from collections import deque
from functools import partial
from typing import Any

from rcl_interfaces.msg import ParameterEvent
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.timer import Timer
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hsv_ros import components, environment, metrics, navigation, sensors, signals
from hsv_ros.configuration import Config, specs_for
from hsv_ros.control import ActuatorCommand
from hsv_ros.envelope import Envelope
from hsv_ros.histogram import LogHistogram
from hsv_ros.outcome import Outcome
from hsv_ros.parameters import CONTROLLER, NAVIGATION, PLANT, RECORDER, REFERENCE, ConfigError
from hsv_ros.plant import PlantState
from hsv_ros.ros import auth, command_line, graph, parameter_changes, topics, wire
from hsv_ros.ros.diagnostics import ERROR_MISSED, WARN_RATE, Diagnostics, Health
from hsv_ros.ros.inputs import (
    LOG_THROTTLE,
    MALFORMED,
    MAX_MESSAGE_BYTES,
    OFF_GRID,
    STAMP_AHEAD,
    STAMP_BACK,
    TOO_BIG,
    InputChecks,
)
from hsv_ros.ros.messages import JointStateCodec, clock_bytes
from hsv_ros.ros.node_params import declare_parameters, non_defaults, run, user_overrides
from hsv_ros.ros.parameter_changes import Change, ParameterChanges
from hsv_ros.ros.spin import quiet_after_shutdown

#: Peers the plant waits for by name: reference and controller subscribe to the state
#: (more when a recorder or collector must see every sample), the controller
#: publishes commands.
PEERS = (REFERENCE, CONTROLLER)
#: The endpoints each peer must have before the first step (``sub``scriptions, ``pub``lishers);
#: any other peer (a run's collector) must subscribe to ``/hsv/state``.
NEEDS = {
    REFERENCE: ((signals.TOPIC_STATE, 'sub'), (signals.TOPIC_REFERENCE, 'pub')),
    # What any controller must have (docs/interface.md): a controller of another make need not use the reference
    # nor publish internals (topics.OPTIONAL); the suite's makes all its endpoints at once.
    CONTROLLER: ((signals.TOPIC_STATE, 'sub'), (signals.TOPIC_COMMAND, 'pub')),
    RECORDER: ((signals.TOPIC_STATE, 'sub'), (topics.READY.name, 'pub')),
}
#: With the navigation filter on (``navigation`` not ``none``): the navigation node answers the state, and
#: reference and controller read its estimate (docs/interface.md, "Lock-step").
NAVIGATED = {
    NAVIGATION: ((signals.TOPIC_STATE, 'sub'), (signals.TOPIC_COMMAND, 'sub'), (signals.TOPIC_NAVIGATION, 'pub')),
    REFERENCE: ((signals.TOPIC_NAVIGATION, 'sub'), (signals.TOPIC_REFERENCE, 'pub')),
    CONTROLLER: ((signals.TOPIC_NAVIGATION, 'sub'), (signals.TOPIC_COMMAND, 'pub')),
}
STATE_SUBSCRIBERS = 2
#: With the navigation filter on, only the navigation node subscribes to the state among the peers.
STATE_SUBSCRIBERS_NAVIGATED = 1
PEER_POLL_PERIOD = 0.01  #: s, steady clock
RETRY_INTERVAL_MAX = 0.1  #: s without a command before ``state(t_k)`` is published again
WATCHDOG_PERIOD_MIN = 0.001  #: s; the command watchdog never polls faster
PUBLISH_TIMES_KEPT = 1000  #: free run: states whose command may still come (10 s at 100 Hz)
#: s the plant waits at the end of a lock-step run for the recorder's word that it holds every stamp: three
#: of Fast DDS's heartbeat periods (3 s), after each of which a reader asks again for what it lacks.
HELD_WAIT = 10.0
CHANGES_KEPT = parameter_changes.SHOWN  #: parameter changes kept for the outcome line (the rest are counted)


class PlantNode(InputChecks, Node):
    """The plant of :func:`hsv_ros.components.make_plant` stepped by messages or by a timer.

    :ivar finished: completes when the run is over (all steps, divergence or abort).
    :ivar abort_reason: why the run was aborted, else ``None``.
    :ivar diverged: the state left the envelope (:mod:`hsv_ros.envelope`); the run ends, as in
        the direct engine, with the reason in :attr:`abort_reason` and exit code 1.
    :ivar rejected: commands refused as too big, malformed or out of order.
    :ivar peer_changes: lines saying which peer's publishers changed while stepping, and when.
    :ivar stale: answers to a state already integrated (a repeat after a re-sent state,
        or a late answer after a ``hold`` timeout); ignored.
    :ivar timeouts: lock-step periods in which the command timed out.
    :ivar free_run_stats: command latency and lateness of a free run, once it is over.
    """

    def __init__(self, *, state_subscribers: int | None = None, peers: tuple[str, ...] = PEERS,
                 outcome: str | None = None, **kwargs: Any) -> None:
        """:param state_subscribers: subscriptions of ``/hsv/state`` to wait for before the first step (default:
            the peers', :data:`STATE_SUBSCRIBERS`, or :data:`STATE_SUBSCRIBERS_NAVIGATED` with navigation on).
        :param peers: nodes that must subscribe to ``/hsv/state`` (by name) before the first step;
            with :data:`~hsv_ros.parameters.CONTROLLER` among them, the command publisher must be that node;
            with :data:`~hsv_ros.parameters.RECORDER`, it must have said it matched (:meth:`_recorder_unmatched`).
        :param outcome: a file to write the run's :class:`~hsv_ros.outcome.Outcome` to when it is over.
        :param kwargs: passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
        :raises ConfigError: a bad parameter value.
        """
        super().__init__(PLANT, **user_overrides(PLANT, [s.name for s in specs_for(PLANT)], kwargs))
        self.peers = tuple(peers)
        self.outcome_path = outcome
        if self.get_parameter('use_sim_time').value:
            raise ConfigError(f'{PLANT}: use_sim_time must be false: the plant publishes /clock')
        # The plant's run-time parameters act at once, from the state it is on.
        self.changes = ParameterChanges(self, now=lambda: self.k * self.period_ns)
        self.config = declare_parameters(self, PLANT, self._apply, self.changes)
        navigated = navigation.is_on(self.config)  # the navigation node answers the state, reference and
        if navigated and NAVIGATION not in self.peers:  # controller its estimate
            self.peers = (*self.peers, NAVIGATION)
        self._needs = {**NEEDS, **NAVIGATED} if navigated else NEEDS
        self.state_subscribers = state_subscribers if state_subscribers is not None else \
            STATE_SUBSCRIBERS_NAVIGATED if navigated else STATE_SUBSCRIBERS
        peer_topics = _PEER_TOPICS if navigated else _PEER_TOPICS[:2]
        self.plant = components.make_plant(self.config)
        self.sensor = sensors.Sensor(self.config)
        #: Faults set at run time, each ``name:=value ... (onset)`` as published on /hsv/faults.
        self.fault_events: list[str] = []
        self.envelope = Envelope.from_config(self.config)
        self.period_ns = self.config.control_period_ns
        self.steps = self.config.step_count
        self.lockstep = self.config.lockstep
        self.k = 0  # index of the last published state
        self._init_checks((*peer_topics, signals.TOPIC_STATE, signals.TOPIC_CLOCK),
                          self._peer_changed)
        self.diverged = False
        self.peer_changes: list[str] = []
        self.stale = 0
        self.timeouts = 0
        self.free_run_stats: dict[str, float] | None = None

        s0 = self.plant.output()
        self._held = (s0.delta_e, s0.beta)  # zero-order hold before the first command: stay put
        self._held_in_row = 0  # consecutive periods flown on a held command after a timeout
        self._last_cmd_ns = -1
        self._last_cmd: ActuatorCommand | None = None
        self._state_codec = self._codec(topics.STATE.name, topics.STATE.signals)
        self._truth_codec = self._codec(topics.STATE_TRUE.name, topics.STATE_TRUE.signals)
        self._command_codec = JointStateCodec()
        self._state_bytes = b''
        self._refusal: str | None = None  # why the last command refused for the state on was, if any
        self._published_at = 0.0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._latency = LogHistogram()  # constant memory however long the run
        self._publish_times: deque[tuple[int, float]] = deque(maxlen=PUBLISH_TIMES_KEPT)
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
        self._truth_pub = (self.create_publisher(JointState, topics.STATE_TRUE.name, topics.STATE_TRUE.qos)
                           if self.sensor.on else None)
        self._faults_pub = self.create_publisher(String, topics.FAULTS.name, topics.FAULTS.qos)
        self._cmd_sub = self.create_subscription(
            JointState, topics.COMMAND.name,
            self._on_command_lockstep if self.lockstep else self._on_command_free_run, topics.COMMAND.qos, raw=True)
        self.create_subscription(JointState, topics.REFERENCE.name, self._keep_reference, topics.LATEST, raw=True)
        self.parameter_changes: list[Change] = []  # the first ones heard (its own included), for the outcome
        self.parameter_change_count = 0
        self.create_subscription(ParameterEvent, topics.PARAMETER_CHANGES.name, self._heard_change,
                                 topics.PARAMETER_CHANGES.qos, raw=True)
        self._recorder_matches: dict[str, set[str]] | None = None  # what the recorder said it matched
        self._recorder_held: int | None = None  # the steps the recorder said it holds every stamp of
        if RECORDER in self.peers:
            self.create_subscription(String, topics.READY.name, self._on_recorder_ready, topics.READY_READER, raw=True)
        self._timer: Timer | None = None
        self._start_wait = time.monotonic()
        self._peer_timer: Timer | None = self.create_timer(
            PEER_POLL_PERIOD, quiet_after_shutdown(self.context, self._wait_for_peers), clock=self._steady)
        self._diagnostics = Diagnostics(self, peer_topics, self._health, 'steps')
        self._missed_reported = self._k_reported = 0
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

    def _missing_peers(self) -> list[str]:
        """What the first step still waits for: each peer's endpoints by node name, and every endpoint matched.

        The graph names the nodes behind the endpoints of each topic (:data:`NEEDS`: the
        reference and controller with all their inputs and outputs, any other peer as a
        subscriber of ``/hsv/state``); the plant's own match counts say whether every
        subscriber and publisher of its topics has matched it (an extra subscriber does
        not stand in for a missing one).
        """
        infos = {(topic, kind): (self.get_subscriptions_info_by_topic if kind == 'sub'
                                 else self.get_publishers_info_by_topic)(topic)
                 for peer in self.peers for topic, kind in self._needs.get(peer, ((signals.TOPIC_STATE, 'sub'),))}
        missing = [f'{peer} {"subscribing to" if kind == "sub" else "publishing"} {topic}'
                   for peer in self.peers for topic, kind in self._needs.get(peer, ((signals.TOPIC_STATE, 'sub'),))
                   if peer not in {i.node_name for i in infos[topic, kind]}]
        for what, have, want in (
                (f'{signals.TOPIC_STATE} subscriptions', self._state_pub.get_subscription_count(),
                 max(self.state_subscribers, self.count_subscribers(signals.TOPIC_STATE))),
                (f'{signals.TOPIC_CLOCK} subscriptions', self._clock_pub.get_subscription_count(),
                 self.count_subscribers(signals.TOPIC_CLOCK)),
                (f'{signals.TOPIC_COMMAND} publishers', self._cmd_sub.get_publisher_count(),
                 max(1, self.count_publishers(signals.TOPIC_COMMAND)))):
            if have < want:
                missing.append(f'{what} matched: {have} of {want}')
        return missing

    def _on_recorder_ready(self, data: bytes) -> None:
        msg = self._read(String, data, topics.READY.name, 'word')
        if msg is None:
            return
        text = auth.strip_code(msg.data)
        if self.auth is not None:
            text, reason = self.auth.open_text(topics.READY.name, msg.data)
            if reason is not None:
                self._drop(topics.READY.name, 'word', reason)
                return
        try:
            self._recorder_matches, self._recorder_held = graph.announced(text)
        except ValueError as exc:
            self._warnings.warning(topics.READY.name, f'bad {topics.READY.name}: {exc}; ignored')

    def _recorder_unmatched(self) -> list[str]:
        """The topics on which the recorder has not said it matched every publisher of the suite the plant sees."""
        said = self._recorder_matches
        if said is None:
            return [f'{RECORDER} saying on {topics.READY.name} that it matched the suite publishers']
        unmatched = [f'{RECORDER} matched to {graph.EXPECTED_PUBLISHER[topic]} on {topic}'
                     for topic, gids in said.items()
                     if not {p.gid for p in graph.publishers(self, topic) if graph.is_expected(topic, p)} <= gids]
        if self._truth_pub is not None and topics.STATE_TRUE.name not in said:  # the truth the run is judged on
            unmatched.append(f'{RECORDER} matched to {PLANT} on {topics.STATE_TRUE.name}')
        # An optional topic (the controller's internals) that its peer publishes and the recorder records: the
        # recorder leaves it out of its word until it has matched it, or until it sees it published at all.
        unmatched += [f'{RECORDER} matched to {graph.EXPECTED_PUBLISHER[topic]} on {topic}'
                      for topic in sorted(topics.OPTIONAL - {topics.STATE_TRUE.name} - set(said))
                      if graph.has_expected(self, topic)
                      and RECORDER in {i.node_name for i in self.get_subscriptions_info_by_topic(topic)}]
        return unmatched

    def _wait_for_peers(self) -> None:
        waited = time.monotonic() - self._start_wait
        missing = self._missing_peers()
        unrecorded = self._recorder_unmatched() if RECORDER in self.peers else []
        if missing or unrecorded:
            if waited < self.config.peer_wait_timeout:
                return
            if unrecorded:
                self._finish(f'{RECORDER} not ready after {waited:.1f} s, the recording would lack the first '
                             f'samples (waiting for {"; ".join(unrecorded + missing)})')
                return
            self.get_logger().warning(f'peers not matched after {waited:.1f} s ({"; ".join(missing)}); starting anyway')
        if self._peer_timer is not None:
            self.destroy_timer(self._peer_timer)
        self._peer_timer = None
        self._stepping_since = time.monotonic()
        if self._inside(self.plant.output()):
            self._publish(self.plant.output())
            self._start_stepping()

    def _start_stepping(self) -> None:
        if self.over:
            return
        if self.lockstep:
            period = max(WATCHDOG_PERIOD_MIN, self._retry_interval() / 2)
            self._timer = self.create_timer(period, quiet_after_shutdown(self.context, self._watchdog),
                                            clock=self._steady)
        else:
            period = self.period_ns * 1e-9 / self.config.real_time_factor
            self._timer = self.create_timer(period, quiet_after_shutdown(self.context, self._tick),
                                            clock=self._steady)

    def _retry_interval(self) -> float:
        """Wall-clock s after which an unanswered state is published again."""
        return min(RETRY_INTERVAL_MAX, self.config.command_timeout / 3)

    def _apply(self, config: Config, changed: dict[str, Any]) -> None:
        """Run-time parameter changes: timeouts apply at once, a new speed restarts the timer, a fault acts
        from the next period flown (:meth:`_inject`)."""
        self.config = config
        if any(name in environment.FAULT_PARAMETERS for name in changed):
            self._inject(config, changed)
        if self._timer is not None and ('real_time_factor' in changed or 'command_timeout' in changed):
            self.destroy_timer(self._timer)
            self._timer = None
            self._start_stepping()

    def _inject(self, config: Config, changed: dict[str, Any]) -> None:
        """Schedule each fault whose size or onset changed from its onset, but not before the next period
        flown (``t_k`` to ``t_{k+1}`` while the plant waits for the command of ``t_k``): logged and published
        on /hsv/faults as the parameter values a re-flight needs (:func:`hsv_ros.environment.from_events`)."""
        k = self.plant.k
        rate = config.control_rate_hz
        for size, onset, at in environment.FAULTS:
            if size not in changed and onset not in changed:
                continue
            onset_k = max(environment.onset_period(getattr(config, onset), rate), k)
            self.plant.faults[at] = environment.schedule(config)[at]
            self.plant.faults[at + 1] = onset_k
            line = environment.event(size, getattr(config, size), onset, onset_k * self.period_ns)
            self.fault_events.append(line)
            self.get_logger().warning(f'fault injected: {line}')
            self._faults_pub.publish(String(data=line if self.auth is None
                                             else self.auth.sign_text(topics.FAULTS.name, line)))

    # -- publishing and stepping ----------------------------------------------

    def _publish(self, s: PlantState) -> None:
        """Publish ``/clock`` and the state ``s`` (the truth) at the current step as the sensor model sees it
        (:mod:`hsv_ros.sensors`), and the truth on ``/hsv/state_true`` when the model is on."""
        ns = self.k * self.period_ns
        values = signals.state_values(s)
        self._peak_alpha = max(self._peak_alpha, abs(s.alpha))
        if ns >= self._window_from_ns:
            self._window_states[ns] = values
        truth_bytes = b''
        if self._truth_pub is not None:
            truth_bytes = self._truth_codec.encode(ns, values)
            values = [float(v) for v in self.sensor.measure(self.k, s.array())]
        self._state_bytes = self._state_codec.encode(ns, values)
        try:
            self._clock_pub.publish(clock_bytes(ns))
            if self._truth_pub is not None:
                self._truth_pub.publish(truth_bytes)
            self._state_pub.publish(self._state_bytes)
        except RCLError:
            if self.context.ok():
                raise
            return  # SIGINT/SIGTERM shut the context down under this callback: the node is stopping
        self._published_at = now = time.monotonic()
        self._refusal = None
        self._next_retry = now + self._retry_interval()
        if not self.lockstep:
            self._publish_times.append((ns, now))

    def _advance(self, delta_e_cmd: float, beta_cmd: float) -> None:
        """Integrate one period with the command held, then publish the new state or finish."""
        self.plant.step(delta_e_cmd, beta_cmd)
        self.k += 1
        s = self.plant.output()
        if not self._inside(s):
            return
        if self.k >= self.steps:  # a run of N steps publishes state(t_0) ... state(t_{N-1})
            self._finish()
            return
        self._publish(s)

    def _inside(self, s: PlantState) -> bool:
        """``s`` is inside the envelope; if not, the run ends (diverged) with the reason."""
        reason = self.envelope.departure(s)
        if reason is None:
            return True
        self.diverged = True
        self._finish(reason)
        return False

    def _abort(self, reason: str) -> None:
        self._finish(reason)

    def _peer_changed(self, topic: str, gone: set[str], new: set[str]) -> None:
        """The expected publishers of a watched topic changed: a peer died or restarted."""
        if self._peer_timer is not None or self.over or topic not in _PEER_TOPICS:
            return
        what = 'restarted' if new else 'gone'
        line = (f'{graph.EXPECTED_PUBLISHER[topic]} {what} at t={self.k * self.period_ns * 1e-9:.3f} s '
                f'({topic} publishers: {len(gone)} gone, {len(new)} new)')
        if self.auth is not None and not gone:
            # Another node under the peer's name, beside the peer: without the run's key its samples are
            # dropped (a restarted peer's old publishers go).
            self.get_logger().warning(f'{graph.EXPECTED_PUBLISHER[topic]} has a new {topic} publisher beside its own '
                                      f'at t={self.k * self.period_ns * 1e-9:.3f} s; only samples with the run\'s '
                                      'code count')
            return
        self.peer_changes.append(line)
        if self.config.peer_change_policy == 'abort':
            self._finish(line)
        else:
            self.get_logger().warning(line)

    def _finish(self, abort_reason: str | None = None) -> None:
        """The run is over: stop stepping, say how it went, write the outcome; then finish (the process may end),
        at once, or at the end of a lock-step run with a recorder once it said it holds every stamp
        (:meth:`_wait_for_held`)."""
        if self.over:
            return
        self.over = True
        self.abort_reason = abort_reason
        for timer in (self._timer, self._peer_timer):
            if timer is not None:
                self.destroy_timer(timer)
        self._timer = self._peer_timer = None
        if not self.lockstep:
            self.free_run_stats = self._stats()
            self.get_logger().info('free run: ' + ', '.join(f'{k} {v:.6g}' for k, v in self.free_run_stats.items()))
        if abort_reason:
            self.get_logger().error(f'run {"ended" if self.diverged else "aborted"}: {abort_reason}')
        self.get_logger().info(self.outcome_line())
        if self.outcome_path is not None:
            Outcome(self.exit_code(), abort_reason, self.diverged, self.k,
                    parameter_changes.summary(self.parameter_changes, self.parameter_change_count)
                    ).write(self.outcome_path)
        if abort_reason is None and self.lockstep and RECORDER in self.peers and self.k >= self.steps:
            self._held_since = time.monotonic()
            self._held_timer = self.create_timer(
                PEER_POLL_PERIOD, quiet_after_shutdown(self.context, self._wait_for_held), clock=self._steady)
            return
        self.finished.set_result(abort_reason is None)

    def _wait_for_held(self) -> None:
        """Finish once the recorder said it holds every stamp of the run (``held``, :func:`graph.announcement`),
        or :data:`HELD_WAIT` s after the run's end without that word (then the recording says what it lacks).

        Meanwhile the plant's writers, and the reference's and controller's (stopped only after the plant), are
        there to send again what the recorder's middleware dropped: under a flood of strangers' messages it
        drops some of the suite's, and a writer that exits first never sends them again (bench/flood.py)."""
        waited = time.monotonic() - self._held_since
        if self._recorder_held != self.steps and waited < HELD_WAIT:
            return
        if self._recorder_held != self.steps:
            self.get_logger().warning(f'{RECORDER} did not say within {HELD_WAIT:g} s of the run\'s end that it '
                                      f'holds every stamp of it; ending without its word')
        self.destroy_timer(self._held_timer)
        self.finished.set_result(True)

    def _read(self, cls: Any, data: bytes, topic: str, what: str) -> Any:
        """The message of ``data`` (an event topic's), or ``None`` once refused: too big or not one (:mod:`wire`)."""
        if len(data) > MAX_MESSAGE_BYTES:
            self._reject(f'bad {what} on {topic}: {len(data)} bytes, more than a suite message has', TOO_BIG)
            return None
        try:
            return wire.read(cls, data)
        except ValueError as exc:
            self._reject(f'bad {what} on {topic}: {exc}')
            self._suspect(topic, what, MALFORMED)
            return None

    def _heard_change(self, data: bytes) -> None:
        """A suite node's parameter change (:mod:`hsv_ros.ros.parameter_changes`): say it in the outcome (in an
        authenticated run only one with the run's code)."""
        msg = self._read(ParameterEvent, data, topics.PARAMETER_CHANGES.name, 'parameter change')
        if msg is None:
            return
        try:
            reason = None if self.auth is None else parameter_changes.check(
                msg, self.auth.signer(topics.PARAMETER_CHANGES.name))
            change = parameter_changes.from_message(msg)
        except ValueError as exc:  # a parameter type rclpy does not know
            self._reject(f'bad parameter change on {topics.PARAMETER_CHANGES.name}: {exc}')
            return
        if reason is not None:
            self._drop(topics.PARAMETER_CHANGES.name, 'parameter change', reason)
            return
        self.parameter_change_count += 1
        if len(self.parameter_changes) < CHANGES_KEPT:
            self.parameter_changes.append(change)

    def _keep_reference(self, data: bytes) -> None:
        if self.k * self.period_ns >= self._window_from_ns and (  # the reference of a state in the window
                self.auth is None or self.auth.check(signals.TOPIC_REFERENCE, data) is None):
            self._window_references.append(data)

    def _pace(self) -> str:
        """Steps so far, simulated and wall time, real-time factor."""
        wall = time.monotonic() - self._stepping_since if self._stepping_since is not None else 0.0
        simulated = self.k * self.period_ns * 1e-9
        factor = f'real-time factor {simulated / wall:.3g}' if wall > 0 else 'real-time factor n/a'
        return f'{self.k} of {self.steps} steps ({simulated:g} s simulated) in {wall:.3f} s wall, {factor}'

    def _convergence(self) -> str:
        """The tracking verdict of :func:`hsv_ros.metrics.compute` (``tracking_converged``; its
        ``converged`` also needs the targets, which the plant does not know): finished, finite, within its bounds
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
        if self.diverged:  # left the envelope (the reason is in abort_reason)
            head = 'run diverged'
        elif self.abort_reason:
            head = 'run aborted'
        elif self.over or self.k >= self.steps:
            head = 'run over'
        else:
            head = 'run stopped early'
        if self.lockstep:
            answered = ('every state answered in time' if not self.timeouts
                        else f'incomplete: {self.timeouts} states not answered in time (command held or run aborted)')
        else:
            answered = f'{self._missed} commands missed, {self._late} late'
        changed = parameter_changes.summary(self.parameter_changes, self.parameter_change_count)
        return f'{head}: {self._pace()}, {self._convergence()}, {answered}' + (f', {changed}' if changed else '')

    def interrupt(self, signum: int) -> None:
        """The run was stopped by ``signum`` before its end: say so (on the console: /rosout is gone)."""
        from rclpy.logging import get_logger

        get_logger(f'{PLANT}.console').warning(
            f'run interrupted by {signal.Signals(signum).name}, incomplete: {self._pace()}')

    def _command(self, data: bytes) -> tuple[int, ActuatorCommand] | None:
        """A checked command and its stamp, or ``None`` (not stepping, rejected, a repeat or a conflict)."""
        if self.over or self._peer_timer is not None:
            return None
        checked = self._checked(self._command_codec, data, signals.command_from, 'command', signals.TOPIC_COMMAND)
        if checked is None:
            return None
        ns, cmd = checked
        if ns % self.period_ns:
            self._reject(f'command stamp {ns} ns is off the {self.period_ns} ns grid of the run', OFF_GRID)
            return None
        if ns == self._last_cmd_ns:
            if cmd == self._last_cmd:
                self.stale += 1
            else:
                self._conflict(signals.TOPIC_COMMAND, ns)
            return None
        if ns < self._last_cmd_ns:
            self._reject(f'command stamp {ns} ns goes back (last {self._last_cmd_ns} ns)', STAMP_BACK)
            return None
        if ns > self.k * self.period_ns:
            self._reject(f'command stamp {ns} ns is ahead of the state ({self.k * self.period_ns} ns)', STAMP_AHEAD)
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
        self._last_cmd_ns, self._last_cmd = ns, cmd
        self._held = (cmd.delta_e_cmd, cmd.beta_cmd)
        self._held_in_row = 0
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
                self._finish(f'no command for t={t:.3f} s within command_timeout={timeout:g} s{self._why_none()}')
                return
            self._held_in_row += 1
            if self._held_in_row > self.config.max_held_commands:
                self._finish(f'no command for {self._held_in_row} periods in a row (t={t:.3f} s), more than '
                             f'max_held_commands={self.config.max_held_commands}: the controller is gone')
                return
            self.get_logger().warning(f'no command for t={t:.3f} s within {timeout:g} s: holding the last one',
                                      throttle_duration_sec=LOG_THROTTLE)
            self._advance(*self._held)
        elif now >= self._next_retry:
            self._next_retry = now + self._retry_interval()
            self._state_pub.publish(self._state_bytes)

    def _why_none(self) -> str:
        """What the plant knows of a missing command: the last one it refused for this state, and who publishes
        commands (a node of another make breaking the contract is named, docs/interface.md)."""
        refused = f'; refused: {self._refusal}' if self._refusal else ''
        return f'{refused}; {signals.TOPIC_COMMAND} publishers: {graph.describe(self, signals.TOPIC_COMMAND)}'

    def _reject(self, why: str, reason: str = MALFORMED) -> None:
        self._refusal = why  # a refused command: said if the state then goes unanswered
        super()._reject(why, reason)

    def _drop(self, topic: str, what: str, reason: str) -> None:
        if topic == signals.TOPIC_COMMAND:
            self._refusal = f'a {what} {reason} (without the run\'s code: does the controller sign? docs/interface.md)'
        super()._drop(topic, what, reason)

    # -- free-run ---------------------------------------------------------------

    def _on_command_free_run(self, data: bytes) -> None:
        now = time.monotonic()
        checked = self._command(data)
        if checked is None:
            return
        ns, cmd = checked
        self._last_cmd_ns, self._last_cmd = ns, cmd
        self._held = (cmd.delta_e_cmd, cmd.beta_cmd)
        times = self._publish_times  # commands come in stamp order: older stamps will get none
        while times and times[0][0] < ns:
            times.popleft()
        if times and times[0][0] == ns:
            self._latency.add(now - times.popleft()[1])
        if ns < self.k * self.period_ns:
            self._late += 1

    def _tick(self) -> None:
        if self._last_cmd_ns != self.k * self.period_ns:
            self._missed += 1
        self._advance(*self._held)

    def _health(self, dt: float) -> Health:
        """What ``/diagnostics`` says of the plant (thresholds: :mod:`hsv_ros.ros.diagnostics`)."""
        health = Health(self.k, {'mode': 'lock-step' if self.lockstep else 'free-run', 'steps': self.k,
                                 'timeouts': self.timeouts, 'stale': self.stale})
        stepping = self._timer is not None and not self.over
        if self._peer_timer is not None:
            health.values['waiting for'] = '; '.join(self._missing_peers()) or 'nothing'
        if self.lockstep:
            return health
        lat = self._latency
        period = self.period_ns * 1e-9
        health.values.update({'latency_median_s': f'{lat.quantile(0.5):.6f}',
                              'latency_p99_s': f'{lat.quantile(0.99):.6f}',
                              'latency_max_s': f'{lat.max:.6f}', 'missed': self._missed, 'late': self._late})
        missed, self._missed_reported = self._missed - self._missed_reported, self._missed
        steps_done, self._k_reported = self.k - self._k_reported, self.k
        since = time.monotonic() - self._stepping_since if self._stepping_since is not None else 0.0
        if not stepping or since < dt:  # not stepping the whole period
            return health
        target = self.config.control_rate_hz * self.config.real_time_factor
        steps = max(1.0, dt * target)
        if missed > ERROR_MISSED * steps:
            health.errors.append(f'{missed} commands missed in {dt:.1f} s')
        elif missed:
            health.warnings.append(f'{missed} commands missed in {dt:.1f} s')
        rate = steps_done / dt
        if rate < WARN_RATE * target:
            health.warnings.append(f'{rate:.0f} steps/s, target {target:.0f}')
        if lat.count and lat.quantile(0.99) > period:
            health.warnings.append(f'command latency p99 {lat.quantile(0.99) * 1e3:.1f} ms over the period')
        return health

    def _stats(self) -> dict[str, float]:
        lat = self._latency
        return {'steps': self.k, 'commands': lat.count, 'missed': self._missed, 'late': self._late,
                'latency_median': lat.quantile(0.5), 'latency_p99': lat.quantile(0.99), 'latency_max': lat.max}


#: Topics whose publishers tell that a peer is there: the controller's commands, the reference's references,
#: the navigation node's estimates.
_PEER_TOPICS = (signals.TOPIC_COMMAND, signals.TOPIC_REFERENCE, signals.TOPIC_NAVIGATION)


def main(args: list[str] | None = None) -> int:
    """Run the plant node; exit code 0 when the run is over, 1 when aborted or out of the envelope,
    2 on a bad parameter, 130 or 143 when SIGINT or SIGTERM stopped it before the end.

    :param args: command line with the program name (default ``sys.argv``); ``--ros-args`` pass to rclpy.
    """
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog='hsv_plant_node', description='The hsv plant: owns simulation time.')
    parser.add_argument('--state-subscribers', type=int, metavar='N',
                        help='wait for N subscriptions of /hsv/state before the first step '
                             f'(default {STATE_SUBSCRIBERS}: reference and controller, or '
                             f'{STATE_SUBSCRIBERS_NAVIGATED} with navigation on: the navigation node; add one per '
                             'recorder)')
    parser.add_argument('--wait-for', action='append', default=[], metavar='NODE',
                        help=f'also wait for node NODE (e.g. {RECORDER}) to subscribe to /hsv/state before the '
                             f'first step; {RECORDER} must also say it matched every suite publisher on '
                             f'{topics.READY.name} (repeatable; {", ".join(PEERS)} always)')
    parser.add_argument('--outcome', metavar='FILE',
                        help='write how the run ended (exit code, abort reason, steps) to FILE as JSON')
    options = parser.parse_args(command_line.program_args(argv)[1:])
    return run(partial(PlantNode, state_subscribers=options.state_subscribers, peers=(*PEERS, *options.wait_for),
                       outcome=options.outcome), argv, owns_run=True)


if __name__ == '__main__':
    raise SystemExit(main())
