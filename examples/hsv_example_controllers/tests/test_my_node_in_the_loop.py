"""Your own nodes in the loop: a guidance node moves the target, a monitor watches the vehicle.

Both are ordinary rclpy nodes; ``hsv_sil(..., nodes=[...])`` spins them on the suite's
executor, in the test's process, on a domain leased for the test, and the plant waits
for their endpoints to match before its first step.
"""
import math

from rclpy.node import Node
from sensor_msgs.msg import JointState

from hsv_ros.ros import topics  # the suite's topic names, signal names and QoS
from hsv_sil.testing import assert_within

V0, H0 = 4590.3, 33528.0  # the default initial state (hsv_ros/plant.py: PARAMETERS)


class Guidance(Node):
    """Asks for 200 m more altitude and 20 m/s more speed, once, as the run starts."""

    def __init__(self, **kwargs):
        super().__init__('guidance', **kwargs)
        self.publisher = self.create_publisher(JointState, topics.SETPOINT.name, topics.SETPOINT.qos)
        self.h_cmd, self.V_cmd = H0 + 200.0, V0 + 20.0
        # TRANSIENT_LOCAL: the reference node gets it whenever it matches
        self.publisher.publish(JointState(name=['h_cmd', 'V_cmd'], position=[self.h_cmd, self.V_cmd]))


class Monitor(Node):
    """Keeps the last reference and the largest angle of attack it saw."""

    def __init__(self, **kwargs):
        super().__init__('monitor', **kwargs)
        self.h_c, self.max_alpha, self.states = None, 0.0, 0
        self.create_subscription(JointState, topics.STATE.name, self.on_state, topics.STATE.qos)
        self.create_subscription(JointState, topics.REFERENCE.name, self.on_reference, topics.REFERENCE.qos)

    def on_state(self, msg):
        self.states += 1
        self.max_alpha = max(self.max_alpha, abs(dict(zip(msg.name, msg.position))['alpha']))

    def on_reference(self, msg):
        self.h_c = dict(zip(msg.name, msg.position))['h_c']


def test_a_guidance_node_moves_the_target_and_the_controller_follows(hsv_sil):
    result = hsv_sil({'V_step': 0.0, 'h_step': 0.0, 'duration': 20.0}, nodes=[Guidance, Monitor])
    guidance, monitor = result.nodes
    assert result.verdict['completed'] and monitor.states >= 2000  # a state sent again counts twice
    assert H0 + 20.0 < monitor.h_c < guidance.h_cmd  # the prefilter is on its way to the new target
    assert result.record['/hsv/reference']['h_c'][-1] == monitor.h_c
    assert monitor.max_alpha < math.radians(5.0)
    assert_within(result, peak_abs_h_error=15.0, peak_abs_V_error=1.0, max_abs_alpha_deg=5.0)
