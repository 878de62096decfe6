"""A controller node of your own in the suite's place: plain rclpy and sensor_msgs, nothing of hsv_ros.

The PD autopilot of ``examples/hsv_example_controllers`` (``example_pd``) written as an
ordinary ROS 2 node, following docs/interface.md only:

- it takes the controller's role by its name, the ROS way::

      python3 pd_controller_node.py --ros-args -r __node:=hsv_controller_node

- it answers every ``/hsv/state`` stamp, once the ``/hsv/reference`` of that stamp is in,
  with one ``/hsv/actuator_cmd`` of the same stamp (and its internals on
  ``/hsv/controller/internals``, which a controller may leave out); a state it has
  answered already (the plant asking again) gets the same answer again;
- in an authenticated run (``HSV_AUTH_KEY_FILE`` names the run's key file) it signs what it
  publishes and drops every input without the run's code (docs/interface.md, "Authentication");
- with the suite's navigation filter on it reads the estimate instead of the measurement:
  ``-p state_topic:=/hsv/navigation`` (the same stamps; the state's names are among its signals).

Its gains are its own parameters (``-p gain_pitch:=8.0``); the trim values are those of the
suite's default initial state (V0 4590.3 m/s, h0 33528 m), which a node of another make has
to know (``hsv_ros.trim.trim`` computes them; tests/test_foreign_node.py checks these digits).
"""
from __future__ import annotations

import hashlib
import hmac
import os
import sys
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

#: Every sample topic of the suite: RELIABLE, VOLATILE, a deep history (docs/interface.md, "Topics").
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
STATE, REFERENCE, COMMAND, INTERNALS = ('/hsv/state', '/hsv/reference', '/hsv/actuator_cmd',
                                        '/hsv/controller/internals')

# -- the authentication code (docs/interface.md, "Authentication") ----------------------------------------------
#: header.frame_id of a signed message: 'hmac:' and 32 hex digits; serialized with 32 zeros, then patched.
PLACEHOLDER = 'hmac:' + '0' * 32
CODE_AT, CODE_END = 21, 53  #: the 32 hex digits in the serialized message
PAYLOAD_AT = 56  #: first byte after frame_id (and its padding): name, position, velocity, effort


def read_key(path: str) -> bytes:
    """The run's key: the file's bytes without surrounding whitespace."""
    with open(path, 'rb') as f:
        return f.read().strip()


def code(key: bytes, topic: str, data: bytes) -> bytes:
    """HMAC-SHA256 over the topic name, the 8 stamp bytes and the payload, as 32 hex digits."""
    return hmac.new(key, topic.encode() + data[4:12] + data[PAYLOAD_AT:], hashlib.sha256).hexdigest()[:32].encode()


def signed(key: bytes, topic: str, msg: JointState) -> bytes:
    """``msg`` serialized with its code in ``header.frame_id``."""
    msg.header.frame_id = PLACEHOLDER
    data = bytearray(serialize_message(msg))
    data[CODE_AT:CODE_END] = code(key, topic, data)
    return bytes(data)


def authentic(key: bytes, topic: str, data: bytes) -> bool:
    """A serialized JointState that carries the run's code for ``topic``."""
    return (len(data) >= PAYLOAD_AT and data[16:21] == b'hmac:'
            and int.from_bytes(data[12:16], 'little' if data[1] == 1 else 'big') == len(PLACEHOLDER) + 1
            and hmac.compare_digest(code(key, topic, data), data[CODE_AT:CODE_END]))


class PDControllerNode(Node):
    """The PD law of ``example_pd``, one step per stamp."""

    def __init__(self, **kwargs: Any) -> None:
        # --ros-args -r __node:=hsv_controller_node puts it in the role (kwargs: rclpy's, e.g. context, cli_args)
        super().__init__('pd_controller', **kwargs)
        self.gains = {name: self.declare_parameter(name, default).value for name, default in (
            ('gain_velocity', 0.1),            # beta per m/s of velocity error
            ('gain_velocity_integral', 0.01),  # beta per m of its integral
            ('gain_flight_path', 8.0),         # pitch command per rad of flight-path error
            ('gain_pitch', 8.0),               # elevator rad per rad of pitch error
            ('gain_pitch_rate', 4.0),          # elevator rad per rad/s of pitch rate
            ('period', 0.01),                  # s, the suite's control period (100 Hz)
            ('alpha_trim', 0.03122646933067909),
            ('delta_e_trim', -0.006945362653614796),
            ('beta_trim', 0.17618794123476))}
        self.state_topic = self.declare_parameter('state_topic', STATE).value  # /hsv/navigation: the estimate
        key_file = os.environ.get('HSV_AUTH_KEY_FILE', '')
        self.key = read_key(key_file) if key_file else None
        self.V_err_integral = 0.0
        self.states: dict[tuple[int, int], dict[str, float]] = {}
        self.references: dict[tuple[int, int], dict[str, float]] = {}
        self.answered: tuple[int, int] | None = None  # the last stamp stepped, and its answer
        self.answer: tuple[bytes, bytes] = (b'', b'')
        self.command_pub = self.create_publisher(JointState, COMMAND, QOS)
        self.internals_pub = self.create_publisher(JointState, INTERNALS, QOS)
        self.create_subscription(JointState, self.state_topic, self.on_state, QOS, raw=True)
        self.create_subscription(JointState, REFERENCE, self.on_reference, QOS, raw=True)

    def take(self, topic: str, data: bytes) -> tuple[tuple[int, int], dict[str, float]] | None:
        if self.key is not None and not authentic(self.key, topic, data):
            self.get_logger().warning(f'{topic}: a message without the run\'s code, dropped', throttle_duration_sec=1)
            return None
        msg = deserialize_message(data, JointState)
        return (msg.header.stamp.sec, msg.header.stamp.nanosec), dict(zip(msg.name, msg.position))

    def on_state(self, data: bytes) -> None:
        taken = self.take(self.state_topic, data)
        if taken is None:
            return
        stamp, values = taken
        if stamp == self.answered:
            self.publish()  # the plant asking again: the same answer
            return
        self.states[stamp] = values
        self.step_ready()

    def on_reference(self, data: bytes) -> None:
        taken = self.take(REFERENCE, data)
        if taken is not None:
            self.references[taken[0]] = taken[1]
            self.step_ready()

    def step_ready(self) -> None:
        for stamp in sorted(set(self.states) & set(self.references)):
            self.step(stamp, self.states.pop(stamp), self.references.pop(stamp))
        for kept in (self.states, self.references):  # older stamps will never be paired
            for stamp in [s for s in kept if self.answered is not None and s <= self.answered]:
                del kept[stamp]

    def step(self, stamp: tuple[int, int], y: dict[str, float], ref: dict[str, float]) -> None:
        """The PD law (``example_pd``'s step): commands at t_k, then the integral advances."""
        g = self.gains
        V_err = ref['V_c'] - y['V']
        theta_c = g['alpha_trim'] + ref['gamma_c'] + g['gain_flight_path'] * (ref['gamma_c'] - y['gamma'])
        theta_err = y['theta'] - theta_c
        delta_e_cmd = g['delta_e_trim'] - g['gain_pitch'] * theta_err - g['gain_pitch_rate'] * y['Q']
        beta_cmd = g['beta_trim'] + g['gain_velocity'] * V_err + g['gain_velocity_integral'] * self.V_err_integral
        internals = [theta_c, theta_err, V_err, self.V_err_integral]
        self.V_err_integral += g['period'] * V_err
        self.answered = stamp
        self.answer = (self.message(COMMAND, stamp, ['delta_e_cmd', 'beta_cmd'], [delta_e_cmd, beta_cmd]),
                       self.message(INTERNALS, stamp, ['theta_c', 'theta_err', 'V_err', 'V_err_integral'], internals))
        self.publish()

    def message(self, topic: str, stamp: tuple[int, int], names: list[str], values: list[float]) -> bytes:
        msg = JointState(name=names, position=values)
        msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
        return serialize_message(msg) if self.key is None else signed(self.key, topic, msg)

    def publish(self) -> None:
        self.command_pub.publish(self.answer[0])
        self.internals_pub.publish(self.answer[1])


def main() -> int:
    rclpy.init(args=sys.argv)
    node = PDControllerNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # SIGINT or SIGTERM: the run is over
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
