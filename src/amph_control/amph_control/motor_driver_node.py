"""Motor driver node of the real hand: /hand/setpoints -> PID -> gpiozero; /hand/motor_states.

Thin wrapper of amph_control.motor_driver.MotorDriver. Safety path: it also listens to
/hand/command itself, so STOP zeroes every motor's duty in the command callback, without
waiting for the hand controller; any other command releases the latch. /hand/status with
motors_enabled=false turns the motors off (POWER_DOWN done). Faults (stalls, lost
setpoints) are logged and published as text on ~/faults (/motor_driver/faults).
"""

import os

from amph_common.node_main import run_node
from amph_msgs.msg import HandCommand, HandStatus
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from amph_control.motor_driver import (HardwareError, load_pin_map, make_pin_factory,
                                       MotorDriver, PIN_FACTORIES, PinMapError)
from amph_control.postures import default_path, load_postures, PostureError

STATUS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ConfigError(Exception):
    """A parameter, the pin map or the GPIO is unusable (one-line message)."""


def default_pins_path():
    """Path of pins.yaml next to the installed (or source) postures.yaml."""
    return os.path.join(os.path.dirname(default_path()), 'pins.yaml')


class MotorDriverNode(Node):
    """ROS wrapper of the motor driver."""

    def __init__(self, pin_factory=None, **kwargs):
        super().__init__('motor_driver', **kwargs)
        d = self._declare
        d('pin_factory', 'default', 'gpiozero pin factory: default (the Raspberry Pi\'s GPIO) '
          'or mock (gpiozero MockFactory, for a machine without GPIO)')
        d('pins_file', '', 'pin map YAML (empty = the installed config/pins.yaml)')
        d('postures_file', '', 'posture table YAML whose limits clamp the targets')
        d('control_rate_hz', 200.0, 'PID loop and /hand/motor_states rate (Hz)')
        d('counts_per_rev', 3.0,
          'encoder steps (full quadrature cycles, as gpiozero counts) per motor revolution')
        d('gear_ratio', 250.0, 'motor revolutions per output-shaft revolution')
        d('kp', 2.5, 'PID proportional gain (duty per rad)')
        d('ki', 1.5, 'PID integral gain (duty per rad s)')
        d('kd', 0.04, 'PID derivative gain (duty per rad/s), on the measurement')
        d('integral_limit', 0.4, 'PID integral clamp (rad s), anti-windup')
        d('derivative_filter_s', 0.01, 'PID derivative low-pass time constant (s)')
        d('stall_duty', 0.6, 'a duty at least this large ...')
        d('stall_time_s', 0.5, '... with no encoder motion for this long cuts the motor (s)')
        d('stall_motion_rad', 0.05, 'less motion than this counts as none (rad)')
        d('setpoint_timeout_s', 0.5, 'no setpoints for this long: hold position (s)')
        p = self.get_parameter
        try:
            rate = float(p('control_rate_hz').value)
            if not 0 < rate < float('inf'):    # inf: a zero-period timer spinning a core
                raise ValueError('control_rate_hz must be finite and > 0')
            kind = p('pin_factory').value
            if pin_factory is None and kind not in PIN_FACTORIES:
                raise ValueError(f'pin_factory must be one of {", ".join(PIN_FACTORIES)}')
            pin_map = load_pin_map(p('pins_file').value or default_pins_path())
            limits = load_postures(p('postures_file').value or None).limits
            factory = pin_factory if pin_factory is not None else make_pin_factory(kind)
            self.core = MotorDriver(
                pin_map, limits, factory,
                counts_per_rev=p('counts_per_rev').value, gear_ratio=p('gear_ratio').value,
                kp=p('kp').value, ki=p('ki').value, kd=p('kd').value,
                integral_limit=p('integral_limit').value,
                derivative_filter_s=p('derivative_filter_s').value,
                stall_duty=p('stall_duty').value, stall_time_s=p('stall_time_s').value,
                stall_motion_rad=p('stall_motion_rad').value,
                setpoint_timeout_s=p('setpoint_timeout_s').value, now=self._now())
        except (HardwareError, PinMapError, PostureError, ValueError) as exc:
            raise ConfigError(f'motor_driver: {exc}') from None
        except Exception as exc:  # gpiozero errors on pin set-up (pin in use, ...)
            raise ConfigError(f'motor_driver: GPIO set-up failed: {type(exc).__name__}: '
                              f'{exc}') from None
        # The safety path first: the executor serves entities in creation order.
        self.create_subscription(HandCommand, '/hand/command', self._on_command,
                                 QoSProfile(depth=10))
        self.create_subscription(HandStatus, '/hand/status', self._on_status, STATUS_QOS)
        self.create_subscription(JointState, '/hand/setpoints', self._on_setpoints,
                                 qos_profile_sensor_data)
        self.state_pub = self.create_publisher(JointState, '/hand/motor_states',
                                               qos_profile_sensor_data)
        self.fault_pub = self.create_publisher(String, '~/faults', QoSProfile(depth=10))
        self.create_timer(1.0 / rate, self._tick)

    def _declare(self, name, default, description):
        self.declare_parameter(name, default, ParameterDescriptor(description=description))

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_command(self, msg):
        if msg.action == HandCommand.STOP:
            self.core.stop()
            self.get_logger().warning(f'STOP from {msg.source or "?"}: every motor at zero duty')
        elif msg.action <= HandCommand.POWER_DOWN:
            self.core.release()

    def _on_status(self, msg):
        if msg.motors_enabled != self.core.enabled:
            self.core.set_enabled(msg.motors_enabled)
            self.get_logger().info('motors ' + ('enabled' if msg.motors_enabled else 'off'))

    def _on_setpoints(self, msg):
        error = self.core.set_setpoints(list(msg.name), list(msg.position), self._now())
        if error:
            self.get_logger().warning(error, throttle_duration_sec=2.0)

    def _tick(self):
        now = self.get_clock().now()
        for fault in self.core.step(now.nanoseconds * 1e-9):
            self.get_logger().warning(fault)
            self.fault_pub.publish(String(data=fault))
        names, positions, velocities, duties = self.core.states()
        msg = JointState()
        msg.header.stamp = now.to_msg()
        msg.name = list(names)
        msg.position = [float(v) for v in positions]
        msg.velocity = [float(v) for v in velocities]
        msg.effort = [float(v) for v in duties]
        self.state_pub.publish(msg)

    def destroy_node(self):
        """Motors off and pins released, then the node."""
        core = getattr(self, 'core', None)
        if core is not None:
            core.stop()
            core.close()
        super().destroy_node()


def main(args=None):
    """Run the motor driver node."""
    return run_node(MotorDriverNode, 'motor_driver', errors=(ConfigError,), args=args)
