"""The motor driver node on MockFactory pins, with a pretend hand turning the encoders."""

import math
import subprocess
import sys
import threading

from amph_control.mock_hand import MockHand
from amph_control.motor_driver import make_pin_factory
from amph_control.motor_driver_node import ConfigError, MotorDriverNode
from amph_control.postures import MOTOR_NAMES
from amph_msgs.msg import HandCommand, HandStatus
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from ros_harness import Harness
from sensor_msgs.msg import JointState

STATUS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
TARGETS = [3.0, 4.0, 4.0, 4.0, 4.0, 1.0]


class Bench(Node):
    """Plays the hand controller: setpoints, commands, status."""

    def __init__(self, context, hand):
        super().__init__('bench', context=context)
        self.hand = hand
        self.targets = None
        self.setpoint_pub = self.create_publisher(JointState, '/hand/setpoints',
                                                  qos_profile_sensor_data)
        self.command_pub = self.create_publisher(HandCommand, '/hand/command', 10)
        self.status_pub = self.create_publisher(HandStatus, '/hand/status', STATUS_QOS)
        self.states = []
        self.lock = threading.Lock()
        self.create_subscription(JointState, '/hand/motor_states', self._on_states,
                                 qos_profile_sensor_data)
        self.create_timer(0.02, self._send)

    def _send(self):
        if self.targets is not None:
            self.setpoint_pub.publish(JointState(name=list(MOTOR_NAMES),
                                                 position=list(self.targets)))

    def _on_states(self, msg):
        with self.lock:
            self.states.append(msg)

    def last_state(self):
        with self.lock:
            return self.states[-1] if self.states else None


@pytest.fixture
def rig():
    harness = Harness()
    factory = make_pin_factory('mock')
    driver = harness.add(MotorDriverNode(pin_factory=factory, context=harness.context))
    hand = MockHand(driver.core, factory).couple()      # motors turn in the driver's steps
    bench = harness.add(Bench(harness.context, hand))
    assert harness.wait_for(lambda: bench.last_state() is not None
                            and bench.command_pub.get_subscription_count() >= 1)
    yield harness, driver, bench
    harness.close()


def positions(bench):
    return list(bench.last_state().position)


def test_setpoints_are_tracked_and_motor_states_published(rig):
    harness, driver, bench = rig
    bench.targets = TARGETS
    assert harness.wait_for(
        lambda: max(abs(p - t) for p, t in zip(positions(bench), TARGETS)) < 0.1, timeout=8)
    state = bench.last_state()
    assert list(state.name) == list(MOTOR_NAMES)
    assert len(state.velocity) == len(state.effort) == 6
    assert all(-1.0 <= e <= 1.0 for e in state.effort)


def test_stop_on_hand_command_zeroes_every_duty_at_once(rig):
    harness, driver, bench = rig
    bench.targets = [6.0] * 5 + [1.5]
    assert harness.wait_for(lambda: all(o > 0.5 for o in bench.hand.outputs()[:5]))
    bench.command_pub.publish(HandCommand(action=HandCommand.STOP, source='test'))
    assert harness.wait_for(lambda: bench.hand.outputs() == [0.0] * 6, timeout=2)
    count = len(bench.states)
    assert harness.wait_for(lambda: len(bench.states) > count + 20)   # coasted to rest
    held = positions(bench)
    assert harness.wait_for(lambda: len(bench.states) > count + 60)   # setpoints keep coming
    assert bench.hand.outputs() == [0.0] * 6
    assert positions(bench) == pytest.approx(held, abs=0.05)
    assert max(held[:5]) < 5.5
    bench.command_pub.publish(HandCommand(action=HandCommand.OPEN, source='test'))
    assert harness.wait_for(lambda: not driver.core.stopped)
    assert harness.wait_for(lambda: max(positions(bench)[:5]) > 5.5, timeout=5)


def test_motors_enabled_false_on_status_turns_motors_off(rig):
    harness, driver, bench = rig
    bench.targets = TARGETS
    assert harness.wait_for(lambda: any(o != 0 for o in bench.hand.outputs()))
    bench.status_pub.publish(HandStatus(state='powered_down', motors_enabled=False))
    assert harness.wait_for(lambda: not driver.core.enabled)
    assert harness.wait_for(lambda: bench.hand.outputs() == [0.0] * 6)
    bench.status_pub.publish(HandStatus(state='open', motors_enabled=True))
    assert harness.wait_for(lambda: driver.core.enabled)


def test_nan_setpoints_are_refused_and_the_driver_carries_on(rig):
    harness, driver, bench = rig
    bench.targets = TARGETS
    assert harness.wait_for(
        lambda: max(abs(p - t) for p, t in zip(positions(bench), TARGETS)) < 0.1, timeout=8)
    bench.targets = [math.nan] * 6
    assert harness.wait_for(lambda: len(bench.states) > 60)
    setpoints = [c.setpoint for c in driver.core.channels]   # the targets, or held there
    assert setpoints == pytest.approx(TARGETS, abs=0.1) and not any(map(math.isnan, setpoints))
    assert positions(bench) == pytest.approx(TARGETS, abs=0.1)
    bench.targets = [0.0] * 6
    assert harness.wait_for(lambda: max(positions(bench)) < 0.1, timeout=8)


def test_bad_parameters_are_one_line_errors():
    harness = Harness()
    try:
        with pytest.raises(ConfigError, match='pin_factory:=mock'):
            MotorDriverNode(context=harness.context)        # default factory, no Pi here
        with pytest.raises(ConfigError, match='pin_factory must be one of'):
            MotorDriverNode(context=harness.context,
                            parameter_overrides=[Parameter('pin_factory', value='lgpio')])
        for rate in (float('inf'), float('nan')):          # inf was accepted
            with pytest.raises(ConfigError, match='control_rate_hz must be finite and > 0'):
                MotorDriverNode(context=harness.context, parameter_overrides=[
                    Parameter('pin_factory', value='mock'),
                    Parameter('control_rate_hz', value=rate)])
        with pytest.raises(ConfigError, match='cannot read pin map'):
            MotorDriverNode(context=harness.context, parameter_overrides=[
                Parameter('pin_factory', value='mock'),
                Parameter('pins_file', value='/nonexistent.yaml')])
    finally:
        harness.close()


def test_executable_without_a_pi_exits_with_one_line():
    result = subprocess.run(
        [sys.executable, '-c',
         'import sys; from amph_control.motor_driver_node import main; sys.exit(main())'],
        capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pin_factory:=mock' in lines[0]
