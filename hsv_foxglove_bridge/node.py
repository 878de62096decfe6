"""``hsv_foxglove_bridge``: the suite's topics, live, over the Foxglove WebSocket protocol.

Serves every topic of :data:`hsv_ros.ros.topics.TOPICS` (``/clock`` and ``/diagnostics``
included) on ``ws://<host>:<port>`` (default ``127.0.0.1:8765``) with the ``foxglove-sdk``
server (0.30: subprotocol ``foxglove.sdk.v1``; a client that offers only the older
``foxglove.websocket.v1`` is refused with HTTP 400):

- each topic is a channel advertised from the start, encoding ``cdr``, with its schema
  as rosbag2 writes it (``ros2msg``: :func:`hsv_ros.ros.bag.schema_text`); messages are
  forwarded as the raw CDR bytes a ``raw=True`` subscription hands over, not re-encoded;
- a message's log time is simulation time: its own stamp for ``/clock`` and the plant's,
  reference's and controller's topics, the last ``/clock`` for the others (as a recording's
  log time), so a layout plots a live run and its recording alike; every ``/clock`` is also
  broadcast as the server's time;
- the parameters of plant, reference and controller (read once through each node's
  parameter service, as ``ros2 param dump`` does, then kept up to date from ``/parameter_events``),
  named ``/<node>.<parameter>``; read-only here (a set request answers the values in force).

It never holds a run back: it subscribes to a topic only while a client subscribes to its
channel (and to ``/clock`` while any client subscribes to anything), so without a client it
costs the run nothing; its subscriptions are BEST_EFFORT (a RELIABLE writer neither waits
for nor resends to them); it is none of the plant's peers. A plant that starts while the
bridge subscribes counts the bridge's subscriptions as it counts every subscriber (it steps
once all have matched, so that no subscriber stands in for another); once it steps, the
bridge coming or going changes nothing. A message that is not one of its topic's type (or bigger than
any suite message) is not forwarded, and counted by topic and reason (:mod:`hsv_ros.ros.wire`;
:attr:`BridgeNode.dropped`, WARN on ``/diagnostics``). What it cannot take is
dropped, and counted on ``/diagnostics``: samples DDS lost before the bridge took them
(``message_lost`` events), and, per client, the server's outbox overflowing (the SDK
then drops the oldest queued message; ``backlog`` messages are queued per client; the SDK
says when an outbox fills but not how many it dropped).

Parameters: ``port`` (0: any free port), ``host``, ``topics``, ``backlog``.
Once a second it reports on ``/diagnostics``: messages forwarded per second, clients,
drops (WARN for a drop in the period), the suite's publishers present, foreign publishers.
"""
from __future__ import annotations

import logging
import struct
import sys
import threading
from functools import partial
from typing import Any

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import Capability, ChannelView, Client, ServerListener
from rcl_interfaces.msg import ParameterDescriptor, ParameterEvent
from rcl_interfaces.srv import GetParameters
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSMessageLostInfo, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.subscription import Subscription

from hsv_ros.configuration import base_specs_for, specs_for
from hsv_ros.control import registry
from hsv_ros.parameters import CONTROLLER, NODES, ConfigError, ParamSpec
from hsv_ros.ros import graph
from hsv_ros.ros.bag import schema_text
from hsv_ros.ros.diagnostics import Diagnostics, Health
from hsv_ros.ros.inputs import MALFORMED, MAX_MESSAGE_BYTES, TOO_BIG
from hsv_ros.ros.messages import message_class
from hsv_ros.ros.node_params import run, user_overrides
from hsv_ros.ros.parameter_changes import value_of
from hsv_ros.ros.spin import quiet_after_shutdown
from hsv_ros.ros.throttle import Throttled
from hsv_ros.ros.topics import CLOCK, OBSERVING, TOPICS
from hsv_ros.ros.wire import checker, read

NODE_NAME = 'hsv_foxglove_bridge'
PARAMETERS = ('port', 'host', 'topics', 'backlog')
DEFAULT_PORT = 8765
SUBPROTOCOL = 'foxglove.sdk.v1'  #: what the 0.30 server speaks (and foxglove.sdk.v1.1)
SYNC_PERIOD = 0.05  #: s (steady clock) between looks at what the clients subscribe to
READ_PERIOD = 0.5  #: s (steady clock) between looks for the suite's parameter services
#: The SDK's logger that says a client's outbox is full (it then drops the oldest data message).
OUTBOX_LOGGER = 'foxglove.websocket.connected_client.send_lossy'
#: Topics whose messages carry the simulation time they belong to in their header stamp.
SIM_STAMPED = frozenset(graph.EXPECTED_PUBLISHER)
PARAMETER_EVENTS = '/parameter_events'  #: where it hears of the suite's parameter changes


class _OutboxWatch(logging.Handler):
    """Counts the SDK's "outbox for client ... full" lines."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.full = 0

    def emit(self, record: logging.LogRecord) -> None:
        if 'full' in record.getMessage():
            self.full += 1


class _Listener(ServerListener):
    """What the server asks the bridge (from the server's threads): subscriptions, parameters."""

    def __init__(self, bridge: BridgeNode) -> None:
        self.bridge = bridge

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        with self.bridge._lock:
            self.bridge._ws_clients.setdefault(client.id, set()).add(channel.id)

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        with self.bridge._lock:
            self.bridge._ws_clients.get(client.id, set()).discard(channel.id)

    def on_get_parameters(self, client: Client, param_names: list[str],
                          request_id: str | None = None) -> list[foxglove.Parameter]:
        values = self.bridge.parameters
        names = param_names or sorted(values)
        return [foxglove.Parameter(n, value=values[n]) for n in names if n in values]

    def on_set_parameters(self, client: Client, parameters: list[foxglove.Parameter],
                          request_id: str | None = None) -> list[foxglove.Parameter]:
        return self.on_get_parameters(client, [p.name for p in parameters], request_id)  # read-only


def _stamp_ns(data: bytes) -> int | None:
    """The header stamp at the start of a serialized message (JointState, Clock, DiagnosticArray)."""
    if len(data) < 12:
        return None
    sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return sec * 1_000_000_000 + nanosec


class BridgeNode(Node):
    """Raw subscriptions to the suite's topics, forwarded to a Foxglove WebSocket server.

    :ivar forwarded: messages handed to the server, per topic.
    :ivar lost: samples DDS lost before the bridge took them, per topic.
    :raises ConfigError: an unknown topic, or a port that cannot be bound (in use), naming it.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **user_overrides(NODE_NAME, PARAMETERS, kwargs))
        self._warnings = Throttled(self.get_logger())
        port = int(self._declare('port', DEFAULT_PORT, 'TCP port of the WebSocket server (0: any free one).'))
        host = str(self._declare('host', '127.0.0.1', 'Address to serve on (127.0.0.1: this machine only).'))
        topics = list(self._declare('topics', list(TOPICS), 'Topics to serve; each must be one of the hsv topics.'))
        backlog = int(self._declare('backlog', 1024, 'Messages queued per client before the oldest is dropped.'))
        unknown = [t for t in topics if t not in TOPICS]
        if unknown:
            raise ConfigError(f'{NODE_NAME}: cannot serve {", ".join(unknown)}: type unknown '
                              f'(known: {", ".join(TOPICS)})')
        if not 0 <= port <= 65535 or backlog < 1:
            raise ConfigError(f'{NODE_NAME}: port must be in 0..65535 and backlog >= 1 (got {port}, {backlog})')
        self.forwarded = dict.fromkeys(topics, 0)
        self.lost = dict.fromkeys(topics, 0)
        #: messages not forwarded, per topic (and ``/parameter_events``) and reason: too big, or not of its type
        self.dropped = {topic: dict.fromkeys((TOO_BIG, MALFORMED), 0) for topic in (*topics, PARAMETER_EVENTS)}
        self._checks = {topic: checker(TOPICS[topic].type_name) for topic in topics}
        self._sim_ns: int | None = None
        self._lock = threading.Lock()  # the parameter cache, read from the server's threads
        self._params: dict[str, Any] = {}
        self._ws_clients: dict[int, set[int]] = {}  # client id -> channel ids subscribed
        self._outbox = _OutboxWatch()
        outbox_logger = logging.getLogger(OUTBOX_LOGGER)
        outbox_logger.setLevel(logging.INFO)
        outbox_logger.addHandler(self._outbox)
        self._fox = foxglove.Context()
        self._channels = {topic: Channel(topic, message_encoding='cdr', context=self._fox, schema=Schema(
            name=TOPICS[topic].type_name, encoding='ros2msg', data=schema_text(TOPICS[topic].type_name).encode()))
            for topic in topics}
        try:
            self.server = foxglove.start_server(
                name='hsv_ros', host=host, port=port, context=self._fox, supported_encodings=['cdr'],
                capabilities=[Capability.Time, Capability.Parameters], server_listener=_Listener(self),
                message_backlog_size=backlog)
        except RuntimeError as exc:
            outbox_logger.removeHandler(self._outbox)
            reason = str(exc).split('Failed to bind port: ', 1)[-1].split(' (os error')[0]
            raise ConfigError(f'{NODE_NAME}: cannot serve on {host}:{port}: {reason}') from None
        self.port = self.server.port
        self._topic_of = {channel.id(): topic for topic, channel in self._channels.items()}
        self._taps: dict[str, Subscription] = {}
        self._sync_timer = self.create_timer(SYNC_PERIOD, quiet_after_shutdown(self.context, self._sync),
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._param_clients = {node: self.create_client(GetParameters, f'/{node}/get_parameters') for node in NODES}
        self._queried: set[str] = set()
        self._answers: dict[str, tuple[Any, ...]] = {}  # the request in flight per node: future, client, names
        self.create_subscription(ParameterEvent, PARAMETER_EVENTS, self._parameter_event, 100, raw=True)
        self._read_timer = self.create_timer(READ_PERIOD, quiet_after_shutdown(self.context, self._read_parameters),
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._diagnostics = Diagnostics(self, topics, self._health, 'messages')
        self._reported_drops = 0
        self.get_logger().info(f'serving {len(topics)} topics on ws://{host}:{self.port} ({SUBPROTOCOL})')

    def _declare(self, name: str, default: Any, description: str) -> Any:
        try:
            return self.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                             read_only=True)).value
        except ParameterException as exc:
            raise ConfigError(f'{NODE_NAME}: {name}: {exc}') from None

    # -- messages ---------------------------------------------------------------

    def _sync(self) -> None:
        """Subscribe to what clients subscribe to (and /clock while any client does); drop the rest."""
        with self._lock:
            wanted = {self._topic_of[c] for channels in self._ws_clients.values() for c in channels
                      if c in self._topic_of}
        if wanted and CLOCK.name in self._channels:
            wanted.add(CLOCK.name)
        for topic in set(self._taps) - wanted:
            self.destroy_subscription(self._taps.pop(topic))
        for topic in sorted(wanted - set(self._taps)):
            self._taps[topic] = self.create_subscription(
                message_class(TOPICS[topic].type_name), topic, partial(self._forward, topic), OBSERVING, raw=True,
                event_callbacks=SubscriptionEventCallbacks(message_lost=partial(self._lost, topic)))

    @property
    def subscribed(self) -> set[str]:
        """The topics the bridge subscribes to now."""
        return set(self._taps)

    @property
    def refused(self) -> dict[str, int]:
        """Messages not forwarded, by reason (for /diagnostics)."""
        return {reason: sum(counts[reason] for counts in self.dropped.values()) for reason in (TOO_BIG, MALFORMED)}

    def _refuse(self, topic: str, reason: str, why: str) -> None:
        self.dropped[topic][reason] += 1
        self._warnings.warning((topic, reason), f'{topic}: {why}; not forwarded')

    def _checked(self, topic: str, data: bytes) -> bytes | None:
        """The message in ``data`` if it is one of ``topic``'s type (:mod:`hsv_ros.ros.wire`: without the bytes
        after its end), else ``None``, counted."""
        if len(data) > MAX_MESSAGE_BYTES:
            self._refuse(topic, TOO_BIG, f'a message of {len(data)} bytes, more than a suite message has')
            return None
        try:
            end = self._checks[topic](data)
        except ValueError as exc:
            self._refuse(topic, MALFORMED, str(exc))
            return None
        return data[:end] if end < len(data) else data

    def _forward(self, topic: str, received: bytes) -> None:
        data = self._checked(topic, received)
        if data is None:
            return
        stamp = _stamp_ns(data) if topic in SIM_STAMPED else None
        if stamp is not None and stamp < 0:  # a JointState may say so; no log time can
            stamp = None
        if topic == CLOCK.name and stamp is not None:
            self._sim_ns = stamp
            self.server.broadcast_time(stamp)
        channel = self._channels[topic]
        if not channel.has_sinks():
            return
        log_time = stamp if stamp is not None else self._sim_ns
        if log_time is None:
            log_time = max(0, _stamp_ns(data) or 0)
        channel.log(data, log_time=log_time)
        self.forwarded[topic] += 1

    def _lost(self, topic: str, info: QoSMessageLostInfo) -> None:
        self.lost[topic] += info.total_count_change

    # -- parameters of the suite ----------------------------------------------

    def _read_parameters(self) -> None:
        """Take the answers that came (here, not in a future's done callback: one that raised would kill the
        process, ros2/rclpy#1641, see the recorder), then ask the nodes not asked yet."""
        for node, (future, *asked) in list(self._answers.items()):
            if future.done():
                del self._answers[node]
                self._got_parameters(node, future, *asked)
        for node, client in self._param_clients.items():
            if node in self._queried or not client.service_is_ready():
                continue
            self._queried.add(node)
            self._ask(node, client, [registry.PARAMETERS[0]] if node == CONTROLLER else specs_for(node))

    def _ask(self, node: str, client: Any, specs: list[ParamSpec]) -> None:
        names = [spec.name for spec in specs]
        self._answers[node] = (client.call_async(GetParameters.Request(names=names)), client, names)

    def _got_parameters(self, node: str, future: Any, client: Any, names: list[str]) -> None:
        """Show what a node told. A controller node is asked first which controller it flies (a node answers
        nothing when asked for one name it lacks), then for that controller's parameters."""
        if future.cancelled() or future.exception() is not None:  # the node went away: ask the next one that comes
            self._queried.discard(node)
            return
        told = {name: parameter_value_to_python(v) for name, v in zip(names, future.result().values)}
        if node == CONTROLLER and names == ['controller']:
            flown = told.get('controller')  # none from a node of another make
            if isinstance(flown, str):
                try:
                    specs = specs_for(node, flown)
                except ValueError:  # a controller this process cannot load: the parameters every one has
                    specs = base_specs_for(node)
                self._ask(node, client, specs)
            return
        self._update({f'/{node}.{name}': _native(value) for name, value in told.items()})

    def _parameter_event(self, data: bytes) -> None:
        try:
            event = read(ParameterEvent, data)
            node = event.node.rsplit('/', 1)[-1]
            values = {f'/{node}.{p.name}': _native(value_of(p.value))
                      for p in (*event.new_parameters, *event.changed_parameters)}
        except ValueError as exc:
            self._refuse(PARAMETER_EVENTS, MALFORMED, str(exc))
            return
        if node in NODES:
            self._update(values)

    def _update(self, values: dict[str, Any]) -> None:
        with self._lock:
            self._params.update(values)
        self.server.publish_parameter_values([foxglove.Parameter(n, value=v) for n, v in values.items()])

    @property
    def parameters(self) -> dict[str, Any]:
        """The suite's parameters as served, ``/<node>.<name>``."""
        with self._lock:
            return dict(self._params)

    # -- health -----------------------------------------------------------------

    def _health(self, _dt: float) -> Health:
        with self._lock:
            clients = sum(1 for channels in self._ws_clients.values() if channels)
        drops = sum(self.lost.values()) + self._outbox.full
        health = Health(sum(self.forwarded.values()), {
            'port': self.port, 'clients subscribed': clients, 'lost in DDS': sum(self.lost.values()),
            'client outbox overflows': self._outbox.full, 'parameters': len(self._params)})
        if drops > self._reported_drops:
            health.warnings.append(f'dropped messages: {sum(self.lost.values())} lost in DDS, '
                                   f'{self._outbox.full} client outbox overflow(s) so far')
        self._reported_drops = drops
        return health

    def destroy_node(self) -> None:
        self.server.stop()
        logging.getLogger(OUTBOX_LOGGER).removeHandler(self._outbox)
        super().destroy_node()


def _native(value: Any) -> Any:
    """A parameter value the SDK takes: lists for arrays, ``None`` for an unset one."""
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        return list(value)
    return value


def main(args: list[str] | None = None) -> int:
    """Serve until SIGINT or SIGTERM (exit 0); exit 2 on a bad parameter or a port that cannot be bound."""
    return run(BridgeNode, args)


if __name__ == '__main__':
    sys.exit(main())
