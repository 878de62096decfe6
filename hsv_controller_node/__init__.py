"""ROS 2 node package hsv_controller_node (see node.py)."""
