"""Shared test set-up: an isolated ROS domain, and one simulated world per test module."""

import pytest

from amph_common.testing import isolate_ros_domain

isolate_ros_domain()


@pytest.fixture(scope='module')
def world():
    """Return a default World (headless hand, stand, floor), closed after the module."""
    from amph_sim.world import World
    w = World()
    yield w
    w.close()
