"""A reference (guidance) node of another make: plain rclpy and sensor_msgs, no hsv_ros import.

It answers every ``/hsv/state`` stamp with one ``/hsv/reference`` of that stamp: hold the initial
speed, climb at 10 m/s from the initial altitude (the tracked signals only, no governor flags).
Start it in the reference's role the ROS way::

    python tests/foreign_reference.py --ros-args -r __node:=hsv_reference_node
"""
import contextlib
import math
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
V0, H0, CLIMB = 4590.3, 33528.0, 10.0  #: m/s, m, m/s


class Climb(Node):
    def __init__(self) -> None:
        super().__init__('climb_guidance')
        self.pub = self.create_publisher(JointState, '/hsv/reference', QOS)
        self.create_subscription(JointState, '/hsv/state', self.on_state, QOS)

    def on_state(self, state: JointState) -> None:
        t = state.header.stamp.sec + state.header.stamp.nanosec * 1e-9
        ref = JointState(name=['V_c', 'V_c_dot', 'h_c', 'h_c_dot', 'gamma_c', 'gamma_c_dot'],
                         position=[V0, 0.0, H0 + CLIMB * t, CLIMB, math.asin(CLIMB / V0), 0.0])
        ref.header.stamp = state.header.stamp
        self.pub.publish(ref)


def main() -> None:
    rclpy.init(args=sys.argv)
    node = Climb()
    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):  # SIGINT, SIGTERM: the run is over
        rclpy.spin(node)


if __name__ == '__main__':
    main()
