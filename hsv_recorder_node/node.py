"""hsv_recorder_node: record the hsv topics to a rosbag2-compatible MCAP file.

rosbag2 is not available as wheels, so this node does what ``ros2 bag record -s
mcap`` does for the topics of the suite (file layout: :mod:`hsv_ros.ros.bag`):

- raw (still serialized) subscriptions, RELIABLE with a deep history, so that
  lock-step runs lose nothing; a publisher offering BEST_EFFORT does not match. No executor
  takes from them: a steady timer (:data:`TAKE_PERIOD`) and :meth:`RecorderNode.close` take every
  message there is with the GID of the writer that sent it (:class:`~hsv_ros.ros.take.GidSubscription`),
  in the order they arrived, so a flood costs the recorder a take a message and never queues its timers;
- on the topics only the suite publishes (:data:`SUITE_SENT`) only the samples of the publishers the graph
  names as the suite's node are recorded (its GIDs, as said on ``/hsv/recorder/ready``); the others are
  counted with their sender (``not from a suite publisher``); unauthenticated, a sender the graph does not
  name yet is held up to :data:`HOLD_TIME` (docs/faults.md);
- a topic's channel is created at its first message, with the offered QoS and the
  type hash of the suite's own publishers of the topic's type
  (``get_publishers_info_by_topic``: the expected node first, any other publisher of
  that type if it is not there; the local .json hash if the graph does not know
  one); a publisher of another type never matches and is warned about once
  (:class:`~hsv_ros.ros.graph.GraphWatch`);
- a message bigger than any suite message (:data:`~hsv_ros.ros.inputs.MAX_MESSAGE_BYTES`)
  is not recorded but counted: one topic's garbage costs no other topic anything;
- in an authenticated run (``auth_key_file``, :mod:`hsv_ros.ros.auth`) a sample of a
  suite topic without the run's code, or with a wrong one, is not recorded but
  counted by reason (``hsv_recording``); recorded samples keep their codes (in
  ``header.frame_id``), and ``hsv_recording`` says ``authenticated: true``; its word
  on ``/hsv/recorder/ready`` carries a code too;
- ``log_time`` is the receive time on this node's clock (sim time with
  ``use_sim_time:=true``: the last ``/clock`` recorded, or the node's clock when
  ``/clock`` is not among the topics); ``publish_time`` is the receive time too: rclpy 7.1.6's
  EventsExecutor cannot call a callback with the message info that carries the
  source timestamp, and the sample's own time travels in its header anyway;
- on SIGINT/SIGTERM or :meth:`RecorderNode.close` it takes what DDS already
  delivered but no callback has handled yet, then finishes the file;
- how the run was made: unless its caller attaches the run's records (``metadata``
  file, :meth:`RecorderNode.add_metadata`), it reads the parameters of the plant,
  reference and controller through their parameter services once they are discovered
  (as ``ros2 param dump`` does) and writes the records ``hsv sil`` writes
  (:func:`hsv_ros.ros.run_bag.run_metadata`, engine ``nodes``), so ``hsv info`` and
  ``hsv replay --verify-controller`` work on any recording of a suite run. It
  subscribes once it has them (at most ``parameter_wait`` s later): a plant that waits
  for the recorder's subscription, as the launch file's does, is then still there to
  be asked (a short lock-step run is over in a fraction of a second). A request without
  an answer is sent again after :data:`READ_RETRY` s until the node answers or the file
  is closed; a node that never answered is named in ``hsv_run`` (``parameters_unknown``,
  :func:`~hsv_ros.ros.run_bag.unknown_parameters_record`) and in ``completeness``;
- the nodes' run-time parameter changes (``/hsv/parameter_changes``, one of the topics)
  are recorded like any message and listed at the end in ``hsv_parameter_changes``;
- once each of its subscriptions has matched the suite's publishers of its topic (by
  node name, whatever else publishes: :func:`~hsv_ros.ros.graph.suite_matches`), it
  says so on :data:`~hsv_ros.ros.topics.READY` with their GIDs, and again whenever they
  change (a new plant): a plant that waits for the recorder starts stepping only then,
  so the recording holds ``t = 0`` of every topic; in an authenticated run the word
  carries its code and is said again every :data:`~hsv_ros.ros.graph.WATCH_PERIOD`;
- ``hsv_recording`` at the end: per topic messages, stamps and missing stamps (from
  t = 0 to the last stamp of any recorded topic; in constant memory,
  :class:`~hsv_ros.stamp_set.StampSet`), stamps off the period grid and messages too
  big, and ``complete`` (``true`` when every stamp of the plant's run, t = 0 to its
  last state, is in every topic's recording); ``hsv_publishers``: every publisher
  seen on a recorded topic, foreign or restarted, with when it was seen;
- once a second, on ``/diagnostics`` (:mod:`hsv_ros.ros.diagnostics`), which it records too:
  messages recorded per second, messages refused (too big), the suite's publishers present,
  foreign publishers and the stamps missing so far (WARN for a refusal in the period, a
  missing publisher or a foreign one).

Parameters: ``output`` (file; default ``hsv_<UTC time>.mcap``), ``topics`` (default:
every topic of :data:`hsv_ros.ros.topics.TOPICS`), ``compression``
(``zstd``, ``lz4`` or ``none``).
"""
from __future__ import annotations

import math
import struct
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any, cast

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.client import Client
from rclpy.clock import Clock, ClockType, ROSClock
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rclpy.time import Time
from rclpy.timer import Timer
from std_msgs.msg import String

from hsv_ros.configuration import Config, base_specs_for, flies_the_filter, specs_for
from hsv_ros.control import registry
from hsv_ros.parameters import CONTROLLER, NODES, PLANT, REQUIRE_SETPOINT_AUTH, ConfigError, ParamSpec, read_yaml
from hsv_ros.ros import auth, graph, parameter_changes
from hsv_ros.ros.bag import BagError, BagWriter, type_hash
from hsv_ros.ros.diagnostics import Diagnostics, Health
from hsv_ros.ros.inputs import MALFORMED, MAX_MESSAGE_BYTES, TOO_BIG
from hsv_ros.ros.messages import message_class
from hsv_ros.ros.node_params import declare_authentication, declare_option, run, user_overrides
from hsv_ros.ros.run_bag import (
    AUTHENTICATED,
    CHANGES_RECORD,
    PARAMETERS_RECORD,
    PUBLISHERS_RECORD,
    RUN_RECORD,
    changes_record,
    parameters_from_metadata,
    run_metadata,
    unknown_parameters_record,
)
from hsv_ros.ros.spin import quiet_after_shutdown
from hsv_ros.ros.take import GidSubscription
from hsv_ros.ros.throttle import Throttled
from hsv_ros.ros.topics import (
    CLOCK,
    DIAGNOSTICS,
    FAULTS,
    NAVIGATION,
    OPTIONAL,
    PARAMETER_CHANGES,
    READY,
    RECORDING,
    SETPOINT,
    STATE,
    TOPICS,
)
from hsv_ros.ros.wire import checker
from hsv_ros.stamp_set import StampSet

NODE_NAME = 'hsv_recorder_node'
#: what the recorder declares (and ``auth_key_file``: :func:`~hsv_ros.ros.node_params.declare_authentication`)
PARAMETERS = ('output', 'topics', 'compression', 'metadata', 'parameter_wait')
READ_PERIOD = 0.1  #: s (steady clock) between looks for the suite's parameter services
#: s (steady clock) after which a parameter request without answer is sent again: a request that
#: reaches a service before its response writer has matched this client's reader is answered into
#: the void (the likely cause of the 1 launch in 6 of issue 18 whose file lacked the reference's
#: parameters; not reproduced here).
READ_RETRY = 0.5
MATCH_PERIOD = 0.02  #: s (steady clock) between looks at its matches until it has said it is ready
ENGINE = 'nodes'  #: ``hsv_run.engine`` of a recording whose parameters the recorder read itself
#: What a node in a suite role that serves none of the role's parameters told (any rclpy or rclcpp node answers
#: a request for parameters it has not declared, with no values).
#: Key of ``hsv_recording``: s of wall time (steady clock) from its subscriptions to the end of the file.
WALL_KEY = 'recorded_s'
#: s (steady clock) between two takes of every message DDS delivered (:meth:`RecorderNode._take`).
TAKE_PERIOD = 0.005
#: s between two looks at the graph for the sender of a message whose GID it has not seen on the topic yet.
SENDER_LOOK_PERIOD = 0.01
#: s an unauthenticated recorder holds the messages of a sender the graph does not name yet (its node's name
#: travels apart from its endpoints: a publisher that does not wait for the recorder's word is seen before it is
#: named), before it drops them as a stranger's.
HOLD_TIME = 2.0
FOREIGN_TOLD_NONE = 'told no parameters'
#: What one that serves none told, once ``parameter_wait`` is over (an rclcpp node with its parameter services off).
FOREIGN_NO_SERVICE = 'told no parameters (no parameter service)'


def _metadata_records(path: str) -> dict[str, dict[str, str]]:
    """Metadata records from a YAML file ``{name: {key: value}}``.

    :raises ConfigError: unreadable file or another layout, naming the file.
    """
    try:
        data = read_yaml(path)
    except ConfigError as exc:
        raise ConfigError(f'{NODE_NAME}: metadata file {exc}') from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise ConfigError(f'{NODE_NAME}: metadata file {path}: expected {{record name: {{key: value}}}}')
    return {str(name): {str(k): str(v) for k, v in record.items()} for name, record in data.items()}


#: Event topics whose messages carry the run's code in an authenticated run (the JointStates aside).
SIGNED_EVENTS = (FAULTS.name, PARAMETER_CHANGES.name)
#: Why a message was not recorded (besides :data:`~hsv_ros.ros.inputs.TOO_BIG`, :data:`~hsv_ros.ros.inputs.MALFORMED`
#: and the codes' reasons): a stamp no sample of the run can have (negative, off the period grid, past the
#: run's end: a foreign sample, :meth:`RecorderNode._foreign_stamp`).
FOREIGN_STAMP = 'stamp not of the run'
#: ... or a sender that is not the suite's publisher of the topic (:meth:`RecorderNode._from_suite`).
FOREIGN_SENDER = 'not from a suite publisher'
REASONS = (TOO_BIG, auth.UNAUTHENTICATED, auth.BAD_CODE, FOREIGN_SENDER, MALFORMED, FOREIGN_STAMP)
#: The topics whose samples only the suite's publishers send (their node names: :func:`hsv_ros.ros.graph.is_expected`);
#: a setpoint is anybody's (an operator's), /diagnostics every node's.
SUITE_SENT = frozenset({*graph.EXPECTED_PUBLISHER, *graph.SUITE_PUBLISHERS})


class RecorderNode(Node):
    """Subscribe to the configured topics and write every message to one MCAP file.

    :param kwargs: passed to :class:`rclpy.node.Node` (``context=``, ``parameter_overrides=``, ...).
    :raises ConfigError: a topic without a known type, a bad metadata file, an output not writable.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **user_overrides(NODE_NAME, PARAMETERS, kwargs))
        self._warnings = Throttled(self.get_logger())
        default_output = datetime.now(UTC).strftime('hsv_%Y%m%d_%H%M%S.mcap')
        output = self._declare('output', default_output, 'MCAP file to write (overwritten if it exists).')
        topics = self._declare('topics', list(TOPICS), 'Topics to record; each must be one of the hsv topics.')
        compression = self._declare('compression', 'zstd', 'Chunk compression: zstd, lz4 or none.')
        metadata = self._declare('metadata', '', 'YAML file of MCAP metadata records to attach '
                                 '({record name: {key: value}}), e.g. how the run was made; empty for none.')
        self._parameter_wait = float(self._declare(
            'parameter_wait', 10.0, 'Without metadata: s to wait for the parameters of the plant, reference and '
            'controller before recording (0: record at once; they are read when they come, asked again '
            f'every {READ_RETRY:g} s until they do).'))
        self.auth = declare_authentication(self)
        #: in an authenticated run, also a setpoint without the run's code is not recorded (the reference refuses it)
        self.require_setpoint_auth = bool(declare_option(self, REQUIRE_SETPOINT_AUTH))
        unknown = [t for t in topics if t not in TOPICS]
        if unknown:
            raise ConfigError(f'{NODE_NAME}: cannot record {", ".join(unknown)}: type unknown '
                              f'(known: {", ".join(TOPICS)})')
        records = _metadata_records(metadata) if metadata else {}
        try:
            self._bag = BagWriter(output, compression=compression)
        except BagError as exc:
            raise ConfigError(f'{NODE_NAME}: output: {exc}') from None
        self._closed = False
        try:
            self._build(topics, records)
        except Exception:
            # A signal shuts the context down under a constructor (rclpy's handler): the node is stopping,
            # and run() exits 0 for it, so the file must be finished as on any stop, with what the
            # subscriptions made so far already hold (tests/test_recorder_node.py).
            self._finish_unbuilt()
            raise

    def _build(self, topics: list[str], records: dict[str, dict[str, str]]) -> None:
        """The rest of the constructor, once the file is open."""
        self._topics = topics
        self._recording: dict[str, GidSubscription] = {}
        self._take_timer: Timer | None = None
        self._subscribed_at: float | None = None  # steady clock, s
        #: per topic, the GIDs of the publishers seen: the suite's (``True``) or another node's
        self._senders: dict[str, dict[str, bool]] = {topic: {} for topic in topics}
        self._sender_looks = dict.fromkeys(topics, -math.inf)  # when the graph was last looked at for a sender
        self._sender_nodes: dict[str, graph.Publisher] = {}  # every publisher seen with its node, by GID
        #: messages of senders not named yet (unauthenticated), by GID: since when, and (topic, bytes) in order
        self._held: dict[str, tuple[float, list[tuple[str, bytes]]]] = {}
        self._run_values: dict[str, Any] | None = None  # the run's parameters, once known
        self._final_of: dict[str, Any] | None = None  # the run's parameters whose last stamp is _final
        self._final = 0
        self._peer_values: dict[str, dict[str, Any] | None] = {}  # None: told none of the suite's parameters
        self._foreign: dict[str, str] = {}  # nodes of another make in a suite role, and what they told
        self._flown: str | None = None  # the controller the controller node flies, once it told
        #: the request in flight per node, when it was sent and the names it asks
        self._queries: dict[str, tuple[Future, float, list[str]]] = {}
        self._asked = dict.fromkeys(NODES, 0)
        self._unknown_why = ''  # who never answered, once the file must say so
        self._changes: list[str] = []  # the recorded parameter changes, as hsv_parameter_changes lines
        self._attached: set[str] = set()  # names of the metadata records written so far
        self._param_clients: dict[str, Client] = {}
        self._read_timer = None
        self._read_deadline = time.monotonic() + self._parameter_wait
        self._counts = dict.fromkeys(topics, 0)
        self._stamps = {topic: StampSet(Config().control_period_ns) for topic in topics}  # again at _subscribe
        #: messages not recorded, per topic and reason (:data:`REASONS`)
        self.dropped = {topic: dict.fromkeys(REASONS, 0) for topic in topics}
        #: messages not recorded per topic and reason, by the GID of the publisher that sent each
        self._senders_dropped: dict[tuple[str, str], dict[str, int]] = {}
        self._checks = {topic: checker(TOPICS[topic].type_name) for topic in topics}
        self._periodic = {t for t in topics if t in graph.EXPECTED_PUBLISHER}  # /clock and the JointStates
        self._checked_topics = {t for t in topics if t in graph.EXPECTED_PUBLISHER and t != CLOCK.name}
        self._first_look = time.monotonic()
        self._seen: dict[tuple[str, graph.Publisher], list[float]] = {}  # first and last look, s since start
        self.graph = graph.GraphWatch(self, topics, on_look=self._looked)
        self._taps: dict[str, list[Callable[[bytes], None]]] = {topic: [] for topic in topics}
        self._sim_ns: int | None = None  # stamp of the last recorded /clock
        self._ros_clock = cast(ROSClock, self.get_clock())  # a node's clock is a ROSClock
        self._on_sim_time = self._ros_clock.ros_time_is_active
        self._clock_recorded = CLOCK.name in topics
        self._drives_clock = self._clock_recorded and self._take_over_time_source()
        self._ready_pub = self.create_publisher(String, READY.name, READY.qos)
        self._announced: dict[str, set[str]] | None = None
        self._announced_held: int | None = None
        self._holds: int | None = None  # steps of the lock-step run whose every stamp it holds, once it does
        self._match_timer = self._steady_timer(MATCH_PERIOD, self._announce)
        self._diagnostics = Diagnostics(self, topics, self._health, 'messages')
        for name, data in records.items():
            self.add_metadata(name, data)
        if self._run_values is None:
            self._param_clients = {node: self.create_client(GetParameters, f'/{node}/get_parameters')
                                   for node in NODES}
            self._read_timer = self._steady_timer(READ_PERIOD, self._read_parameters)
            if self._parameter_wait > 0:
                self.get_logger().info(f'recording to {self._bag.path} once {", ".join(NODES)} have told '
                                       f'their parameters (at most {self._parameter_wait:g} s)')
            else:
                self._subscribe()

    def _finish_unbuilt(self) -> None:
        """Finish the file of a node whose construction failed after the file was opened."""
        if hasattr(self, '_diagnostics'):  # every part close() undoes exists
            self.close()
        elif not self._closed:
            self._closed = True
            self._bag.close()

    def _subscribe(self) -> None:
        """Start recording (once)."""
        if self._recording or self._closed:
            return
        rate = Config.of({'control_rate_hz': self._run_values['control_rate_hz']} if self._run_values
                         and 'control_rate_hz' in self._run_values else {})
        self._stamps = {topic: StampSet(rate.control_period_ns) for topic in self._topics}  # on the run's period
        for topic in self._topics:  # one by one: those made before a failure are closed by close()
            self._recording[topic] = GidSubscription(self, message_class(TOPICS[topic].type_name), topic, RECORDING)
        self._take_timer = self._steady_timer(TAKE_PERIOD, self._take)
        self._subscribed_at = time.monotonic()
        self.get_logger().info(f'recording {len(self._topics)} topics to {self._bag.path}')

    def _declare(self, name: str, default: Any, description: str) -> Any:
        descriptor = ParameterDescriptor(description=description, read_only=True)
        try:
            return self.declare_parameter(name, default, descriptor).value
        except ParameterException as exc:
            raise ConfigError(f'{NODE_NAME}: {name}: {exc}') from None

    @property
    def output(self) -> str:
        """The file being written."""
        return str(self._bag.path)

    @property
    def refused(self) -> dict[str, int]:
        """Messages not recorded, by reason (for /diagnostics)."""
        return {reason: sum(counts[reason] for counts in self.dropped.values()) for reason in REASONS}

    def _health(self, _dt: float) -> Health:
        health = Health(sum(self._counts.values()), {'recording': 'yes' if self._recording else 'not yet',
                                                     'output': self._bag.path})
        lost = {t: n for t, n in self.gaps().items() if n}
        health.values['stamps missing'] = ', '.join(f'{t}: {n}' for t, n in lost.items()) or 'none'
        return health

    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded so far, per topic."""
        return dict(self._counts)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Attach an MCAP metadata record (e.g. :func:`hsv_ros.ros.run_bag.run_metadata`); on disk at once.

        The run's ``hsv_parameters`` record given here replaces reading the nodes' parameters.
        """
        self._bag.add_metadata(name, data)
        self._attached.add(name)
        if name == PARAMETERS_RECORD:
            self._run_values = parameters_from_metadata({name: data})
            self._stop_reading()
            self._subscribe()

    def _stop_reading(self) -> None:
        if self._read_timer is not None:
            self.destroy_timer(self._read_timer)
            self._read_timer = None
        for client in self._param_clients.values():
            self.destroy_client(client)
        self._param_clients = {}
        self._queries = {}

    def _unanswered(self) -> str:
        """Which suite nodes have not told their parameters, and how often they were asked."""
        return '; '.join(f'{node} (asked {self._asked[node]} times)' if self._asked[node]
                         else f'{node} (no parameter service seen)' for node in NODES if node not in self._peer_values)

    def _read_parameters(self) -> None:
        """Ask every discovered suite node for its parameters, again every :data:`READ_RETRY` s until it
        answers; write the records when all answered. Past ``parameter_wait`` it records anyway and keeps asking.

        Answers are taken here, from the futures, never in a future's done callback: rclpy 7.1's EventsExecutor
        kills the process (SIGSEGV) when such a callback raises with one node on the executor (ros2/rclpy#1641,
        which a foreign controller's answer once triggered here; tests/test_foreign_node.py).
        """
        now = time.monotonic()
        for node, (future, _sent, names) in list(self._queries.items()):
            if future.done():
                del self._queries[node]
                self._got_parameters(node, future, names)
        if now > self._read_deadline:  # a node in its role that serves no parameters at all tells none
            present = set(self.get_node_names())
            for node, client in self._param_clients.items():
                if node not in self._peer_values and node in present and not client.service_is_ready():
                    self._peer_values[node] = None
                    self._foreign[node] = FOREIGN_NO_SERVICE
        if self._run_values is None and len(self._peer_values) == len(NODES):
            self._write_run_records()
        if self._read_timer is None:
            return  # the records are written
        if not self._recording and now > self._read_deadline:
            self.get_logger().warning(f'no parameters from {self._unanswered()} after {self._parameter_wait:g} s: '
                                      'recording without them for now, still asking')
            self._subscribe()
        for node, client in self._param_clients.items():
            query = self._queries.get(node)
            if node in self._peer_values or (query is not None and now - query[1] < READ_RETRY) \
                    or not client.service_is_ready():
                continue
            if query is not None:
                client.remove_pending_request(query[0])  # its answer is lost: ask again
            names = [spec.name for spec in self._asked_specs(node)]
            self._queries[node] = (client.call_async(GetParameters.Request(names=names)), now, names)
            self._asked[node] += 1

    def _got_parameters(self, node: str, future: Future, names: list[str]) -> None:
        """Keep a node's answer: its values of the suite's parameters of its role, or ``None`` when it told
        none of them (a node of another make under the role's name: its answer has no value, or one
        not set, :data:`FOREIGN_TOLD_NONE`) or one that is not a value the suite takes (named). A controller
        node's first answer says which controller it flies (:meth:`_asked_specs`)."""
        if future.cancelled() or future.exception() is not None:
            return  # the node went away meanwhile: ask again when it comes
        answer = list(future.result().values)
        if len(answer) != len(names) or any(v.type == ParameterType.PARAMETER_NOT_SET for v in answer):
            self._peer_values[node] = None
            self._foreign[node] = FOREIGN_TOLD_NONE
            return
        if node == CONTROLLER and self._flown is None:  # its answer to "which controller?"
            flown = parameter_value_to_python(answer[0])
            if not isinstance(flown, str):
                self._peer_values[node] = None
                self._foreign[node] = f'told controller {flown!r}'[:200]
            else:
                self._flown = flown  # asked again at the next look, for that controller's own parameters
            return
        values = {}
        for spec, value in zip(self._asked_specs(node), answer):
            try:
                values[spec.name] = spec.validate(parameter_value_to_python(value))
            except ValueError as exc:
                self._peer_values[node] = None
                self._foreign[node] = f'told {spec.name} {exc}'[:200]
                return
        self._peer_values[node] = values

    def _asked_specs(self, node: str) -> list[ParamSpec]:
        """What to ask ``node``: the parameters of its role; a controller node is first asked which controller
        it flies (a node answers nothing when asked for one name it lacks, and the tables differ), then that
        controller's table, or the parameters every controller node has where this process cannot load it."""
        if node != CONTROLLER:
            return specs_for(node)
        if self._flown is None:
            return [registry.PARAMETERS[0]]
        try:
            return specs_for(node, self._flown)
        except ValueError:
            return base_specs_for(node)

    def _write_run_records(self) -> None:
        """``hsv_run`` and ``hsv_parameters`` from what the nodes told (:func:`~hsv_ros.ros.run_bag.run_metadata`):
        the parameters of the suite's nodes, and for a node of another make in a suite role what it is
        (its publishers' GIDs and what it told). Without the plant's the run's length is unknown: none."""
        told = {node: values for node, values in self._peer_values.items() if values is not None}
        if PLANT not in told:  # a plant of another make: the recording cannot say what the run was
            self._unknown_why = f'{PLANT} {self._foreign[PLANT]}'
            self._stop_reading()
            self.add_metadata(RUN_RECORD, unknown_parameters_record(ENGINE, self._unknown_why))
            self._subscribe()
            return
        values = {k: v for node in NODES if node in told for k, v in told[node].items()}
        rates = {node: told[node]['control_rate_hz'] for node in told}
        if len(set(rates.values())) > 1:
            self.get_logger().warning('the nodes run at different control rates: '
                                      + ', '.join(f'{n} {r:g} Hz' for n, r in rates.items()))
        foreign = {node: self._foreign_line(node) for node in self._foreign}
        try:
            records = run_metadata(values, ENGINE, '', foreign=foreign)
        except ConfigError as exc:  # e.g. a plugin controller this process cannot load: the run stays unknown
            self._unknown_why = f'the told parameters make no run here: {exc}'[:300]
            self._stop_reading()
            self.add_metadata(RUN_RECORD, unknown_parameters_record(ENGINE, self._unknown_why))
            self._subscribe()
            return
        for name, data in records.items():
            self.add_metadata(name, data)
        others = f'; foreign: {"; ".join(f"{n} {t}" for n, t in foreign.items())}' if foreign else ''
        self.get_logger().info(f'run parameters read from {", ".join(told)}: {values["uncertainty_case"]}, '
                               f'{values["duration"]:g} s{others}')

    def _foreign_line(self, node: str) -> str:
        """What the file says of a node of another make in a suite role: what it told, its publishers' GIDs."""
        gids = [f'{topic} gid {pub.gid}' for topic, owner in graph.EXPECTED_PUBLISHER.items() if owner == node
                for pub in graph.publishers(self, topic) if pub.node.rsplit('/', 1)[-1] == node]
        return self._foreign[node] + (f'; publishes {", ".join(gids)}' if gids else '')

    @property
    def recording(self) -> bool:
        """Subscribed to its topics (once it has the run's parameters, or gave up waiting for them)."""
        return bool(self._recording)

    def _announce(self) -> None:
        """Say on :data:`READY` which suite publishers every recording subscription has matched, when that
        changes (then look again only as often as the graph watch does)."""
        matches = {}
        for topic, subscription in self._recording.items():
            if topic in graph.EXPECTED_PUBLISHER:
                gids = graph.suite_matches(self, subscription)
                if gids is None:
                    if topic in OPTIONAL and not graph.has_expected(self, topic):
                        continue  # the truth without a sensor model: nobody publishes it (a plant that does asks)
                    return
                matches[topic] = gids
                self._senders[topic].update(dict.fromkeys(gids, True))
        held = self._held_steps()
        if not self._recording or (matches == self._announced and held == self._announced_held and self.auth is None):
            return  # authenticated, it says it again at every look: a forged word may have hidden the last one
        if self._announced is None:
            self.destroy_timer(self._match_timer)
            self._match_timer = self._steady_timer(graph.WATCH_PERIOD, self._announce)
            self.get_logger().info(f'matched the suite publishers of {", ".join(matches) or "no topic"}')
        self._announced, self._announced_held = matches, held
        text = graph.announcement(matches, held)
        self._ready_pub.publish(String(data=text if self.auth is None else self.auth.sign_text(READY.name, text)))

    def _steady_timer(self, period: float, callback: Callable[[], None]) -> Timer:
        return self.create_timer(period, quiet_after_shutdown(self.context, callback),
                                 clock=Clock(clock_type=ClockType.STEADY_TIME))

    def records(self, topic: str) -> bool:
        """``topic`` is one of the recorded topics."""
        return topic in self._counts

    def tap(self, topic: str, sink: Callable[[bytes], None]) -> None:
        """Also hand every recorded message of ``topic`` (its CDR bytes) to ``sink``, once written.

        A node in the same process that needs the samples takes them here instead of
        subscribing a second time (:func:`hsv_sil.inproc.run_inproc`).

        :raises ValueError: a topic that is not recorded.
        """
        if topic not in self._counts:
            raise ValueError(f'{NODE_NAME}: cannot tap {topic}: not recorded')
        self._taps[topic].append(sink)

    def _take_over_time_source(self) -> bool:
        """Set this node's clock from the ``/clock`` messages it records; ``True`` if it does.

        rclpy's time source subscribes to ``/clock`` a second time only to set that clock:
        a BEST_EFFORT subscription with a Python message and callback per tick, about a
        third of what recording a lock-step period costs in process (measured: 60 of 128 us
        a period over not recording, on a slow phase of the development VM). Detaching it
        leaves its ``use_sim_time`` handling in place. Falls back to rclpy's when its
        internals are not as expected.
        """
        detach = getattr(getattr(self, '_time_source', None), 'detach_node', None)
        if not callable(detach):
            return False
        detach()
        return True

    def _now(self) -> int:
        """Log time of a message received now (ns).

        With ``/clock`` recorded: on sim time the last ``/clock`` recorded (what this
        node's clock says, without asking rclpy per message), otherwise the system clock,
        which is what rclpy's ROS clock reads without sim time; a change of
        ``use_sim_time`` takes effect at the next ``/clock``. Without it: this node's clock.
        """
        if not self._clock_recorded:
            return self._ros_clock.now().nanoseconds
        if not self._on_sim_time:
            return time.time_ns()
        return self._ros_clock.now().nanoseconds if self._sim_ns is None else self._sim_ns

    def _tick(self, stamp_ns: int) -> None:
        """A recorded ``/clock``: the sim time from now on (and this node's clock, if it drives it)."""
        self._sim_ns = stamp_ns
        self._on_sim_time = self._ros_clock.ros_time_is_active
        if self._drives_clock and self._on_sim_time:
            self._ros_clock.set_ros_time_override(Time(nanoseconds=stamp_ns, clock_type=ClockType.ROS_TIME))

    def _looked(self, topic: str, pubs: list[graph.Publisher]) -> None:
        """Note when each publisher of a recorded topic was seen (for ``hsv_publishers``)."""
        now = time.monotonic() - self._first_look
        for pub in pubs:
            self._seen.setdefault((topic, pub), [now, now])[1] = now
            if not graph.unresolved(pub):
                self._sender_nodes[pub.gid] = pub
                self._senders[topic].setdefault(pub.gid, graph.is_expected(topic, pub))

    def _take(self, limit: int | None = None) -> None:
        """Take every message DDS has delivered on the recorded topics, in the order they arrived (their receive
        times), each with its sender's GID (:class:`~hsv_ros.ros.take.GidSubscription`), and record those that
        are the suite's (:meth:`_receive`). At most ``limit`` a topic (at close: a publisher that goes on
        flooding a topic must not keep the file open)."""
        taken: list[tuple[int, int, str, bytes, str]] = []
        for topic, subscription in self._recording.items():
            for _ in range(RECORDING.depth if limit is None else limit):
                message = subscription.take()
                if message is None:
                    break
                received_ns, data, gid = message
                taken.append((received_ns, len(taken), topic, data, gid))
        taken.sort()
        self._held_senders(final=limit is not None)
        for _received, _order, topic, data, gid in taken:
            self._receive(topic, data, gid)
        if limit is not None:
            self._held_senders(final=True)
        elif taken and self._holds is None and self._announced is not None and self._held_steps() is not None:
            self._announce()  # at once: the plant waits for this word to end its process

    def _held_steps(self) -> int | None:
        """The steps of a lock-step run of which this recording holds every stamp on every periodic topic
        (:meth:`_completeness`), once it does; ``None`` before, and in a free run, where a command may be
        missing by the run's own account (late), not lost."""
        if self._holds is None and self._run_values is not None and self._run_values.get('lockstep', True):
            states = self._stamps.get(STATE.name)
            if states is not None and states.distinct and states.last * states.period_ns == self._final_ns() \
                    and self._completeness(self.gaps())[0]:
                self._holds = self._final_ns() // states.period_ns + 1
        return self._holds

    def _from_suite(self, topic: str, gid: str) -> bool | None:
        """Whether the publisher ``gid`` of ``topic`` is the suite's (:func:`hsv_ros.ros.graph.is_expected`: its
        node name and the topic's type); ``None`` while the graph does not know its node (looked at again at
        most every :data:`SENDER_LOOK_PERIOD`, while the context is up: after a signal it cannot be asked)."""
        verdict = self._senders[topic].get(gid)
        if verdict is None:
            self._look_for_senders(topic)
            verdict = self._senders[topic].get(gid)
        return verdict

    def _look_for_senders(self, topic: str) -> None:
        """Look at the publishers of ``topic`` (at most every :data:`SENDER_LOOK_PERIOD`, while the context is up)."""
        now = time.monotonic()
        if now - self._sender_looks[topic] >= SENDER_LOOK_PERIOD and self.context.ok():
            self._sender_looks[topic] = now
            self._looked(topic, graph.publishers(self, topic))

    def _receive(self, topic: str, data: bytes, gid: str) -> None:
        """Record a message of ``topic`` from the publisher ``gid`` once it is one: not too big, with the run's
        code (authenticated, a suite topic; a setpoint with a wrong one, or without one when
        ``require_setpoint_auth``), from the suite's publisher of the topic (:data:`SUITE_SENT`; one the graph
        does not know yet counts as one only in an authenticated run, where its code says it, or once the graph
        cannot be asked: after a signal, the last messages of a sender never seen), of the topic's
        type (:mod:`hsv_ros.ros.wire`; the bytes after its end are not recorded), with a stamp of the run
        (:meth:`_foreign_stamp`)."""
        if len(data) > MAX_MESSAGE_BYTES:
            self._drop(topic, TOO_BIG, f'a message of {len(data)} bytes, more than a suite message has '
                                       f'({MAX_MESSAGE_BYTES})', gid)
            return
        if self.auth is not None and topic in self._checked_topics:
            signer = self.auth.signer(topic)
            made = signer.made(data)
            if made is not None:  # a node of this process made it (in-process runs): the suite's codec made these
                # bytes (authentic, a JointState to its last byte) and says their stamp; who sent them is still asked
                if not self._foreign_sender(topic, gid, data) and self._of_the_run(topic, made[0], gid):
                    self._record(topic, data)
                return
            reason = signer.check(data)
            if reason is not None:
                self._drop(topic, reason, f'a message {reason} (not from a node of this run)', gid)
                return
        if self.auth is not None and topic == SETPOINT.name:
            reason = self.auth.check(topic, data)
            if reason == auth.BAD_CODE or (reason is not None and self.require_setpoint_auth):
                self._drop(topic, reason, f'a setpoint {reason} (the reference refuses it)', gid)
                return
        if self.auth is None and self._foreign_sender(topic, gid, data):
            return
        try:
            end = self._checks[topic](data)
            change = parameter_changes.decode(data) if topic == PARAMETER_CHANGES.name else None
        except ValueError as exc:
            self._drop(topic, MALFORMED, str(exc), gid)
            return
        if end < len(data):  # what rclpy's publishers send beyond the message (wire.py): rosbags refuses it
            data = data[:end]
        if self.auth is not None and topic in SIGNED_EVENTS:
            reason = self._unsigned_event(topic, data)
            if reason is not None:
                self._drop(topic, reason, f'a message {reason} (not from a node of this run)', gid)
                return
        if self.auth is not None and self._foreign_sender(topic, gid, data):  # after its code: the reason refused
            return
        if topic not in (DIAGNOSTICS.name, FAULTS.name):  # a sim-time stamp first
            sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
            if not self._of_the_run(topic, sec * 1_000_000_000 + nanosec, gid):
                return
        if change is not None:
            self._changes.append(str(change))
        self._record(topic, data)

    def _of_the_run(self, topic: str, stamp_ns: int, gid: str) -> bool:
        """Whether ``stamp_ns`` may be a stamp of the run on ``topic`` (:meth:`_foreign_stamp`: else dropped); if so,
        counted among the topic's stamps (a ``/clock`` tick also moves the sim time)."""
        if topic in self._periodic:
            why = self._foreign_stamp(topic, stamp_ns)
            if why is not None:
                self._drop(topic, FOREIGN_STAMP, why, gid)
                return False
        self._stamps[topic].add(stamp_ns)
        if topic == CLOCK.name:
            self._tick(stamp_ns)
        return True

    def _record(self, topic: str, data: bytes) -> None:
        """Write a message that passed every check to the file, and give it to the taps (a collector in process)."""
        if self._counts[topic] == 0:
            self._add_topic(topic)
        self._bag.write(topic, data, self._now())
        self._counts[topic] += 1
        for sink in self._taps[topic]:
            sink(data)

    def _foreign_sender(self, topic: str, gid: str, data: bytes) -> bool:
        """Drop (and say ``True``) a message of a topic of :data:`SUITE_SENT` from a publisher that is not the suite's;
        in an unauthenticated run hold one from a publisher the graph does not name yet (:meth:`_held_senders`)."""
        if topic not in SUITE_SENT:
            return False
        suite = self._from_suite(topic, gid)
        if suite or (suite is None and (self.auth is not None or not self.context.ok())):
            return False
        if suite is None:
            held = self._held.setdefault(gid, (time.monotonic(), []))[1]
            if len(held) < RECORDING.depth:
                held.append((topic, data))
                return True
        self._drop(topic, FOREIGN_SENDER, f'a message from {self._sender(topic, gid)}', gid)
        return True

    def _held_senders(self, final: bool = False) -> None:
        """Record or drop the held messages of senders the graph names now (:meth:`_from_suite`); drop those of a
        sender still not named after :data:`HOLD_TIME`. ``final``: the file ends; after a signal, when the graph
        cannot be asked, record what is still held (a sender never named)."""
        for gid, (since, held) in list(self._held.items()):
            topic = held[0][0]
            suite = self._from_suite(topic, gid)
            if suite is None and not final and time.monotonic() - since < HOLD_TIME:
                continue
            del self._held[gid]
            for topic, data in held:
                if suite or (suite is None and final and not self.context.ok()):
                    self._receive(topic, data, gid)
                else:
                    self._drop(topic, FOREIGN_SENDER, f'a message from {self._sender(topic, gid)}', gid)

    def _foreign_stamp(self, topic: str, stamp_ns: int) -> str | None:
        """Why ``stamp_ns`` is no stamp of the run on periodic ``topic``, else ``None``.

        A stranger under a suite node's name passes the sender check (:meth:`_from_suite`), and ``/clock``
        carries no code even in an authenticated run; but every sample of the run has a stamp ``k T``
        from 0 to the run's last (once the run's parameters are known). A stamp that is not one of those
        is a stranger's: it would otherwise stretch the stamp range (a complete recording taken for one
        with thousands of stamps missing) or move the log time.
        Nothing more can be said of a stamp: the writers re-send what a stalled recorder missed in any
        order across topics, and a free run may drop samples (the stamp after a gap is the run's).
        """
        period = self._stamps[topic].period_ns
        if stamp_ns < 0 or stamp_ns % period:
            return f'stamp {stamp_ns} ns is off the {period} ns grid of the run'
        if self._run_values is not None:
            final = self._final_ns()
            if stamp_ns > final:
                return f'stamp {stamp_ns} ns is past the run\'s last ({final} ns)'
        return None

    def _final_ns(self) -> int:
        """Stamp of the run's last state (its parameters known), worked out once per set of them: a Config
        per message was two thirds of a recorded period (bench/budget.py, issue 33)."""
        assert self._run_values is not None
        if self._final_of is not self._run_values:
            run = Config.of({name: self._run_values[name] for name in ('duration', 'control_rate_hz')
                             if name in self._run_values})
            self._final_of, self._final = self._run_values, (run.step_count - 1) * run.control_period_ns
        return self._final

    def _drop(self, topic: str, reason: str, why: str, gid: str) -> None:
        """Count a message of ``topic`` from publisher ``gid`` not recorded for ``reason``, and warn (throttled)."""
        self.dropped[topic][reason] += 1
        if gid not in self._sender_nodes:
            self._look_for_senders(topic)  # to name it (its node) while it is there
        by_sender = self._senders_dropped.setdefault((topic, reason), {})
        by_sender[gid] = by_sender.get(gid, 0) + 1
        self._warnings.warning((topic, reason), f'{topic}: {why}; not recorded')

    def _sender(self, topic: str, gid: str) -> str:
        """A publisher of ``topic`` as the graph showed it (node, GID, type), or its GID alone."""
        known = self._sender_nodes.get(gid)
        return str(known) if known is not None else f'gid {gid} (node not known)'

    def _unsigned_event(self, topic: str, data: bytes) -> str | None:
        """Why a serialized event of :data:`SIGNED_EVENTS` lacks the run's code, else ``None``: the plant's
        word on a fault it injected (:meth:`Authenticator.sign_text`), a node's parameter change
        (:func:`hsv_ros.ros.parameter_changes.sign`); one that cannot be read has none."""
        assert self.auth is not None
        try:
            if topic == FAULTS.name:
                return self.auth.open_text(topic, deserialize_message(data, String).data)[1]
            return parameter_changes.check(parameter_changes.event(data), self.auth.signer(topic))
        except Exception:  # Fast CDR's exceptions reach Python as several types
            return auth.UNAUTHENTICATED

    def gaps(self) -> dict[str, int]:
        """Stamps missing per periodic topic, from t = 0 to the last stamp of any of them.

        In lock-step every topic has one message per step, so any missing stamp is a lost
        message; in free-run one of ``/hsv/state`` is a drop, one of ``/hsv/actuator_cmd``
        may also be a command the controller did not send in time. ``/hsv/setpoint`` is
        not periodic: never missing.
        """
        periodic = {t: s for t, s in self._stamps.items()
                    if t in graph.EXPECTED_PUBLISHER and not (t in OPTIONAL and not s.distinct)}
        last = max((s.last for s in periodic.values()), default=-1)
        return {topic: stamps.missing(last) if topic in periodic else 0 for topic, stamps in self._stamps.items()}

    def _add_topic(self, topic: str) -> None:
        """The channel of ``topic``: type hash and QoS of the suite's publisher of its type."""
        type_name = TOPICS[topic].type_name
        # After SIGINT (the context gone) the graph cannot be asked: the local hash, no offered QoS.
        infos = [p for p in self.get_publishers_info_by_topic(topic) if p.topic_type == type_name] \
            if self.context.ok() else []
        want = graph.EXPECTED_PUBLISHER.get(topic)
        infos = [p for p in infos if p.node_name == want] or infos
        local = type_hash(type_name)
        hashes = {str(p.topic_type_hash) for p in infos}
        self._bag.add_topic(topic, type_name, [p.qos_profile for p in infos], local if local in hashes or not hashes
                            else next(iter(sorted(hashes))))

    def close(self) -> None:
        """Record what DDS already delivered, stop subscribing and finish the file. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._take_timer is not None:
            self.destroy_timer(self._take_timer)
        # Taking works after the context shut down (SIGINT), when no executor spins any more.
        self._take(limit=RECORDING.depth)
        for subscription in self._recording.values():
            subscription.destroy()
        self._recording = {}
        if self._run_values is None and self._param_clients:
            self._unknown_why = f'no answer from {self._unanswered()} within the recording'
            if RUN_RECORD not in self._attached:  # a caller's own record says how the run was made
                self._bag.add_metadata(RUN_RECORD, unknown_parameters_record(ENGINE, self._unknown_why))
        self._stop_reading()
        self.destroy_timer(self._match_timer)
        self._diagnostics.destroy()
        if self.context.ok():
            self.graph.check()
        self.graph.destroy()
        gaps = self.gaps()
        complete, why = self._completeness(gaps)
        self._bag.add_metadata('hsv_recording', {
            **{topic: self._statistics(topic, gaps[topic]) for topic in self._counts},
            'complete': 'true' if complete else 'false', 'completeness': why,
            WALL_KEY: '' if self._subscribed_at is None else f'{time.monotonic() - self._subscribed_at:.3f}',
            AUTHENTICATED: 'true' if self.auth is not None else 'false'})
        self._bag.add_metadata(PUBLISHERS_RECORD, self._publisher_lines())
        if PARAMETER_CHANGES.name in self._counts:
            self._bag.add_metadata(CHANGES_RECORD, changes_record(self._changes))
        self._bag.close()
        # After SIGINT the context (and with it /rosout) is gone: then say it on the console only.
        logger = self.get_logger() if self.context.ok() else rclpy.logging.get_logger(f'{NODE_NAME}.console')
        logger.info(f'wrote {sum(self._counts.values())} messages to {self._bag.path}')
        lost = {t: n for t, n in gaps.items() if n}
        if lost:
            logger.warning('stamps missing (dropped or never sent): '
                           + ', '.join(f'{t}: {n}' for t, n in lost.items()))
        if not complete:
            logger.warning(f'recording incomplete: {why}')

    def _completeness(self, gaps: dict[str, int]) -> tuple[bool, str]:
        """Whether every stamp of the run, t = 0 to the plant's last state, is in every recorded topic."""
        if self._run_values is None:
            return False, f'run parameters unknown ({self._unknown_why or "the recording ended before they came"})'
        run = Config.of({name: self._run_values[name] for name in ('duration', 'control_rate_hz')
                         if name in self._run_values})
        steps = run.step_count
        final_ns = (steps - 1) * run.control_period_ns
        for topic, stamps in self._stamps.items():
            # not periodic (setpoints, parameter changes, /diagnostics, /hsv/faults), or the truth of a run
            # without a sensor model; the estimate of a run that flies the navigation filter must be there
            required = topic == NAVIGATION.name and flies_the_filter(self._run_values)
            absent = topic in OPTIONAL and not stamps.distinct and not required
            if absent or (topic not in graph.EXPECTED_PUBLISHER and topic not in OPTIONAL):
                continue
            if not stamps.distinct:
                return False, f'{topic}: nothing recorded'
            first, last = stamps.first * stamps.period_ns, stamps.last * stamps.period_ns
            if first != 0 or last != final_ns or gaps[topic]:
                return False, (f'{topic}: stamps {first * 1e-9:g} to {last * 1e-9:g} s with {gaps[topic]} missing, '
                               f'expected 0 to {final_ns * 1e-9:g} s ({steps} steps)')
        return True, f'every topic holds all {steps} steps'

    def _statistics(self, topic: str, missing: int) -> str:
        stamps = self._stamps[topic]
        line = f'{self._counts[topic]} messages, {stamps.distinct} stamps, {missing} missing'
        if stamps.off_grid:
            line += f', {stamps.off_grid} off the {stamps.period_ns} ns grid'
        for reason, count in self.dropped[topic].items():
            if count:
                senders = sorted(self._senders_dropped.get((topic, reason), {}).items(), key=lambda item: -item[1])
                line += f', {count} {reason} (not recorded; from ' + ', '.join(
                    f'{self._sender(topic, gid)}: {n}' for gid, n in senders) + ')'
        return line

    def _publisher_lines(self) -> dict[str, str]:
        """Every publisher seen per recorded topic: node, GID, type, foreign or not, when (s after start)."""
        out: dict[str, list[str]] = {}
        for (topic, pub), (first, last) in sorted(self._seen.items(), key=lambda item: item[1][0]):
            flag = '' if graph.is_expected(topic, pub) else ' [foreign]'
            out.setdefault(topic, []).append(f'{pub}{flag} seen {first:.2f}-{last:.2f} s')
        return {topic: '; '.join(lines) for topic, lines in out.items()}

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Record until SIGINT or SIGTERM, then finish the file (exit 0); exit 2 on a bad parameter.

    The signal handling is that of every hsv node (:func:`hsv_ros.ros.node_params.run`):
    SIGINT ends the spin at a safe point, never inside a subscription callback.
    """
    return run(RecorderNode, args)


if __name__ == '__main__':
    sys.exit(main())
