"""ROS 2 glue: the only part of hsv_ros that imports rclpy."""
import os
import sys

# The ROS 2 wheels do not set AMENT_PREFIX_PATH (ROS2_NOTES.md); a sourced ROS
# install does. Without it ament_index_python finds no interface package, so
# point it at this environment when nothing set it.
if not os.environ.get('AMENT_PREFIX_PATH'):
    os.environ['AMENT_PREFIX_PATH'] = sys.prefix
