"""The hand controller node on a real rclpy graph: commands, predictions, setpoints, status."""

import threading

from amph_control.hand_controller_node import ConfigError, HandControllerNode
from amph_control.postures import load_postures, MOTOR_NAMES
from amph_msgs.msg import GraspPrediction, HandCommand, HandStatus
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from ros_harness import Harness
from sensor_msgs.msg import JointState

TABLE = load_postures()
STATUS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Probe(Node):
    """Plays EMG/GUI/classifier/motors and records what the controller publishes."""

    def __init__(self, context):
        super().__init__('probe', context=context)
        self.command_pub = self.create_publisher(HandCommand, '/hand/command', 10)
        self.prediction_pub = self.create_publisher(GraspPrediction, '/grasp/prediction', 10)
        self.state_pub = self.create_publisher(JointState, '/hand/motor_states',
                                               qos_profile_sensor_data)
        self.setpoints = []
        self.statuses = []
        self.lock = threading.Lock()
        self.create_subscription(JointState, '/hand/setpoints', self._on_setpoints,
                                 qos_profile_sensor_data)
        self.create_subscription(HandStatus, '/hand/status', self._on_status, STATUS_QOS)

    def _on_setpoints(self, msg):
        with self.lock:
            self.setpoints.append(msg)

    def _on_status(self, msg):
        with self.lock:
            self.statuses.append(msg)

    def last_setpoint(self):
        with self.lock:
            return self.setpoints[-1] if self.setpoints else None

    def status(self):
        with self.lock:
            return self.statuses[-1] if self.statuses else None

    def command(self, action, grasp='', source='test'):
        self.command_pub.publish(HandCommand(action=action, grasp=grasp, source=source))

    def predict(self, grasp, confidence, age_s=0.0):
        from amph_common import grasp_index
        msg = GraspPrediction()
        index = grasp_index(grasp)
        msg.grasp_id = index
        msg.grasp = grasp
        rest = (1.0 - confidence) / 5.0
        msg.posteriors = [confidence if i == index else rest for i in range(6)]
        stamp = self.get_clock().now().nanoseconds - int(age_s * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10 ** 9)
        self.prediction_pub.publish(msg)

    def measured(self, positions):
        msg = JointState(name=list(MOTOR_NAMES), position=[float(p) for p in positions])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.state_pub.publish(msg)


@pytest.fixture
def graph():
    harness = Harness()
    controller = harness.add(HandControllerNode(
        context=harness.context, parameter_overrides=[Parameter('startup_wait_s', value=0.0)]))
    probe = harness.add(Probe(harness.context))
    assert harness.wait_for(lambda: probe.command_pub.get_subscription_count() >= 1
                            and probe.status() is not None
                            and probe.last_setpoint() is not None)
    yield harness, controller, probe
    harness.close()


def near(msg, targets, tol=1e-6):
    return msg is not None and all(abs(a - b) <= tol for a, b in zip(msg.position, targets))


def test_setpoints_name_every_motor_and_start_open(graph):
    harness, controller, probe = graph
    msg = probe.last_setpoint()
    assert list(msg.name) == list(MOTOR_NAMES)
    assert near(msg, TABLE['open'].targets)
    assert probe.status().state == 'open' and probe.status().motors_enabled


def test_grasp_command_ramps_to_the_posture_and_holds(graph):
    harness, controller, probe = graph
    probe.command(HandCommand.GRASP, 'tripod', 'cli')
    assert harness.wait_for(lambda: probe.status().state == 'grasping')
    assert probe.status().active_grasp == 'tripod' and probe.status().source == 'cli'
    assert harness.wait_for(lambda: probe.status().state == 'holding', timeout=5.0)
    assert near(probe.last_setpoint(), TABLE['tripod'].targets)
    with probe.lock:
        positions = [m.position[1] for m in probe.setpoints]
    assert len(set(round(p, 6) for p in positions)) > 5          # it ramped, no jump


def test_close_uses_a_fresh_confident_prediction(graph):
    harness, controller, probe = graph
    probe.predict('pinch', 0.9)
    assert harness.wait_for(lambda: controller.core.predictions)
    probe.command(HandCommand.CLOSE, source='emg')
    assert harness.wait_for(lambda: probe.status().active_grasp == 'pinch')
    assert 'classifier' in probe.status().message


def test_close_with_a_stale_prediction_says_so_and_falls_back(graph):
    harness, controller, probe = graph
    probe.predict('pinch', 0.9, age_s=5.0)
    assert harness.wait_for(lambda: controller.core.predictions)
    probe.command(HandCommand.CLOSE, source='emg')
    assert harness.wait_for(lambda: probe.status().state == 'grasping')
    assert probe.status().active_grasp == 'cylindrical'
    assert 'old' in probe.status().message


def test_stop_freezes_at_the_measured_positions(graph):
    harness, controller, probe = graph
    probe.command(HandCommand.GRASP, 'cylindrical', 'gui')
    assert harness.wait_for(lambda: probe.status().state == 'grasping')
    measured = [1.0, 1.5, 1.5, 1.5, 1.5, 0.5]
    probe.measured(measured)
    assert harness.wait_for(lambda: controller.core.measured is not None)
    probe.command(HandCommand.STOP, source='gui')
    assert harness.wait_for(lambda: probe.status().state == 'stopped')
    count = len(probe.setpoints)
    assert harness.wait_for(lambda: len(probe.setpoints) > count + 5)
    assert near(probe.last_setpoint(), measured)


def test_power_down_opens_then_reports_motors_off(graph):
    harness, controller, probe = graph
    probe.command(HandCommand.GRASP, 'hook', 'gui')
    assert harness.wait_for(lambda: probe.status().state == 'grasping')
    probe.command(HandCommand.POWER_DOWN, source='gui')
    assert harness.wait_for(lambda: probe.status().state == 'powered_down', timeout=5.0)
    assert not probe.status().motors_enabled
    assert near(probe.last_setpoint(), [0.0] * 6)
    probe.command(HandCommand.OPEN, source='emg')
    assert harness.wait_for(lambda: probe.status().motors_enabled)


def test_bad_commands_are_refused_and_the_node_carries_on(graph):
    harness, controller, probe = graph
    probe.command(HandCommand.GRASP, 'karate_chop', 'nlu')
    assert harness.wait_for(lambda: 'refused' in probe.status().message)
    probe.command(17, '', 'cli')
    assert harness.wait_for(lambda: 'unknown action 17' in probe.status().message)
    assert probe.status().state == 'open'
    mismatched = GraspPrediction(grasp_id=GraspPrediction.PINCH, grasp='hook')
    mismatched.posteriors = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    mismatched.header.stamp = probe.get_clock().now().to_msg()
    probe.prediction_pub.publish(mismatched)
    bad = JointState(name=['wrist'], position=[1.0])
    probe.state_pub.publish(bad)
    probe.command(HandCommand.GRASP, 'pinch', 'nlu')
    assert harness.wait_for(lambda: probe.status().active_grasp == 'pinch')
    assert controller.core.predictions == [] and controller.core.measured is None


def test_no_setpoints_at_start_until_the_motors_report_then_open_from_there():
    harness = Harness()
    try:
        harness.add(HandControllerNode(
            context=harness.context,
            parameter_overrides=[Parameter('startup_wait_s', value=30.0)]))
        probe = harness.add(Probe(harness.context))
        assert harness.wait_for(lambda: probe.status() is not None)
        assert harness.wait_for(lambda: probe.state_pub.get_subscription_count() >= 1)
        harness.wait_for(lambda: probe.setpoints, timeout=0.3)
        assert probe.setpoints == []                         # silent: motors stay where they are
        closed = [3.0, 4.0, 4.0, 4.0, 4.0, 1.0]
        probe.measured(closed)
        assert harness.wait_for(lambda: probe.setpoints)
        first = probe.setpoints[0].position
        assert all(abs(f - c) < 0.5 for f, c in zip(first, closed))   # from the hand, ramped
        assert harness.wait_for(lambda: probe.status().state == 'opening')
    finally:
        harness.close()


def test_bad_parameters_are_one_line_errors():
    harness = Harness()
    try:
        with pytest.raises(ConfigError, match='fallback must be one of'):
            HandControllerNode(context=harness.context,
                               parameter_overrides=[Parameter('fallback', value='guess')])
        for rate in (float('inf'), float('nan'), 0.0):      # inf was accepted
            with pytest.raises(ConfigError, match='rate_hz must be finite and > 0'):
                HandControllerNode(context=harness.context,
                                   parameter_overrides=[Parameter('rate_hz', value=rate)])
        with pytest.raises(ConfigError, match='cannot read posture table'):
            HandControllerNode(context=harness.context, parameter_overrides=[
                Parameter('postures_file', value='/nonexistent/postures.yaml')])
    finally:
        harness.close()
