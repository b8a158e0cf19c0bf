"""Hand controller node: /hand/command + /grasp/prediction -> ramped /hand/setpoints.

Thin wrapper of amph_control.hand_controller.HandController. Setpoints go out at
`rate_hz` and at once after every command (so STOP and the first setpoint of a grasp do not
wait for the next tick); /hand/status goes out on every change (reliable, transient local).
"""


from amph_common import GRASPS
from amph_common.node_main import run_node
from amph_msgs.msg import GraspPrediction, HandCommand, HandStatus
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from sensor_msgs.msg import JointState

from amph_control.hand_controller import FALLBACKS, HandController
from amph_control.postures import load_postures, MOTOR_NAMES, PostureError

STATUS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ConfigError(Exception):
    """A parameter or the posture table is unusable (one-line message)."""


def stamp_seconds(stamp):
    """Return a builtin_interfaces/Time as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


class HandControllerNode(Node):
    """ROS wrapper of the hand controller state machine."""

    def __init__(self, **kwargs):
        super().__init__('hand_controller', **kwargs)
        describe = self._declare
        describe('postures_file', '', 'posture table YAML (empty = the installed one)')
        describe('rate_hz', 50.0, 'setpoint publication rate (Hz)')
        describe('confidence_threshold', 0.6,
                 'a prediction is used for CLOSE only if its grasp posterior is at least this')
        describe('max_prediction_age_s', 1.0,
                 'a prediction is used for CLOSE only if its image is at most this old (s)')
        describe('fallback', 'last_used',
                 'CLOSE without a usable prediction: last_used (the last grasp, else '
                 'default_grasp) or wait (for a confident prediction up to wait_timeout_s)')
        describe('default_grasp', 'cylindrical',
                 'grasp for the last_used fallback when no grasp was used yet (empty = none)')
        describe('wait_timeout_s', 3.0, 'how long the wait fallback waits (s)')
        describe('measured_timeout_s', 0.5,
                 'STOP freezes at measured positions younger than this, else at the setpoints')
        describe('settle_tolerance_rad', 0.1,
                 'opening/powering down ends when every motor is measured this close to open')
        describe('settle_timeout_s', 2.0,
                 '... or this long after the setpoints got there (a stuck finger)')
        describe('startup_wait_s', 1.0,
                 'at start, publish setpoints only once motor states or a command arrived, '
                 'or after this long (so a closed hand opens from where it is, ramped)')
        p = self.get_parameter
        try:
            table = load_postures(p('postures_file').value or None)
            if p('fallback').value not in FALLBACKS:
                raise ValueError(f'fallback must be one of {", ".join(FALLBACKS)}')
            rate = float(p('rate_hz').value)
            if not 0 < rate < float('inf'):    # inf: a zero-period timer spinning a core
                raise ValueError('rate_hz must be finite and > 0')
            self.core = HandController(
                table, confidence_threshold=p('confidence_threshold').value,
                max_prediction_age_s=p('max_prediction_age_s').value,
                fallback=p('fallback').value, default_grasp=p('default_grasp').value,
                wait_timeout_s=p('wait_timeout_s').value,
                measured_timeout_s=p('measured_timeout_s').value,
                settle_tolerance_rad=p('settle_tolerance_rad').value,
                settle_timeout_s=p('settle_timeout_s').value, now=self._now())
        except (PostureError, ValueError) as exc:
            raise ConfigError(f'hand_controller: {exc}') from None
        self._status_version = -1
        self._start = self._now()
        self._startup_wait_s = float(p('startup_wait_s').value)
        # Commands first: the executor serves entities in creation order.
        self.create_subscription(HandCommand, '/hand/command', self._on_command,
                                 QoSProfile(depth=10))
        self.create_subscription(GraspPrediction, '/grasp/prediction', self._on_prediction,
                                 QoSProfile(depth=10))
        self.create_subscription(JointState, '/hand/motor_states', self._on_motor_states,
                                 qos_profile_sensor_data)
        self.setpoint_pub = self.create_publisher(JointState, '/hand/setpoints',
                                                  qos_profile_sensor_data)
        self.status_pub = self.create_publisher(HandStatus, '/hand/status', STATUS_QOS)
        self.create_timer(1.0 / rate, self._tick)
        self._publish()

    def _declare(self, name, default, description):
        self.declare_parameter(name, default, ParameterDescriptor(description=description))

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    # ---------------------------------------------------------------- callbacks

    def _on_command(self, msg):
        error = self.core.command(int(msg.action), msg.grasp, msg.source, self._now())
        self._publish()                 # setpoints first, the log after
        if error:
            self.get_logger().warning(f'command from {msg.source or "?"} refused: {error}')
        else:
            self.get_logger().info(f'{self.core.state}: {self.core.message}')

    def _on_prediction(self, msg):
        index = int(msg.grasp_id)
        name = msg.grasp.strip().lower() or (GRASPS[index] if index < len(GRASPS) else '')
        if index >= len(GRASPS) or name != GRASPS[index]:
            self.get_logger().warning(
                f'prediction ignored: grasp {msg.grasp!r} does not match grasp_id {index}',
                throttle_duration_sec=5.0)
            return
        confidence = float(msg.posteriors[index])
        error = self.core.add_prediction(name, confidence, stamp_seconds(msg.header.stamp),
                                         self._now())
        if error:
            self.get_logger().warning(error, throttle_duration_sec=5.0)
        if self.core.version != self._status_version:
            self._publish()

    def _on_motor_states(self, msg):
        try:
            if msg.name:
                index = {n: i for i, n in enumerate(msg.name)}
                positions = [msg.position[index[n]] for n in MOTOR_NAMES]
            else:
                positions = list(msg.position)
        except (KeyError, IndexError):
            self.get_logger().warning('motor states ignored: names do not cover '
                                      f'{", ".join(MOTOR_NAMES)}', throttle_duration_sec=5.0)
            return
        error = self.core.set_measured(positions, self._now())
        if error:
            self.get_logger().warning(error, throttle_duration_sec=5.0)

    def _tick(self):
        self._publish()

    # ---------------------------------------------------------------- output

    def _publish(self):
        now = self.get_clock().now()
        seconds = now.nanoseconds * 1e-9
        setpoints = self.core.step(seconds)
        msg = JointState()
        msg.header.stamp = now.to_msg()
        if self.core.started or seconds - self._start >= self._startup_wait_s:
            msg.name = list(MOTOR_NAMES)
            msg.position = [float(v) for v in setpoints]
            self.setpoint_pub.publish(msg)
        if self.core.version != self._status_version:
            self._status_version = self.core.version
            status = self.core.status()
            out = HandStatus()
            out.header.stamp = msg.header.stamp
            out.state = status.state
            out.active_grasp = status.active_grasp
            out.source = status.source
            out.message = status.message
            out.motors_enabled = status.motors_enabled
            self.status_pub.publish(out)


def main(args=None):
    """Run the hand controller node."""
    return run_node(HandControllerNode, 'hand_controller', errors=(ConfigError,), args=args)
