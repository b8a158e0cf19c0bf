"""Workspace-level tests (multi-node, end-to-end, tools) run on an isolated ROS domain."""

from amph_common.testing import isolate_ros_domain

isolate_ros_domain()
