"""A `ros2` command with ros2cli's syntax, for ROS 2 installs that ship no ros2cli."""
