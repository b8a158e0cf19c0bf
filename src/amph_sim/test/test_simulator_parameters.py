"""Simulator parameters out of range are one-line ValueErrors before PyBullet starts."""

import math

from amph_common.testing import ros_context
import pytest
from rclpy.parameter import Parameter

from amph_sim.simulator_node import SimulatorNode


@pytest.fixture
def context():
    with ros_context() as ctx:
        yield ctx


@pytest.mark.parametrize('name, value, needle', [
    ('camera_width', 5, 'camera size must be 8..2048 px, got 5x120'),      # was accepted
    ('camera_height', 4096, 'camera size must be 8..2048 px, got 160x4096'),
    ('camera_fps', math.nan, 'camera_fps must be finite'),                  # was accepted
    ('camera_fps', -1.0, 'camera_fps must be finite'),
    ('physics_rate_hz', math.inf, 'physics_rate_hz and real_time_factor'),  # was accepted
    ('real_time_factor', 0.0, 'physics_rate_hz and real_time_factor'),
    ('state_rate_hz', math.nan, 'state_rate_hz must be finite and > 0'),
    ('state_rate_hz', math.inf, 'state_rate_hz must be finite and > 0'),    # was accepted
])
def test_a_bad_value_is_refused_in_one_line(context, name, value, needle):
    with pytest.raises(ValueError) as err:
        SimulatorNode(context=context, parameter_overrides=[Parameter(name, value=value)])
    assert needle in str(err.value) and '\n' not in str(err.value)
