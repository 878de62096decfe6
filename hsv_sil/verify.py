"""Re-verify the controller against a recording, bit for bit.

:func:`verify_controller` drives a fresh controller node, configured from the
file's metadata, with the recorded ``/hsv/state`` (with the navigation filter on, ``/hsv/navigation``: what
the controller read) and ``/hsv/reference`` in lock-step, and compares every command it answers with the recorded
``/hsv/actuator_cmd`` bit for bit. The recorded run-time parameter changes of the
controller (``/hsv/parameter_changes``, :mod:`hsv_ros.ros.parameter_changes`) are
applied through its parameter interface before the stamp from which each acted, so
a run whose gains were changed mid-flight verifies too. It runs authenticated under a
fresh key of its own (:mod:`hsv_ros.ros.auth`): the recorded samples, whose codes are
the recorded run's, are signed again with it (same stamps, names and values), so the
controller takes nothing else that is published on the domain meanwhile.

The driver stands in for the plant (or the navigation node) and the reference: its nodes carry their
names, so the controller takes them for the suite's own publishers (as they are
here, in a domain of their own) and warns of no foreign publisher.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from hsv_controller_node.node import ControllerNode
from hsv_ros import signals
from hsv_ros.configuration import flies_the_filter, specs_for, validate
from hsv_ros.control import registry
from hsv_ros.parameters import ALLOW_RUNTIME_CHANGES, CONTROLLER, NAVIGATION, PLANT, REFERENCE, USE_NAVIGATION
from hsv_ros.ros import auth, parameter_changes, topics
from hsv_ros.ros.bag import BagReader
from hsv_ros.ros.messages import JointStateCodec, clock, stamp_ns
from hsv_ros.ros.parameter_changes import Change
from hsv_ros.ros.run_bag import decode_joint_state, foreign_nodes, parameters_from_metadata, parameters_unknown
from hsv_ros.ros.spin import private_context, spin_until
from hsv_sil.replay import ReplayError


@dataclass(frozen=True)
class Mismatch:
    """The first command that differs from the recording."""

    t: float
    signal: str
    recorded: float
    replayed: float

    def __str__(self) -> str:
        return (f't = {self.t:.6f} s: {self.signal} recorded {self.recorded!r} '
                f'({_hex(self.recorded)}), replayed {self.replayed!r} ({_hex(self.replayed)})')


def _hex(x: float) -> str:
    return struct.pack('>d', x).hex()


@dataclass(frozen=True)
class VerifyResult:
    steps: int
    mismatch: Mismatch | None
    missing: int  #: recorded commands the fresh controller did not answer
    changes: tuple[Change, ...] = ()  #: the controller's recorded parameter changes applied, at their stamps

    @property
    def ok(self) -> bool:
        return self.mismatch is None and self.missing == 0 and self.steps > 0


class _Driver(Node):
    """The plant's stand-in (named as the plant): publishes the recorded states and /clock; collects the commands.

    The recorded references go out through :attr:`reference`, the reference's stand-in; the recorded estimates
    (``state`` the navigation topic) through :attr:`source`, the navigation node's.
    """

    def __init__(self, state: topics.Topic = topics.STATE, **kwargs: Any) -> None:
        super().__init__(PLANT, **kwargs)
        self.reference = Node(REFERENCE, **kwargs)
        self.source = self if state is topics.STATE else Node(NAVIGATION, **kwargs)
        self.state_pub = self.source.create_publisher(JointState, state.name, state.qos)
        self.ref_pub = self.reference.create_publisher(JointState, topics.REFERENCE.name, topics.REFERENCE.qos)
        self.clock_pub = self.create_publisher(type(clock(0)), topics.CLOCK.name, topics.CLOCK.qos)
        self.commands: dict[int, JointState] = {}
        self.create_subscription(JointState, topics.COMMAND.name, self._on_command, topics.COMMAND.qos)

    def _on_command(self, msg: JointState) -> None:
        self.commands[stamp_ns(msg.header.stamp)] = msg

    def matched(self) -> bool:
        return (self.state_pub.get_subscription_count() > 0 and self.ref_pub.get_subscription_count() > 0
                and self.count_publishers(topics.COMMAND.name) > 0)

    def destroy_node(self) -> None:
        self.reference.destroy_node()
        if self.source is not self:
            self.source.destroy_node()
        super().destroy_node()


def verify_controller(path: str | Path, overrides: dict[str, Any] | None = None, *, domain_id: int | None = None,
                      step_timeout: float = 5.0) -> VerifyResult:
    """Re-run a fresh controller node on a recording and compare its commands bit for bit.

    :param overrides: controller parameters to change against the recording (a
        changed gain must make the verification fail).
    :raises ReplayError: the file lacks what verification needs (its parameters: saying why).
    """
    with BagReader(path) as reader:
        unknown = parameters_unknown(reader.metadata)
        if unknown is not None:
            raise ReplayError(f'{reader.path}: run parameters unknown, cannot verify the controller: '
                              f'the recorder had {unknown}')
        foreign = foreign_nodes(reader.metadata).get(CONTROLLER)
        if foreign is not None:
            raise ReplayError(f'{reader.path}: the controller that flew is not one of the suite\'s ({CONTROLLER} '
                              f'{foreign.split(";")[0]}): it cannot be re-flown')
        values = parameters_from_metadata(reader.metadata)
        if not values:
            raise ReplayError(f'{reader.path}: no hsv_parameters metadata record (not an hsv_ros run)')
        state = topics.NAVIGATION if flies_the_filter(values) else topics.STATE  # it read
        for topic in (state.name, topics.REFERENCE.name, topics.COMMAND.name):
            if topic not in reader.topics:
                raise ReplayError(f'{reader.path}: no {topic} recorded')
        by_stamp: dict[str, dict[int, bytes]] = {state.name: {}, topics.REFERENCE.name: {},
                                                 topics.COMMAND.name: {}}
        changes: list[Change] = []
        for msg in reader.messages(topics=[*by_stamp, topics.PARAMETER_CHANGES.name]):
            if msg.topic == topics.PARAMETER_CHANGES.name:
                try:
                    change = parameter_changes.decode(msg.data)
                except ValueError as exc:
                    raise ReplayError(f'{reader.path}: {msg.topic} message at log time {msg.log_time_ns} ns: '
                                      f'{exc}') from None
                if change.node == CONTROLLER:
                    changes.append(change)
                continue
            decoded = decode_joint_state(reader.path, msg)
            if msg.topic == topics.COMMAND.name:
                try:
                    signals.lookup(decoded.name, decoded.position, topics.COMMAND.signals)
                except signals.SignalError as exc:
                    raise ReplayError(f'{reader.path}: {msg.topic} message at log time {msg.log_time_ns} ns: '
                                      f'{exc}') from None
            by_stamp[msg.topic].setdefault(stamp_ns(decoded.header.stamp), msg.data)
    flown = values.get('controller', registry.DEFAULT)
    controller_values = {s.name: values[s.name] for s in specs_for(CONTROLLER, flown) if s.name in values}
    if 'oracle_case' in controller_values and not controller_values['oracle_case']:
        controller_values['oracle_case'] = values.get('uncertainty_case', 'nominal')  # as the runner told the node
    controller_values.update(validate(overrides or {}, 'verification overrides', flown))
    states, refs, cmds = (by_stamp[t] for t in (state.name, topics.REFERENCE.name, topics.COMMAND.name))
    stamps = sorted(set(states) & set(refs) & set(cmds))
    changes.sort(key=lambda c: c.stamp_ns)  # stable: changes of one stamp keep their order

    with private_context(domain_id) as context, auth.run_key(context.get_domain_id()) as key_file:
        return _verify(context, controller_values, stamps, states, refs, cmds, changes, step_timeout, str(key_file),
                       state)


def _apply(controller: ControllerNode, change: Change) -> None:
    """Set a recorded change through the controller's parameter interface, as ``ros2 param set`` did.

    :raises ReplayError: the controller refuses it (the recording names a parameter or value it does not take).
    """
    params = [Parameter(k, value=v) for k, v in change.values.items() if k != 'use_sim_time']  # ours is on
    for param, result in zip(params, controller.set_parameters(params)):
        if not result.successful:
            raise ReplayError(f'recorded parameter change {change}: {param.name} refused: {result.reason}')


def _signed(samples: dict[int, bytes], topic: str, signer: auth.Signer) -> dict[int, bytes]:
    """Recorded samples of ``topic`` signed again by ``signer``: the same stamps, names and values."""
    decoder = JointStateCodec()
    codecs: dict[tuple[str, ...], JointStateCodec] = {}
    out = {}
    for ns, data in samples.items():
        stamp, names, values = decoder.decode(data)
        codec = codecs.get(names) or codecs.setdefault(names, JointStateCodec(names, signer))
        out[ns] = codec.encode(stamp, values)
    return out


def _verify(context: Any, controller_values: dict[str, Any], stamps: list[int], states: dict[int, bytes],
            refs: dict[int, bytes], cmds: dict[int, bytes], changes: list[Change],
            step_timeout: float, key_file: str, state: topics.Topic) -> VerifyResult:
    nodes: list[Node] = []
    key = auth.authenticator(key_file)
    assert key is not None
    states = _signed({ns: states[ns] for ns in stamps}, state.name, key.signer(state.name))
    refs = _signed({ns: refs[ns] for ns in stamps}, topics.REFERENCE.name, key.signer(topics.REFERENCE.name))
    try:
        executor = EventsExecutor(context=context)
        params = [Parameter(k, value=v) for k, v in controller_values.items()]
        params += [Parameter('use_sim_time', value=True), Parameter(auth.PARAMETER, value=key_file),
                   Parameter(ALLOW_RUNTIME_CHANGES.name, value=True),  # the recorded changes, as they came
                   Parameter(USE_NAVIGATION.name, value=state is topics.NAVIGATION)]
        # The verdict is this command's output; the controller's start line would only interleave.
        rclpy.logging.set_logger_level(CONTROLLER, rclpy.logging.LoggingSeverity.WARN)
        controller = ControllerNode(context=context, parameter_overrides=params)
        driver = _Driver(state, context=context)
        nodes += [controller, driver]
        for node in {controller, driver, driver.reference, driver.source}:
            executor.add_node(node)
        if not spin_until(executor, driver.matched, 30.0):
            raise ReplayError('the controller node did not match the verification driver')
        missing = 0
        applied: list[Change] = []
        for i, ns in enumerate(stamps):
            while len(applied) < len(changes) and changes[len(applied)].stamp_ns <= ns:
                _apply(controller, changes[len(applied)])  # acts from the next stamp stepped: this one
                applied.append(changes[len(applied)])
            driver.clock_pub.publish(clock(ns))
            for attempt in range(3):  # the first samples may race discovery: re-send, the node is idempotent
                driver.state_pub.publish(states[ns])
                driver.ref_pub.publish(refs[ns])
                if spin_until(executor, lambda: ns in driver.commands, step_timeout if attempt else 0.5):
                    break
            if ns not in driver.commands:
                missing += 1
                continue
            replayed = driver.commands.pop(ns)
            recorded = deserialize_message(cmds[ns], JointState)  # checked when read
            want = signals.lookup(recorded.name, recorded.position, topics.COMMAND.signals)
            got = signals.lookup(replayed.name, replayed.position, topics.COMMAND.signals)
            for name, a, b in zip(topics.COMMAND.signals, want, got):
                if struct.pack('>d', a) != struct.pack('>d', b):
                    return VerifyResult(i + 1, Mismatch(ns * 1e-9, name, a, b), missing, tuple(applied))
        return VerifyResult(len(stamps), None, missing, tuple(applied))
    finally:
        for node in nodes:
            node.destroy_node()

