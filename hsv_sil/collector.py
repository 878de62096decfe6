"""The samples of a SIL run: one per stamp of every signal topic, turned into a :class:`RunRecord`.

A :class:`Collector` keeps what the nodes publish so that a lock-step run can be
compared sample for sample with the direct engine
(:func:`hsv_ros.simulation.simulate`); it subscribes itself, or takes the samples
from a recorder in the same process. :func:`finish_record` turns it into the run's
record once the run is over.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from functools import partial
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import JointState

from hsv_ros import navigation, signals
from hsv_ros.configuration import Config
from hsv_ros.control.registry import controller_class
from hsv_ros.envelope import is_departure
from hsv_ros.parameters import CONTROLLER
from hsv_ros.ros import graph, topics
from hsv_ros.ros.auth import Authenticator
from hsv_ros.ros.inputs import (
    BACK,
    MALFORMED,
    MAX_MESSAGE_BYTES,
    NEW,
    OFF,
    OFF_GRID,
    REASONS,
    SAME,
    STAMP_AHEAD,
    STAMP_BACK,
    TOO_BIG,
    Input,
)
from hsv_ros.ros.messages import JointStateCodec
from hsv_ros.ros.spin import spin_until
from hsv_ros.run_record import RunRecord, TraceBuilder

#: Topics a run records, in the order of :data:`hsv_ros.signals.SIGNALS` (the internals last).
#: ``/hsv/state_true`` is there only when the plant's sensor model is on, ``/hsv/navigation`` only with the
#: navigation filter on (else kept empty and left out).
RECORDED = (topics.STATE.name, topics.STATE_TRUE.name, topics.NAVIGATION.name, topics.REFERENCE.name,
            topics.COMMAND.name, topics.INTERNALS.name)
#: Answers to a state: a lock-step step is complete when all of them are in (the estimate with navigation on).
ANSWERS = RECORDED[2:]
DRAIN_QUIET = 0.5  #: s without a new sample after which a finished run's traffic is over
DRAIN_FINAL = 10.0  #: s to wait for the last samples of a run known to have published them all
POLL_PERIOD = 0.02  #: s between two polls of the collector's subscriptions
COLLECTOR = 'hsv_sil_collector'  #: node whose subscriptions feed the run's collector

Progress = Callable[[float], None]


class SilError(RuntimeError):
    """A SIL run that could not be carried out or recorded; the text says why."""


class Collector:
    """Keeps the signal topics' samples, one per stamp (a re-sent sample is kept once).

    Samples arrive as serialized bytes through :meth:`sinks` and are decoded when asked
    for (:meth:`complete`, :meth:`record`), so collecting costs the loop almost nothing.
    They come from the collector's own subscriptions (:meth:`subscribe`) or, when a
    recorder runs in the same process, from the recorder's (its taps): then no sample
    is delivered twice.

    A sample is kept by the rules the nodes use (:class:`~hsv_ros.ros.inputs.Input`):
    in an authenticated run only with the run's code (``auth``), stamps at most one
    period ahead, none going back; a malformed one is skipped, and a
    second, different sample of a stamp is a conflict (:attr:`conflict`): the run's
    result cannot be trusted.

    :param period_ns: the control period.
    :param internals: signal names of ``/hsv/controller/internals`` (the run's controller's ``INTERNALS``);
        ``None`` for a controller of another make: the names its first sample carries, and a state is answered
        without internals (it need not publish any, docs/interface.md).
    :param progress: called with the simulated time every ``every`` states.
    :param auth: the run's key (:mod:`hsv_ros.ros.auth`): samples without its code are skipped
        (``None`` also when the samples come from a recorder, which checked them).
    :param navigated: the run flies the navigation filter: its estimate answers every state.
    :ivar conflict: why the samples cannot be trusted, else ``None``.
    :ivar refused: samples skipped, by reason (:data:`~hsv_ros.ros.inputs.REASONS`: without the run's code,
        too big, malformed, stamp going back or too far ahead; a sample the collector cannot decode never
        reaches the run's record).
    :ivar first_state_at: monotonic time the first state was taken (``None`` before).
    :ivar last_state_at: monotonic time the latest state was taken: the run stepped
        ``last_state_at - first_state_at`` seconds of wall time (to a polling period).
    """

    def __init__(self, period_ns: int, internals: tuple[str, ...] | None, *, progress: Progress | None = None,
                 every: int = 1, auth: Authenticator | None = None, navigated: bool = False) -> None:
        self.names: dict[str, tuple[str, ...] | None] = {
            **{topic: signals.SIGNALS[topic] for topic in RECORDED[:-1]}, topics.INTERNALS.name: internals}
        self.samples: dict[str, dict[int, tuple[float, ...]]] = {topic: {} for topic in RECORDED}
        self._pending: dict[str, list[bytes]] = {topic: [] for topic in RECORDED}
        self._codecs = {topic: JointStateCodec() for topic in RECORDED}
        self._inputs = {topic: Input(topic, topic, partial(self._values, topic), period_ns) for topic in RECORDED}
        self.conflict: str | None = None
        self.navigated = navigated
        self.refused = dict.fromkeys(REASONS, 0)
        self.auth = auth
        self._progress = progress
        self._every = max(1, every)
        self._subs: dict[str, Any] = {}
        self._node: Node | None = None
        self._polled: list[tuple[Any, Callable[[bytes], None]]] = []
        self.first_state_at: float | None = None
        self.last_state_at: float | None = None

    @classmethod
    def for_run(cls, p: Config, progress: Progress | None = None, auth: Authenticator | None = None, *,
                foreign_controller: bool = False) -> Collector:
        """The collector of a run of ``p``: its controller's internals (those a controller of another make
        publishes, if any), ``progress`` every 1 % of the steps."""
        return cls(p.control_period_ns, None if foreign_controller else controller_class(p.controller).INTERNALS,
                   progress=progress, every=p.step_count // 100, auth=auth, navigated=navigation.is_on(p))

    @property
    def answers(self) -> tuple[str, ...]:
        """What answers a state: a lock-step step is complete when all of them are in (the internals of a
        controller of another make once it has published one)."""
        left_out = ({topics.INTERNALS.name} if self.names[topics.INTERNALS.name] is None else set()) | \
            (set() if self.navigated else {topics.NAVIGATION.name})
        return tuple(t for t in ANSWERS if t not in left_out)

    def _values(self, topic: str, _ns: int, names: tuple[str, ...], values: tuple[float, ...]) -> tuple[float, ...]:
        """The signals of ``topic`` from a sample, in their order (checked); the first sample names those of a
        controller of another make's internals."""
        wanted = self.names[topic]
        if wanted is None:
            wanted = self.names[topic] = names
        if names == wanted and len(values) == len(wanted):
            return values
        if topic == topics.REFERENCE.name and not {'V_governed', 'h_governed'} & set(names):
            # the tracked signals only (a reference of another make): the governor flags are 0, as the nodes take it
            return (*signals.lookup(names, values, signals.TRACKED), 0.0, 0.0)
        return tuple(signals.lookup(names, values, wanted))

    def sinks(self) -> dict[str, Callable[[bytes], None]]:
        """One callable per recorded topic that takes a sample's bytes."""
        # A bound list.append is the cheapest callback there is: no Python frame per sample.
        sinks = {topic: self._pending[topic].append for topic in RECORDED}
        sinks[topics.STATE.name] = self._on_state
        return sinks

    def subscribe(self, node: Node, *, polled: bool = False) -> None:
        """Subscribe ``node`` to the signal topics (raw, :data:`~hsv_ros.ros.topics.COLLECTING`: no sample lost).

        :param polled: the node is never spun and :meth:`poll` takes the samples. In a
            process run that keeps this process asleep while the nodes step, instead of
            waking it for every message (which costs the node processes CPU time). In
            process the node is spun with the others (``EventsExecutor`` spinning does
            not return between messages, so there would be no time to poll).
        """
        sinks = self.sinks()
        self._node = node
        self._subs = {topic: node.create_subscription(JointState, topic, _unused if polled else sink,
                                                      topics.COLLECTING, raw=True)
                      for topic, sink in sinks.items()}
        self._polled = [(self._subs[topic], sink) for topic, sink in sinks.items()] if polled else []

    def poll(self) -> None:
        """Take every sample waiting in the subscriptions of :meth:`subscribe`."""
        for sub, sink in self._polled:
            take = sub.handle.take_message
            while (taken := take(sub.msg_type, True)) is not None:
                sink(taken[0])

    def _on_state(self, data: bytes) -> None:
        self.last_state_at = time.monotonic()
        if self.first_state_at is None:
            self.first_state_at = self.last_state_at
        pending = self._pending[topics.STATE.name]
        pending.append(data)
        if self._progress is None:
            return
        if (len(pending) + len(self.samples[topics.STATE.name]) - 1) % self._every == 0:
            try:
                ns = self._codecs[topics.STATE.name].decode(data)[0]
            except ValueError:  # not a state: _absorb counts it
                return
            if ns >= 0:
                self._progress(ns * 1e-9)

    def received(self) -> int:
        """Samples received so far (repeats included)."""
        return sum(len(p) for p in self._pending.values()) + sum(len(s) for s in self.samples.values())

    def _absorb(self) -> None:
        """Decode what arrived since the last call, keeping each new stamp's sample (see the class)."""
        for topic, pending in self._pending.items():
            seen, codec, inp = self.samples[topic], self._codecs[topic], self._inputs[topic]
            for data in pending:
                if data == inp.data:
                    continue  # a re-sent sample
                if len(data) > MAX_MESSAGE_BYTES:
                    self.refused[TOO_BIG] += 1
                    continue
                if self.auth is not None:
                    reason = self.auth.check(topic, data)
                    if reason is not None:
                        self.refused[reason] += 1
                        continue
                try:
                    ns, msg_names, values = codec.decode(data)
                    values = inp.convert(ns, msg_names, values)
                except ValueError:
                    self.refused[MALFORMED] += 1
                    continue
                kind = inp.classify(ns)
                if kind is NEW:
                    seen[ns] = values
                    inp.take(ns, data, values)
                elif kind is SAME and values != inp.value:
                    self.conflict = self.conflict or f'conflict on {topic} at stamp {ns} ns: two different samples'
                elif kind is not SAME:
                    self.refused[OFF_GRID if kind is OFF else STAMP_BACK if kind is BACK else STAMP_AHEAD] += 1
            pending.clear()

    def matched(self, names: Iterable[str]) -> bool:
        """Every topic of ``names`` has a matched publisher (own subscriptions only); with a controller of
        another make, also every publisher of internals it has once it subscribes to the state (or the estimate,
        with the navigation filter on: it makes its publishers first, docs/interface.md)."""
        if not all(self._subs[t].get_publisher_count() >= 1 for t in names):
            return False
        if self.names[topics.INTERNALS.name] is not None or self._node is None:
            return True
        node = self._node
        reads = topics.NAVIGATION if self.navigated else topics.STATE  # what the controller reads
        if CONTROLLER not in {i.node_name for i in node.get_subscriptions_info_by_topic(reads.name)}:
            return False
        return self._subs[topics.INTERNALS.name].get_publisher_count() >= node.count_publishers(topics.INTERNALS.name)

    def unmatched(self, names: Iterable[str]) -> list[str]:
        """The nodes :meth:`matched` still waits for, each once (the publisher each topic of ``names`` expects)."""
        waiting = [graph.EXPECTED_PUBLISHER.get(t, t) for t in names if self._subs[t].get_publisher_count() < 1]
        if not waiting and not self.matched(names):  # a controller of another make, or its internals
            waiting.append(CONTROLLER)
        return list(dict.fromkeys(waiting))

    def last_state_ns(self) -> int | None:
        self._absorb()
        states = self.samples[topics.STATE.name]
        return max(states) if states else None

    def complete(self, final_ns: int | None) -> bool:
        """The state of ``final_ns`` is in (any, if ``None``) and every state has been answered."""
        last = self.last_state_ns()
        if last is None or (final_ns is not None and last != final_ns):
            return False
        states = self.samples[topics.STATE.name]
        return all(sum(1 for ns in self.samples[t] if ns <= last) >= len(states) for t in self.answers)

    def record(self, meta: dict[str, Any]) -> RunRecord:
        """The samples as traces."""
        traces = {}
        for topic in RECORDED:
            names = self.names[topic]
            if names is None or (topic in (topics.STATE_TRUE.name, topics.NAVIGATION.name) and not self.samples[topic]):
                continue  # internals a controller of another make did not publish, the truth without a sensor model,
                # the estimate without the navigation filter
            builder = TraceBuilder(names)
            for ns in sorted(self.samples[topic]):
                builder.append(ns * 1e-9, list(self.samples[topic][ns]))
            traces[topic] = builder.build()
        traces[topics.SETPOINT.name] = TraceBuilder(topics.SETPOINT.signals).build()
        return RunRecord(traces, meta)


def _unused(_data: bytes) -> None:
    """Callback of a polled subscription: never called."""


def drain(executor: Any, collector: Collector, p: Config, ran_to_end: bool) -> None:
    """Let in-flight samples of a run of ``p`` arrive: until complete, or nothing new for :data:`DRAIN_QUIET`.

    When a lock-step run published every state (``ran_to_end``), every answer exists
    and nothing new for a while is a busy machine, not the end: then wait up to
    :data:`DRAIN_FINAL` of quiet.

    :param executor: the run's executor, or ``None`` when the collector is polled.
    :param ran_to_end: the plant published the state of :func:`final_state_ns`.
    """
    final_ns = final_state_ns(p) if ran_to_end else None
    count, quiet_since = collector.received(), time.monotonic()
    quiet = DRAIN_FINAL if p.lockstep and ran_to_end else DRAIN_QUIET

    def done() -> bool:
        nonlocal count, quiet_since
        if collector.complete(final_ns):
            return True
        if collector.received() != count:
            count, quiet_since = collector.received(), time.monotonic()
        return time.monotonic() - quiet_since > quiet

    spin_until(executor, done, slice_s=POLL_PERIOD, each=collector.poll)


def final_state_ns(p: Config) -> int:
    """Stamp of the last state a full run publishes: ``t_{N-1}``."""
    return (p.step_count - 1) * p.control_period_ns


def finish_record(collector: Collector, engine: str, p: Config, domain_id: int, started: float,
                  aborted: str | None, **extra: Any) -> RunRecord:
    """The record of a finished run, with ``meta``; a lock-step state trace must have no gaps.

    A run that ends early because the state left the envelope diverged (the plant stops
    at the first state outside it, as the direct engine does), and so does one whose navigation filter
    diverged (the navigation node stops at that state, which is then no sample, as in the direct engine):
    ``meta['reason']`` says where and when, ``meta['aborted']`` is ``None``. ``meta['complete']`` says whether
    every state but the last was answered (not so when commands timed out). ``meta['refused']``
    (per node, samples refused by reason) gets the collector's own under :data:`COLLECTOR`, if any.

    :raises SilError: a lock-step run with a state missing.
    """
    period = p.control_period_ns
    final_ns = final_state_ns(p)
    last = collector.last_state_ns()
    aborted = aborted or collector.conflict
    if navigation.is_divergence(aborted):  # as the direct engine: the state whose estimate diverged is no sample
        answered = max(collector.samples[topics.COMMAND.name], default=-1)
        for topic in (topics.STATE.name, topics.STATE_TRUE.name):
            collector.samples[topic] = {ns: v for ns, v in collector.samples[topic].items() if ns <= answered}
        last = collector.last_state_ns()
    states = len(collector.samples[topics.STATE.name])
    if p.lockstep and (last is None or states != last // period + 1):
        raise SilError(f'lock-step run recorded with gaps: {states} states up to {last} ns')
    departed = is_departure(aborted) or navigation.is_divergence(aborted)
    record = collector.record({})
    record.meta = {'engine': engine, 'parameters': p.values(), 'steps': len(record[topics.COMMAND.name]),
                   'aborted': None if departed else aborted, 'reason': aborted,
                   'diverged': departed or (aborted is None and (last is None or last < final_ns)),
                   'complete': last is not None and collector.complete(last),
                   'domain_id': domain_id, 'wall_time': time.monotonic() - started,
                   'stepping_time': (collector.last_state_at or 0.0) - (collector.first_state_at or 0.0),
                   'stepping_start': collector.first_state_at, **extra}
    own = {reason: n for reason, n in collector.refused.items() if n}
    if own:  # what the run's collector skipped, beside what the nodes refused
        record.meta['refused'] = {**record.meta.get('refused', {}), COLLECTOR: own}
    return record
