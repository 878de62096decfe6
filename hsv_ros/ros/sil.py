"""Software-in-the-loop runs: the three nodes on real DDS, recorded into a :class:`RunRecord`.

- :func:`run_inproc`: plant, reference and controller in this process, on one
  ``EventsExecutor`` in a private ``Context``.
- :func:`run_processes`: each node its own OS process (``python -m <pkg>.node
  --ros-args --params-file ...``), as a deployment runs them.

Either way a :class:`Collector` keeps one sample per stamp of every signal topic,
so a lock-step run can be compared sample for sample with the direct engine
(:func:`hsv_ros.simulation.simulate`); it subscribes itself, or takes the samples
from a recorder in the same process. Each run gets its own ``ROS_DOMAIN_ID``
unless told otherwise.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy
import yaml
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.task import Future
from sensor_msgs.msg import JointState

import hsv_ros
from hsv_ros import components, parameters, signals
from hsv_ros.parameters import CONTROLLER, PLANT, RECORDER, REFERENCE
from hsv_ros.ros import qos
from hsv_ros.ros.domain import lease
from hsv_ros.ros.inputs import NEW, SAME, Input
from hsv_ros.ros.messages import JointStateCodec
from hsv_ros.run_record import RunRecord, TraceBuilder

#: Topics a run records, in the order of :data:`hsv_ros.signals.SIGNALS`.
RECORDED = (signals.TOPIC_STATE, signals.TOPIC_REFERENCE, signals.TOPIC_COMMAND, signals.TOPIC_INTERNALS)
#: Answers to a state: a lock-step step is complete when all of them are in.
ANSWERS = RECORDED[1:]
#: The collector keeps up even when a free run bursts.
DEEP = QoSProfile(history=qos.RELIABLE.history, depth=10000, reliability=qos.RELIABLE.reliability,
                  durability=qos.RELIABLE.durability)
DRAIN_QUIET = 0.5  #: s without a new sample after which a finished run's traffic is over
POLL_PERIOD = 0.02  #: s between two polls of the collector's subscriptions
STOP_TIMEOUT = 5.0  #: s a node process gets to exit after SIGINT before it is killed
COLLECTOR = 'hsv_sil_collector'  #: node whose subscriptions feed the run's collector
MODULES = {PLANT: 'hsv_plant_node.node', REFERENCE: 'hsv_reference_node.node',
           CONTROLLER: 'hsv_controller_node.node'}

Progress = Callable[[float], None]

if TYPE_CHECKING:
    from hsv_recorder_node.node import RecorderNode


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
    stamps at most one period ahead, none going back; a malformed one is skipped, and a
    second, different sample of a stamp is a conflict (:attr:`conflict`): the run's
    result cannot be trusted.

    :param period_ns: the control period.
    :param progress: called with the simulated time every ``every`` states.
    :ivar conflict: why the samples cannot be trusted, else ``None``.
    :ivar refused: samples skipped (malformed, stamp going back or too far ahead).
    :ivar first_state_at: monotonic time the first state was taken (``None`` before).
    :ivar last_state_at: monotonic time the latest state was taken: the run stepped
        ``last_state_at - first_state_at`` seconds of wall time (to a polling period).
    """

    def __init__(self, period_ns: int, *, progress: Progress | None = None, every: int = 1) -> None:
        self.samples: dict[str, dict[int, tuple[float, ...]]] = {topic: {} for topic in RECORDED}
        self._pending: dict[str, list[bytes]] = {topic: [] for topic in RECORDED}
        self._codecs = {topic: JointStateCodec() for topic in RECORDED}
        self._inputs = {topic: Input(topic, topic, partial(_values, topic), period_ns) for topic in RECORDED}
        self.conflict: str | None = None
        self.refused = 0
        self._progress = progress
        self._every = max(1, every)
        self._subs: dict[str, Any] = {}
        self._polled: list[tuple[Any, Callable[[bytes], None]]] = []
        self.first_state_at: float | None = None
        self.last_state_at: float | None = None

    def sinks(self) -> dict[str, Callable[[bytes], None]]:
        """One callable per recorded topic that takes a sample's bytes."""
        # A bound list.append is the cheapest callback there is: no Python frame per sample.
        sinks = {topic: self._pending[topic].append for topic in RECORDED}
        sinks[signals.TOPIC_STATE] = self._on_state
        return sinks

    def subscribe(self, node: Node, *, polled: bool = False) -> None:
        """Subscribe ``node`` to the signal topics (raw, :data:`DEEP`: no sample lost).

        :param polled: the node is never spun and :meth:`poll` takes the samples. In a
            process run that keeps this process asleep while the nodes step, instead of
            waking it for every message (which costs the node processes CPU time). In
            process the node is spun with the others (``EventsExecutor`` spinning does
            not return between messages, so there would be no time to poll).
        """
        sinks = self.sinks()
        self._subs = {topic: node.create_subscription(JointState, topic, _unused if polled else sink, DEEP, raw=True)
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
        pending = self._pending[signals.TOPIC_STATE]
        pending.append(data)
        if self._progress is None:
            return
        if (len(pending) + len(self.samples[signals.TOPIC_STATE]) - 1) % self._every == 0:
            self._progress(self._codecs[signals.TOPIC_STATE].decode(data)[0] * 1e-9)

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
                try:
                    ns, msg_names, values = codec.decode(data)
                    values = inp.convert(ns, msg_names, values)
                except ValueError:
                    self.refused += 1
                    continue
                kind = inp.classify(ns)
                if kind is NEW:
                    seen[ns] = values
                    inp.take(ns, data, values)
                elif kind is SAME and values != inp.value:
                    self.conflict = self.conflict or f'conflict on {topic} at stamp {ns} ns: two different samples'
                elif kind is not SAME:
                    self.refused += 1
            pending.clear()

    def matched(self, topics: Iterable[str]) -> bool:
        """Every topic of ``topics`` has a matched publisher (own subscriptions only)."""
        return all(self._subs[t].get_publisher_count() >= 1 for t in topics)

    def last_state_ns(self) -> int | None:
        self._absorb()
        states = self.samples[signals.TOPIC_STATE]
        return max(states) if states else None

    def complete(self, final_ns: int | None) -> bool:
        """The state of ``final_ns`` is in (any, if ``None``) and every state has been answered."""
        last = self.last_state_ns()
        if last is None or (final_ns is not None and last != final_ns):
            return False
        states = self.samples[signals.TOPIC_STATE]
        return all(sum(1 for ns in self.samples[t] if ns <= last) >= len(states) for t in ANSWERS)

    def record(self, meta: dict[str, Any]) -> RunRecord:
        """The samples as traces."""
        traces = {}
        for topic in RECORDED:
            builder = TraceBuilder(signals.SIGNALS[topic])
            for ns in sorted(self.samples[topic]):
                builder.append(ns * 1e-9, list(self.samples[topic][ns]))
            traces[topic] = builder.build()
        traces[signals.TOPIC_SETPOINT] = TraceBuilder(signals.SETPOINT).build()
        return RunRecord(traces, meta)


def _values(topic: str, _ns: int, names: tuple[str, ...], values: tuple[float, ...]) -> tuple[float, ...]:
    """The signals of ``topic`` from a sample, in their order (checked)."""
    wanted = signals.SIGNALS[topic]
    return values if names == wanted and len(values) == len(wanted) else tuple(signals.lookup(names, values, wanted))


def _unused(_data: bytes) -> None:
    """Callback of a polled subscription: never called."""


def _spin_until(executor: Any, collector: Collector, done: Callable[[], bool], deadline: float | None, *,
                until: Future | None = None, slice_s: float = POLL_PERIOD) -> bool:
    """Spin ``executor`` (sleep when ``None``) in slices, polling ``collector``, until ``done()``.

    :param deadline: monotonic time to give up at (``None``: never).
    :param until: a future that ends a slice early when it completes.
    :return: ``done()``.
    """
    future = Future() if until is None else until
    while True:
        collector.poll()
        if done():
            return True
        if deadline is not None and time.monotonic() >= deadline:
            return False
        if executor is None:
            time.sleep(slice_s)
        else:
            executor.spin_until_future_complete(future, timeout_sec=slice_s)


def _drain(executor: Any, collector: Collector, final_ns: int | None) -> None:
    """Let in-flight samples arrive: until complete, or nothing new for :data:`DRAIN_QUIET`."""
    count, quiet_since = collector.received(), time.monotonic()

    def done() -> bool:
        nonlocal count, quiet_since
        if collector.complete(final_ns):
            return True
        if collector.received() != count:
            count, quiet_since = collector.received(), time.monotonic()
        return time.monotonic() - quiet_since > DRAIN_QUIET

    _spin_until(executor, collector, done, None)


def _final_state_ns(p: dict[str, Any]) -> int:
    """Stamp of the last state a full run publishes: ``t_{N-1}``."""
    return (components.step_count(p) - 1) * components.control_period_ns(p)


def _overrides(node: str, values: dict[str, Any]) -> list[Parameter]:
    return [Parameter(s.name, value=values[s.name]) for s in parameters.specs_for(node)]


def _finish_record(collector: Collector, engine: str, p: dict[str, Any], domain_id: int, started: float,
                   aborted: str | None, **extra: Any) -> RunRecord:
    """The record of a finished run, with ``meta``; a lock-step state trace must have no gaps.

    A run that was not aborted but ends early diverged (the plant stops at the first
    state that is not finite, as the direct engine does). ``meta['complete']`` says
    whether every state but the last was answered (not so when commands timed out).
    """
    period = components.control_period_ns(p)
    final_ns = _final_state_ns(p)
    last = collector.last_state_ns()
    aborted = aborted or collector.conflict
    states = len(collector.samples[signals.TOPIC_STATE])
    if p['lockstep'] and (last is None or states != last // period + 1):
        raise SilError(f'lock-step run recorded with gaps: {states} states up to {last} ns')
    record = collector.record({})
    record.meta = {'engine': engine, 'parameters': p, 'steps': len(record[signals.TOPIC_COMMAND]),
                   'aborted': aborted, 'diverged': aborted is None and (last is None or last < final_ns),
                   'complete': last is not None and collector.complete(last),
                   'domain_id': domain_id, 'wall_time': time.monotonic() - started,
                   'stepping_time': (collector.last_state_at or 0.0) - (collector.first_state_at or 0.0), **extra}
    return record


def run_inproc(values: dict[str, Any], *, domain_id: int | None = None,
               extra_nodes: Iterable[Callable[[Context], Node]] = (),
               recorder: Callable[[Context], RecorderNode] | None = None,
               progress: Progress | None = None) -> RunRecord:
    """One SIL run with all nodes in this process on one ``EventsExecutor``.

    :param values: parameter values over the defaults (see :mod:`hsv_ros.parameters`).
    :param domain_id: ROS domain of the run (leased: :func:`~hsv_ros.ros.domain.lease`); default:
        ``ROS_DOMAIN_ID`` if exported, else a free one.
    :param extra_nodes: factories ``(context) -> Node`` of further nodes to spin with the run;
        they are created before the plant, so the plant waits for them to match.
    :param recorder: factory of a :class:`~hsv_recorder_node.node.RecorderNode` to spin with
        the run. When it records every signal topic, the run's samples are taken from it
        (its taps) instead of from subscriptions of their own: one delivery per sample.
    :param progress: called now and then with the simulated time.
    :return: the recorded traces; ``meta`` has engine, steps, aborted (reason or ``None``),
        diverged, parameters, domain_id, wall_time (s, start-up included), stepping_time
        (s of wall time from the first state to the last) and, for a free run, free_run_stats.
    :raises ConfigError: a bad parameter value.
    :raises SilError: a lock-step run whose samples did not all arrive.
    :raises DomainError: the domain asked for is another run's.
    """
    from hsv_controller_node.node import ControllerNode
    from hsv_plant_node.node import PEERS, PlantNode
    from hsv_reference_node.node import ReferenceNode

    p = {**parameters.defaults(), **parameters.validate(values)}
    held = lease(domain_id)
    domain_id = held.domain_id
    started = time.monotonic()
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    nodes: list[Node] = []
    executor = None
    try:
        collector = Collector(components.control_period_ns(p), progress=progress,
                                  every=components.step_count(p) // 100)
        rec = recorder(context) if recorder is not None else None
        if rec is not None:
            nodes.append(rec)
        if rec is not None and all(rec.records(topic) for topic in RECORDED):
            for topic, sink in collector.sinks().items():
                rec.tap(topic, sink)
        else:
            nodes.append(Node(COLLECTOR, context=context))
            collector.subscribe(nodes[-1])
        nodes.extend(factory(context) for factory in extra_nodes)
        nodes.append(ReferenceNode(context=context, parameter_overrides=_overrides(REFERENCE, p)))
        nodes.append(ControllerNode(context=context, parameter_overrides=_overrides(CONTROLLER, p)))
        peers = (*PEERS, RECORDER if rec is not None else COLLECTOR)
        plant = PlantNode(context=context, parameter_overrides=_overrides(PLANT, p), state_subscribers=3, peers=peers)
        nodes.append(plant)
        executor = EventsExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        suite = nodes[-3:]  # reference, controller, plant: each stops the run on a fault it sees
        stopped = Future()

        def over() -> bool:
            if any(node.finished.done() for node in suite) and not stopped.done():
                stopped.set_result(True)
            return stopped.done()

        for node in suite:
            node.finished.add_done_callback(lambda _f: over())
        _spin_until(executor, collector, over, None, until=stopped)
        final_ns = _final_state_ns(p) if plant.k >= plant.steps else None
        _drain(executor, collector, final_ns)
        aborted = next((node.abort_reason for node in suite if node.abort_reason), None)
        return _finish_record(collector, 'inproc', p, domain_id, started, aborted,
                              free_run_stats=plant.free_run_stats)
    finally:
        if executor is not None:
            executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        held.release()


def node_command(node: str, params_file: str | Path, *args: str) -> list[str]:
    """Command line that starts one node process with a parameter file; ``args`` go before ``--ros-args``."""
    return [sys.executable, '-m', MODULES[node], *args, '--ros-args', '--params-file', str(params_file)]


def node_env(domain_id: int) -> dict[str, str]:
    """Environment of a node process: isolated domain, localhost discovery, this checkout importable."""
    root = str(Path(hsv_ros.__file__).resolve().parents[1])
    path = os.environ.get('PYTHONPATH')
    return {**os.environ, 'ROS_DOMAIN_ID': str(domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'PYTHONPATH': root if not path else root + os.pathsep + path}


def _tail(path: Path, lines: int = 5) -> str:
    text = path.read_text(errors='replace').strip().splitlines() if path.exists() else []
    return ' | '.join(text[-lines:])


def run_processes(values: dict[str, Any], *, domain_id: int | None = None, progress: Progress | None = None,
                  record_path: str | Path | None = None, scenario: str = '') -> RunRecord:
    """One SIL run with each node its own OS process; the collector runs in this one.

    Discovery between a running process and a new one takes up to about 3 s (Fast DDS
    answers some newcomers only at its next periodic announcement), so nothing may be
    published before its subscribers matched: reference and controller (and the
    recorder) start first, the plant once the collector has matched their publishers,
    and the plant waits for every state subscriber (reference, controller, collector,
    recorder) before its first step. When the plant process has exited and its samples
    are in, the others get SIGINT.

    :param values: parameter values over the defaults (see :mod:`hsv_ros.parameters`).
    :param domain_id: ROS domain of the run (leased: :func:`~hsv_ros.ros.domain.lease`); default:
        ``ROS_DOMAIN_ID`` if exported, else a free one.
    :param progress: called now and then with the simulated time.
    :param record_path: also run ``hsv_recorder_node`` writing this MCAP file.
    :return: as :func:`run_inproc` (without free_run_stats), plus the exit codes in ``meta['exit_codes']``.
    :raises ConfigError: a bad parameter value.
    :raises SilError: a node that failed or would not stop, or a lock-step run recorded with gaps.
    :raises DomainError: the domain asked for is another run's.
    """
    p = {**parameters.defaults(), **parameters.validate(values)}
    held = lease(domain_id)
    domain_id = held.domain_id
    started = time.monotonic()
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    procs: dict[str, subprocess.Popen[bytes]] = {}
    collector_node = None
    with tempfile.TemporaryDirectory(prefix='hsv_sil_') as tmp:
        params_file = Path(tmp) / 'params.yaml'
        params_file.write_text(yaml.safe_dump(parameters.ros_parameter_file(p), sort_keys=False))
        logs: dict[str, Path] = {}

        def start(node: str, command: list[str]) -> None:
            logs[node] = Path(tmp) / f'{node}.log'
            with open(logs[node], 'wb') as log:
                procs[node] = subprocess.Popen(command, env=node_env(domain_id), stdout=log,
                                               stderr=subprocess.STDOUT)

        def failure() -> str | None:
            for node, proc in procs.items():
                if proc.poll() is not None and (node != PLANT or proc.returncode not in (0, 1)):
                    return f'{node} exited with code {proc.returncode}: {_tail(logs[node])}'
            return None

        try:
            collector = Collector(components.control_period_ns(p), progress=progress,
                                  every=components.step_count(p) // 100)
            collector_node = Node(COLLECTOR, context=context)  # polled, not spun: this process sleeps
            collector.subscribe(collector_node, polled=True)
            start(REFERENCE, node_command(REFERENCE, params_file))
            start(CONTROLLER, node_command(CONTROLLER, params_file))
            if record_path is not None:
                from hsv_ros.ros.run_bag import run_metadata
                meta_file = Path(tmp) / 'metadata.yaml'
                meta_file.write_text(yaml.safe_dump(run_metadata(p, 'processes', p['uncertainty_case'], scenario)))
                start(RECORDER, [sys.executable, '-m', 'hsv_recorder_node.node', '--ros-args', '-p',
                                 f'output:={Path(record_path).resolve()}', '-p', f'metadata:={meta_file}',
                                 '-p', 'use_sim_time:=true', '-p', f'control_rate_hz:={p["control_rate_hz"]!r}'])
            if not _spin_until(None, collector, lambda: collector.matched(ANSWERS) or failure() is not None,
                               time.monotonic() + p['peer_wait_timeout']) or failure():
                raise SilError(failure() or 'reference and controller did not appear within peer_wait_timeout')
            subscribers = 3 + (record_path is not None)
            wait_for = ['--wait-for', COLLECTOR, *(['--wait-for', RECORDER] if record_path is not None else [])]
            start(PLANT, node_command(PLANT, params_file, '--state-subscribers', str(subscribers), *wait_for))
            _spin_until(None, collector, lambda: procs[PLANT].poll() is not None or failure() is not None, None)
            if failure():
                raise SilError(failure())
            code = procs[PLANT].returncode
            _drain(None, collector, _final_state_ns(p) if code == 0 else None)
            codes = {PLANT: code, **_stop({n: pr for n, pr in procs.items() if n != PLANT}, logs)}
            aborted = None
            if code == 1:
                aborted = next((line.split('aborted: ', 1)[1] for line in logs[PLANT].read_text().splitlines()
                                if 'aborted: ' in line), 'aborted')
            return _finish_record(collector, 'processes', p, domain_id, started, aborted, exit_codes=codes)
        finally:
            for proc in procs.values():
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
            if collector_node is not None:
                collector_node.destroy_node()
            rclpy.try_shutdown(context=context)
            held.release()


def run(engine: str, values: dict[str, Any], *, record_path: str | Path | None = None,
        progress: Progress | None = None, domain_id: int | None = None, scenario: str = '') -> RunRecord:
    """One SIL run with ``engine`` ``inproc`` or ``processes``, optionally recorded to MCAP.

    The recording carries the run's metadata records
    (:func:`hsv_ros.ros.run_bag.run_metadata`) either way: in process the recorder
    runs on the suite's executor; as a process it reads them from a file.

    :raises ValueError: an unknown engine.
    """
    if engine == 'processes':
        return run_processes(values, domain_id=domain_id, progress=progress, record_path=record_path,
                             scenario=scenario)
    if engine != 'inproc':
        raise ValueError(f'unknown SIL engine {engine!r} (inproc or processes)')

    def recorder(context: Context) -> RecorderNode:
        from hsv_recorder_node.node import NODE_NAME, RecorderNode
        from hsv_ros.ros.run_bag import run_metadata

        # hsv sil reports the recordings itself; keep the recorder's warnings (missing stamps) only.
        rclpy.logging.set_logger_level(NODE_NAME, rclpy.logging.LoggingSeverity.WARN)
        merged = {**parameters.defaults(), **values}
        node = RecorderNode(context=context, parameter_overrides=[
            Parameter('output', value=str(record_path)), Parameter('use_sim_time', value=True),
            Parameter('control_rate_hz', value=merged['control_rate_hz'])])
        for name, data in run_metadata(merged, engine, merged['uncertainty_case'], scenario).items():
            node.add_metadata(name, data)
        return node

    return run_inproc(values, domain_id=domain_id, recorder=None if record_path is None else recorder,
                      progress=progress)


def _stop(procs: dict[str, subprocess.Popen[bytes]], logs: dict[str, Path]) -> dict[str, int]:
    """SIGINT, wait, kill the stragglers; every node must have exited cleanly.

    :raises SilError: a node that needed killing or exited with a non-zero code.
    """
    for proc in procs.values():
        proc.send_signal(signal.SIGINT)
    codes = {}
    for node, proc in procs.items():
        try:
            codes[node] = proc.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise SilError(f'{node} did not exit within {STOP_TIMEOUT} s of SIGINT') from None
        if codes[node] != 0:
            raise SilError(f'{node} exited with code {codes[node]}: {_tail(logs[node])}')
    return codes
