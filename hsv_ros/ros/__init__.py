"""ROS 2 glue: the only part of hsv_ros that imports rclpy."""
