"""JointState and Clock conversion: stamps are exact integer nanoseconds."""
from __future__ import annotations

from collections.abc import Sequence

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

#: Message type of each topic (DESIGN.md).
TOPIC_TYPES = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/hsv/state': 'sensor_msgs/msg/JointState',
    '/hsv/reference': 'sensor_msgs/msg/JointState',
    '/hsv/actuator_cmd': 'sensor_msgs/msg/JointState',
    '/hsv/controller/internals': 'sensor_msgs/msg/JointState',
    '/hsv/setpoint': 'sensor_msgs/msg/JointState',
}


def seconds_to_ns(t: float) -> int:
    """Simulation time in seconds to integer nanoseconds (``k * T`` rounds exactly)."""
    return round(t * 1e9)


def stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(t: Time) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


def stamp_seconds(t: Time) -> float:
    """A stamp as seconds, the way the core's ``t`` values are (``ns * 1e-9``)."""
    return stamp_ns(t) * 1e-9


def joint_state(ns: int, names: Sequence[str], values: Sequence[float]) -> JointState:
    """A JointState carrying named signal values in ``position``."""
    msg = JointState()
    msg.header.stamp = stamp(ns)
    msg.name = list(names)
    msg.position = [float(v) for v in values]
    return msg


def clock(ns: int) -> Clock:
    return Clock(clock=stamp(ns))
