"""ROS 2 node package hsv_navigation_node (see node.py)."""
