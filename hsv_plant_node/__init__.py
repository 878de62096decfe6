"""ROS 2 node package hsv_plant_node (see node.py)."""
