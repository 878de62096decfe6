"""A controller of another make, as a new user writes one: plain rclpy and sensor_msgs, no hsv_ros import.

It answers every ``/hsv/state`` stamp on ``/hsv/actuator_cmd`` with the elevator and throttle the
state shows (the plant flies on as it started), publishes no internals and signs nothing. Start it
in the controller's role the ROS way::

    python tests/foreign_controller.py [MISBEHAVIOUR] --ros-args -r __node:=hsv_controller_node

``MISBEHAVIOUR`` makes it break the contract once the stamp of 0.5 s comes (tests of the
one-line errors): ``names`` (wrong signal names), ``nan``, ``stamp`` (another stamp than the
state's), ``late`` (answers 5 s late), ``twice`` (a second, different answer); ``no-parameter-service``
makes it a node without parameter services (as an rclcpp node may be), well behaved.
"""
import contextlib
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
FROM_NS = 500_000_000  #: misbehave from this stamp on


class HoldController(Node):
    def __init__(self, misbehaviour: str) -> None:
        super().__init__('hold_controller', start_parameter_services=misbehaviour != 'no-parameter-service')
        self.misbehaviour = misbehaviour
        self.pub = self.create_publisher(JointState, '/hsv/actuator_cmd', QOS)
        self.create_subscription(JointState, '/hsv/state', self.on_state, QOS)

    def on_state(self, state: JointState) -> None:
        values = dict(zip(state.name, state.position))
        cmd = JointState(name=['delta_e_cmd', 'beta_cmd'], position=[values['delta_e'], values['beta']])
        cmd.header.stamp = state.header.stamp
        ns = state.header.stamp.sec * 1_000_000_000 + state.header.stamp.nanosec
        if ns >= FROM_NS:
            if self.misbehaviour == 'names':
                cmd.name = ['elevator', 'throttle']
            elif self.misbehaviour == 'nan':
                cmd.position = [float('nan'), values['beta']]
            elif self.misbehaviour == 'stamp':
                cmd.header.stamp.nanosec += 1
            elif self.misbehaviour == 'late':
                time.sleep(5.0)
            elif self.misbehaviour == 'twice':
                self.pub.publish(cmd)
                cmd.position = [values['delta_e'] + 1e-3, values['beta']]
        self.pub.publish(cmd)


def main() -> None:
    args = rclpy.utilities.remove_ros_args(sys.argv)
    rclpy.init(args=sys.argv)
    node = HoldController(args[1] if len(args) > 1 else '')
    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):  # SIGINT, SIGTERM: the run is over
        rclpy.spin(node)


if __name__ == '__main__':
    main()
