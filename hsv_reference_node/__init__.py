"""ROS 2 node package hsv_reference_node (see node.py)."""
