"""Hand controller + motor driver together, on MockFactory pins with a pretend hand.

The real nodes talk over the real topics (/hand/command, /hand/setpoints, /hand/status,
/hand/motor_states); a pretend hand turns the driver's H-bridge outputs into encoder edges
within each of the driver's control steps.
"""

import time

from amph_control.mock_hand import FirstOrderMotor, MockHand
from amph_control.motor_driver import make_pin_factory
from amph_control.motor_driver_node import MotorDriverNode
from amph_control.postures import load_postures, MOTOR_NAMES
from amph_msgs.msg import HandCommand
from hand_rig import HandRig, near
import pytest
from rclpy.qos import QoSProfile
from std_msgs.msg import String

TABLE = load_postures()


class System(HandRig):
    """Controller, driver (with the pretend hand) and a probe, each on its own thread."""

    probe_name = 'safety_probe'

    def __init__(self, models=None):
        self.models = models
        super().__init__()

    def build(self):
        self.factory = make_pin_factory('mock')
        self.driver = MotorDriverNode(pin_factory=self.factory, context=self.context)
        # The motors turn inside the driver's control steps, on its clock (see MockHand).
        self.hand = MockHand(self.driver.core, self.factory, models=self.models).couple()
        self.faults = []
        self.probe.create_subscription(String, '/motor_driver/faults',
                                       lambda m: self.faults.append(m.data),
                                       QoSProfile(depth=10))
        return [self.driver]

    def angles(self):
        return self.driver.core.states()[1]


@pytest.fixture
def system():
    with System() as s:
        yield s


def test_a_grasp_reaches_the_posture_through_the_driver(system):
    system.command(HandCommand.GRASP, 'pinch')
    target = TABLE['pinch'].targets
    assert system.wait(lambda: near(system.angles(), target, 0.05))
    assert system.wait(lambda: system.controller.core.state == 'holding')


def test_stop_halts_the_real_motors_mid_grasp_and_open_resumes(system):
    system.command(HandCommand.GRASP, 'cylindrical')
    assert system.wait(lambda: system.angles()[1] > 1.5)
    system.command(HandCommand.STOP)
    assert system.wait(lambda: system.hand.outputs() == [0.0] * 6, timeout=1.0)
    assert system.wait(lambda: system.controller.core.state == 'stopped')
    assert system.wait(lambda: all(abs(m.speed) < 1e-3 for m in system.hand.models))
    held = system.angles()                                # coasted to rest
    time.sleep(0.4)
    assert near(system.angles(), held, 0.02)             # nothing moves while stopped
    assert max(held) < 5.5
    assert system.hand.outputs() == [0.0] * 6
    system.command(HandCommand.OPEN)
    assert system.wait(lambda: near(system.angles(), [0.0] * 6, 0.05))
    assert system.wait(lambda: system.controller.core.state == 'open')


def test_stop_during_the_thumb_pre_shape_halts_before_any_finger_flexes(system):
    system.command(HandCommand.GRASP, 'tripod')            # thumb rotation 1.5 rad first
    assert system.wait(lambda: 'pre-shaping' in system.controller.core.message)
    assert system.wait(lambda: system.angles()[5] > 0.3)
    assert max(system.angles()[:5]) < 0.05                # fingers still open
    system.command(HandCommand.STOP)
    assert system.wait(lambda: system.controller.core.state == 'stopped')
    assert system.wait(lambda: system.hand.outputs() == [0.0] * 6, timeout=1.0)
    assert system.wait(lambda: all(abs(m.speed) < 1e-3 for m in system.hand.models))
    time.sleep(0.4)
    angles = system.angles()
    assert max(angles[:5]) < 0.05 and angles[5] < 1.45    # it never went on to flex
    system.command(HandCommand.GRASP, 'tripod')            # resumes: pre-shape, then flex
    assert system.wait(lambda: near(system.angles(), TABLE['tripod'].targets, 0.05))
    assert system.wait(lambda: system.controller.core.state == 'holding')


def test_power_down_opens_then_the_driver_turns_the_motors_off(system):
    system.command(HandCommand.GRASP, 'hook')
    assert system.wait(lambda: system.controller.core.state == 'holding')
    system.command(HandCommand.POWER_DOWN)
    assert system.wait(lambda: not system.driver.core.enabled)
    assert near(system.angles(), [0.0] * 6, 0.3)         # it opened first (not cut mid-way)
    assert system.wait(lambda: system.hand.outputs() == [0.0] * 6)
    system.command(HandCommand.GRASP, 'tripod')
    assert system.wait(lambda: system.driver.core.enabled)
    assert system.wait(lambda: near(system.angles(), TABLE['tripod'].targets, 0.05))


def test_an_object_in_the_way_stalls_one_motor_which_is_cut_and_reported():
    models = [FirstOrderMotor() for _ in MOTOR_NAMES]
    models[2].blocked_above = 2.0                         # the middle finger meets an object
    with System(models=models) as system:
        system.command(HandCommand.GRASP, 'cylindrical')
        assert system.wait(lambda: any('middle_flex stalled' in f for f in system.faults)), \
            system.faults
        assert system.wait(lambda: system.hand.outputs()[2] == 0.0)
        assert system.wait(lambda: near(system.angles()[:2], TABLE['cylindrical'].targets[:2],
                                        0.05)), (system.angles(), system.faults)
        assert not any('thumb_flex' in f or 'index_flex' in f for f in system.faults)
        system.command(HandCommand.OPEN)
        assert system.wait(lambda: near(system.angles(), [0.0] * 6, 0.05)), system.angles()
