"""Every test of this package runs on its own ROS domain with localhost-only discovery."""

from amph_common.testing import isolate_ros_domain

isolate_ros_domain()
