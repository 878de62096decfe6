"""ROS 2 node package hsv_recorder_node (see node.py)."""
