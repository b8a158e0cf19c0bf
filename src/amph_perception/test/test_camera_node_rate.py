"""camera_node: a non-finite rate or reconnect period falls back to the default in one line."""

import math

from amph_common.testing import ros_context
import pytest
from rclpy.parameter import Parameter

from amph_perception.camera_node import CameraNode


@pytest.fixture
def context():
    with ros_context() as ctx:
        yield ctx


@pytest.mark.parametrize('rate', [math.nan, math.inf, 0.0])
def test_a_bad_rate_is_the_default_fifteen(context, tmp_path, rate):
    node = CameraNode(context=context, parameter_overrides=[   # nan: ValueError; inf: spun
        Parameter('source', value=str(tmp_path)), Parameter('rate', value=rate),
        Parameter('reconnect_period', value=math.nan)])
    try:
        assert node.rate == 15.0 and node.reconnect_s == 2.0
        assert node.timer.timer_period_ns == pytest.approx(1e9 / 15.0)
    finally:
        node.destroy_node()
