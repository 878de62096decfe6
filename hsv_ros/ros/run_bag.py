"""Runs as MCAP files: one format for the direct engine and for ROS recordings.

:func:`write_run` turns a :class:`~hsv_ros.run_record.RunRecord` of the direct
engine into the file the recorder node would write for the same run: ``/clock``
and the JointState topics, stamped with the simulation time, with the nodes' QoS.
:func:`read_run` reads either kind back, so metrics, plots and comparisons never
care which engine produced a run. Metadata records say how a run was made
(:func:`run_metadata`).
"""
from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from typing import Any

from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hsv_ros import environment, signals
from hsv_ros.configuration import Config, controller_table, known_specs
from hsv_ros.control import registry
from hsv_ros.parameters import CONTROLLER, NODES, ParamSpec, value_text
from hsv_ros.provenance import HSV_ROS_VERSION, git_revision
from hsv_ros.ros import auth
from hsv_ros.ros.bag import BagError, BagMessage, BagReader, BagWriter
from hsv_ros.ros.bag.reader import in_log_time_order
from hsv_ros.ros.cdr import serialize
from hsv_ros.ros.messages import JointStateCodec, clock, joint_state, seconds_to_ns
from hsv_ros.ros.topics import FAULTS, JOINT_STATE, RELIABLE, STRING_TYPE, TOPICS
from hsv_ros.run_record import RunRecord, TraceBuilder

#: Publication order within one control period (DESIGN.md "Stepping").
STEP_ORDER = tuple(TOPICS)

RUN_RECORD = 'hsv_run'
PARAMETERS_RECORD = 'hsv_parameters'
#: The recorded run-time parameter changes (:mod:`hsv_ros.ros.parameter_changes`), one line each.
CHANGES_RECORD = 'hsv_parameter_changes'
#: Key of ``hsv_run`` saying why a recording has no ``hsv_parameters`` (which node never answered).
PARAMETERS_UNKNOWN = 'parameters_unknown'
RECORDING_RECORD = 'hsv_recording'
PUBLISHERS_RECORD = 'hsv_publishers'  #: every publisher the recorder saw on a recorded topic, per topic
#: Key prefix of ``hsv_run``: ``foreign.<node>``, a node of another make took that suite role (:func:`foreign_nodes`).
FOREIGN = 'foreign'
#: Key of ``hsv_recording``: ``true`` when the run's messages carried codes (:mod:`hsv_ros.ros.auth`).
AUTHENTICATED = 'authenticated'


def authenticated(meta: Mapping[str, Mapping[str, str]]) -> str:
    """Whether a file's run was authenticated, in words (``hsv info``)."""
    said = meta.get(RECORDING_RECORD, {}).get(AUTHENTICATED)
    if said == 'true':
        return 'yes (every suite message carries its HMAC-SHA256 code in header.frame_id)'
    if said == 'false':
        return 'no'
    return 'no (not recorded by hsv_recorder_node: no messages were exchanged)'


def controller_flown(meta: Mapping[str, Mapping[str, str]]) -> str:
    """Which controller flew a recorded run, in words (``hsv info``): the suite's, by its parameter
    ``controller``, or a node of another make, by name, what it told and its publishers' GIDs."""
    foreign = foreign_nodes(meta).get(CONTROLLER)
    if foreign is not None:
        if ' gid ' not in foreign:  # what the recorder saw publishing in that role (hsv_publishers)
            seen = [f'{topic} gid {entry.split("(gid ", 1)[1].split(",", 1)[0]}'
                    for topic, line in meta.get(PUBLISHERS_RECORD, {}).items()
                    if topic in (signals.TOPIC_COMMAND, signals.TOPIC_INTERNALS)
                    for entry in line.split('; ') if entry.startswith(f'/{CONTROLLER} (gid ')]
            foreign += f'; publishes {", ".join(seen)}' if seen else ''
        return f'not the suite\'s: a node of another make as {CONTROLLER}, {foreign}'
    name = meta.get(PARAMETERS_RECORD, {}).get(f'{CONTROLLER}.controller')
    return f'the suite\'s {name!r} ({CONTROLLER})' if name else 'unknown (no parameters recorded)'


def write_run(record: RunRecord, path: str | os.PathLike[str],
              metadata: Mapping[str, Mapping[str, str]] | None = None, compression: str = 'zstd') -> None:
    """Write a run as the recorder would: ``/clock`` at each state stamp plus every topic trace.

    Stamps are ``round(t * 1e9)`` ns; a message's log time is its stamp (simulation
    time). Within a step the order is clock, state, reference, command, internals.

    :param metadata: MCAP metadata records to attach (see :func:`run_metadata`).
    """
    events: list[tuple[int, int, str, int]] = []  # (stamp ns, rank in the step, topic, sample index)
    for topic, trace in record.topics.items():
        events += [(seconds_to_ns(t), _rank(topic), topic, k) for k, t in enumerate(trace.t)]
    state = record.topics.get(signals.TOPIC_STATE)
    if state is not None:
        events += [(seconds_to_ns(t), _rank(signals.TOPIC_CLOCK), signals.TOPIC_CLOCK, k)
                   for k, t in enumerate(state.t)]
    events.sort()
    with BagWriter(path, compression=compression) as bag:
        for name, data in (metadata or {}).items():
            bag.add_metadata(name, data)
        for topic in sorted({e[2] for e in events}, key=lambda t: (_rank(t), t)):
            known = TOPICS.get(topic)
            bag.add_topic(topic, known.type_name if known else JOINT_STATE, known.qos if known else RELIABLE)
        for ns, _, topic, k in events:
            if topic == signals.TOPIC_CLOCK:
                msg: Any = clock(ns)
            else:
                trace = record.topics[topic]
                msg = joint_state(ns, trace.names, trace.values[k])
            bag.write(topic, serialize(msg), ns)


def _rank(topic: str) -> int:
    return STEP_ORDER.index(topic) if topic in STEP_ORDER else len(STEP_ORDER)


def read_run(path: str | os.PathLike[str]) -> RunRecord:
    """Read a run written by :func:`write_run` or recorded from ROS into a RunRecord.

    Every JointState topic becomes a trace (``t = stamp_ns * 1e-9``, columns named
    by the first message; later messages are matched by name). On a topic whose names
    its publisher chooses (the controller's internals: not one of
    :data:`hsv_ros.signals.SIGNALS`) a column a later message lacks is NaN there, and
    names the first message did not have are left out. The faults set at run
    time (``/hsv/faults``) are ``meta['fault_events']`` (:func:`refly_values`). ``meta`` holds the
    file's metadata records by name (except ``rosbag2``), plus ``parameters``
    (typed, see :func:`parameters_from_metadata`) and ``engine`` when recorded.

    :raises BagError: unreadable file, a message that cannot be decoded or lacks a signal.
    """
    builders: dict[str, TraceBuilder] = {}
    codecs: dict[str, JointStateCodec] = {}  # one a topic: each keeps its topic's layout (the fast path)
    with BagReader(path) as bag:
        topics = [t.topic for t in bag.topics.values() if t.type_name == JOINT_STATE]
        for message in in_log_time_order(list(bag.messages(topics, log_time_order=False))):
            codec = codecs.get(message.topic) or codecs.setdefault(message.topic, JointStateCodec())
            try:
                ns, names, values = codec.decode(message.data)
            except ValueError as exc:
                raise BagError(f'{bag.path}: {message.topic} message at log time {message.log_time_ns} ns is '
                               f'not a JointState ({exc})') from None
            builder = builders.get(message.topic)
            if builder is None:
                builder = builders[message.topic] = TraceBuilder(names)
            row: Sequence[float] = values
            if names != builder.names:
                try:
                    row = (signals.lookup(names, values, builder.names) if message.topic in signals.SIGNALS
                           else _by_name(names, values, builder.names))
                except signals.SignalError as exc:
                    raise BagError(f'{bag.path}: {message.topic} message at log time {message.log_time_ns} ns: '
                                   f'{exc}') from None
            builder.append(ns * 1e-9, row)
        faults = [t.topic for t in bag.topics.values() if t.topic == FAULTS.name and t.type_name == STRING_TYPE]
        events = ([auth.strip_code(deserialize_message(m.data, String).data) for m in bag.messages(faults)]
                  if faults else [])
        records = {name: data for name, data in bag.metadata.items() if name != 'rosbag2'}
    meta: dict[str, Any] = dict(records)
    meta['fault_events'] = events
    if PARAMETERS_RECORD in records:
        meta['parameters'] = parameters_from_metadata(records)
    if 'engine' in records.get(RUN_RECORD, {}):
        meta['engine'] = records[RUN_RECORD]['engine']
    return RunRecord({topic: b.build() for topic, b in builders.items()}, meta)


def _by_name(names: Sequence[str], values: Sequence[float], wanted: Sequence[str]) -> list[float]:
    """``wanted``'s values in a message of a topic whose names its publisher chooses: NaN for a name it lacks
    (the first of a name given twice).

    :raises SignalError: names and values of different lengths (not a sample).
    """
    if len(names) != len(values):
        raise signals.SignalError(f'{len(names)} names but {len(values)} values')
    index: dict[str, float] = {}
    for name, value in zip(names, values):
        index.setdefault(name, value)
    return [float(index.get(name, math.nan)) for name in wanted]


def decode_joint_state(path: str | os.PathLike[str], message: BagMessage) -> JointState:
    """The JointState a recorded message holds.

    :raises BagError: bytes that are not one, naming the file, the topic and the log time.
    """
    try:
        return deserialize_message(message.data, JointState)
    except Exception as exc:  # Fast CDR's exceptions reach Python as several types
        raise BagError(f'{path}: {message.topic} message at log time {message.log_time_ns} ns is not a '
                       f'JointState ({type(exc).__name__}: {exc})'.splitlines()[0]) from None


def run_metadata(values: Mapping[str, Any] | Config, engine: str, scenario: str,
                 foreign: Mapping[str, str] | None = None) -> dict[str, dict[str, str]]:
    """The metadata records a run file carries: ``hsv_run`` (how) and ``hsv_parameters`` (with what).

    ``hsv_parameters`` lists every parameter (``values`` over the defaults) the way
    the nodes declare them, keyed ``<node>.<name>`` (the common ``control_rate_hz``
    under each node); floats keep every digit (``repr``), booleans are ``true``/``false``.

    :param foreign: the suite roles a node of another make took (docs/interface.md), each with what is
        known of it: ``hsv_run`` says it under ``foreign.<node>`` (:func:`foreign_nodes`) and
        ``hsv_parameters`` has none of that role's parameters.
    """
    config = Config.of(values)
    run = {
        'scenario': scenario,
        'uncertainty_case': config.uncertainty_case,
        'engine': engine,
        'start_time': datetime.now(UTC).isoformat(timespec='seconds'),
        'hsv_ros_version': HSV_ROS_VERSION,
        'git_revision': git_revision(),
    }
    foreign = dict(foreign or {})
    run.update({f'{FOREIGN}.{node}': text for node, text in foreign.items()})
    parameters = {f'{node}.{spec.name}': value_text(getattr(config, spec.name)) for node in NODES
                  if node not in foreign for spec in config.specs_for(node)}
    return {RUN_RECORD: run, PARAMETERS_RECORD: parameters}


def foreign_nodes(meta: Mapping[str, Mapping[str, str]]) -> dict[str, str]:
    """The suite roles a node of another make took in a recorded run, and what is known of it (:func:`run_metadata`)."""
    prefix = FOREIGN + '.'
    return {key[len(prefix):]: text for key, text in meta.get(RUN_RECORD, {}).items() if key.startswith(prefix)}


def unknown_parameters_record(engine: str, why: str) -> dict[str, str]:
    """``hsv_run`` of a recording whose parameters the recorder could not read: how, and why not."""
    run = run_metadata({}, engine, '')[RUN_RECORD]
    return {**run, 'uncertainty_case': 'unknown', PARAMETERS_UNKNOWN: why}


def parameters_unknown(meta: Mapping[str, Mapping[str, str]]) -> str | None:
    """Why a file of an hsv_ros run has no ``hsv_parameters`` (:func:`unknown_parameters_record`), else ``None``."""
    if PARAMETERS_RECORD in meta:
        return None
    return meta.get(RUN_RECORD, {}).get(PARAMETERS_UNKNOWN)


def changes_record(lines: list[str]) -> dict[str, str]:
    """``hsv_parameter_changes``: ``count`` and one key per change in stamp order (``1``, ``2``, ...)."""
    return {'count': str(len(lines)), **{str(i): line for i, line in enumerate(lines, 1)}}


def _parse(spec: ParamSpec, text: str) -> Any:
    kind = type(spec.default)
    if kind is bool:
        if text.lower() not in ('true', 'false'):
            raise ValueError(f'parameter {spec.name}: {text!r} is not a boolean')
        return text.lower() == 'true'
    return kind(text)


def parameters_from_metadata(meta: Mapping[str, Mapping[str, str]]) -> dict[str, Any]:
    """Typed parameter values from a file's ``hsv_parameters`` record: the components' and those of the
    controller it flew (a plugin's own, where the plugin is installed); names this version does not know are
    left out.

    :raises ValueError: a value that does not parse as its parameter's type.
    """
    record = {key.rpartition('.')[2]: text for key, text in meta.get(PARAMETERS_RECORD, {}).items()}
    specs = known_specs()
    with contextlib.suppress(ValueError):  # a controller not installed here: its own parameters are left out
        specs.update({s.name: s for s in controller_table(record.get('controller', registry.DEFAULT))})
    return {name: _parse(specs[name], text) for name, text in record.items() if name in specs}


def refly_values(record: RunRecord) -> dict[str, Any]:
    """The parameter values that fly a recorded run again in any engine: its parameters with the faults set
    at run time scheduled at the stamps from which they acted (:func:`hsv_ros.environment.from_events`).

    :raises ValueError: a recorded fault line that is not one.
    """
    return {**record.meta.get('parameters', {}), **environment.from_events(record.meta.get('fault_events', []))}
