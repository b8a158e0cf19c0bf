"""Motor driver of the real hand: six DC motors on L293D H-bridges with quadrature encoders.

Plain Python (gpiozero, no rclpy); the node in motor_driver_node.py wraps it. Per motor a
gpiozero Motor on one L293D channel and a gpiozero RotaryEncoder (A/B), and the shared PID
(amph_control.pid) from encoder angle to duty in [-1, 1]. gpiozero's Motor puts the PWM on
the two direction inputs (forward/backward) and holds the optional enable pin high; this
driver also drops that enable pin while the motors are disabled (coasting, no current), so
`enable` may be a GPIO or null (EN tied to 5 V).

Safety, all in this module so it is tested without ROS:

- stop(): zero duty on every motor at once (both inputs low: the L293D brakes), latched
  until release() (any new command).
- set_enabled(False): motors off (and EN low where wired) until enabled again.
- stall protection: |duty| >= stall_duty with less than stall_motion_rad of encoder motion
  for stall_time_s (over at least ten control steps) cuts that motor and reports it; the
  cut clears when the setpoint asks the motor to move the other way, or on clear_faults()
  (a new command).
- targets outside the posture limits are clamped; NaN/inf setpoint messages are refused whole.
- lost setpoints (none for setpoint_timeout_s) hold the position the motor is at.
- until the first setpoint arrives the motors stay off.

Angles: output-shaft radians, 0 where the encoder was when the driver started (start it with
the hand open, tendons slack). `counts_per_rev` is gpiozero encoder steps (full quadrature
cycles, the encoder's pulses per revolution) per motor-shaft revolution; `gear_ratio` is
motor turns per output turn.
"""

from dataclasses import dataclass
import math
import threading
import warnings

import yaml

from amph_control.pid import PID
from amph_control.postures import MOTOR_NAMES

PIN_FACTORIES = ('default', 'mock')


class PinMapError(ValueError):
    """The pin map is missing, malformed or reuses a pin (one-line message)."""


class HardwareError(RuntimeError):
    """No usable GPIO (one-line message with the fix)."""


@dataclass(frozen=True)
class MotorPins:
    """The pins of one motor channel (BCM numbers or gpiozero pin names)."""

    name: str
    forward: object
    backward: object
    enable: object
    encoder_a: object
    encoder_b: object
    invert_encoder: bool = False
    invert_motor: bool = False


def _pin_key(value):
    if isinstance(value, bool):
        raise ValueError
    if isinstance(value, int):
        if not 0 <= value <= 27:
            raise ValueError
        return f'GPIO{value}'
    if isinstance(value, str) and value.strip():
        return value.strip().upper()
    raise ValueError


def parse_pin_map(data, source='<pins>'):
    """Validate a pin map already parsed from YAML; returns MotorPins in MOTOR_NAMES order."""
    if not isinstance(data, dict) or not isinstance(data.get('motors'), dict):
        raise PinMapError(f'{source}: expected a mapping with a `motors` mapping')
    motors = data['motors']
    unknown = sorted(set(motors) - set(MOTOR_NAMES))
    if unknown:
        raise PinMapError(f'{source}: unknown motor(s) {", ".join(unknown)}; '
                          f'valid: {", ".join(MOTOR_NAMES)}')
    used = {}
    result = []
    for name in MOTOR_NAMES:
        entry = motors.get(name)
        if not isinstance(entry, dict):
            raise PinMapError(f'{source}: motor {name} is missing')
        pins = {}
        for role in ('forward', 'backward', 'enable', 'encoder_a', 'encoder_b'):
            value = entry.get(role)
            if role == 'enable' and value is None:
                pins[role] = None
                continue
            try:
                key = _pin_key(value)
            except ValueError:
                raise PinMapError(f'{source}: {name}.{role} = {value!r} is not a BCM pin '
                                  '0..27 or a pin name') from None
            if key in used:
                raise PinMapError(f'{source}: {name}.{role} reuses pin {key} '
                                  f'(already {used[key]})')
            used[key] = f'{name}.{role}'
            pins[role] = value
        flags = {}
        for flag in ('invert_encoder', 'invert_motor'):
            value = entry.get(flag, False)
            if not isinstance(value, bool):
                raise PinMapError(f'{source}: {name}.{flag} must be true or false')
            flags[flag] = value
        result.append(MotorPins(name, **pins, **flags))
    return tuple(result)


def load_pin_map(path):
    """Load and validate a pin map YAML file; PinMapError with a one-line reason."""
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except OSError as exc:
        raise PinMapError(f'cannot read pin map {path}: {exc.strerror}') from exc
    except yaml.YAMLError as exc:
        raise PinMapError(f'pin map {path} is not valid YAML: {exc}') from exc
    return parse_pin_map(data, source=path)


def make_pin_factory(kind):
    """Return a gpiozero pin factory: 'mock' (MockFactory with PWM pins) or 'default'."""
    if kind == 'mock':
        from gpiozero.pins.mock import MockFactory, MockPWMPin
        return MockFactory(pin_class=MockPWMPin)
    if kind != 'default':
        raise HardwareError(f'pin_factory must be one of {", ".join(PIN_FACTORIES)}, '
                            f'got {kind!r}')
    from gpiozero import Device
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            if Device.pin_factory is None:
                Device.pin_factory = Device._default_pin_factory()
            return Device.pin_factory
    except Exception as exc:
        raise HardwareError(
            f'no GPIO pin factory available ({type(exc).__name__}: {exc}); not a Raspberry '
            'Pi? run with pin_factory:=mock (ros2 run amph_control motor_driver '
            '--ros-args -p pin_factory:=mock)') from None


class MotorChannel:
    """One motor: H-bridge output, encoder input, PID and stall/hold bookkeeping."""

    def __init__(self, pins, factory, rad_per_step, pid, limits):
        from gpiozero import Motor, RotaryEncoder
        self.name = pins.name
        self.pins = pins
        self.motor = Motor(pins.forward, pins.backward, enable=pins.enable, pwm=True,
                           pin_factory=factory)
        try:
            self.encoder = RotaryEncoder(pins.encoder_a, pins.encoder_b, max_steps=0,
                                         pin_factory=factory)
        except Exception:
            self.motor.close()
            raise
        self.rad_per_step = rad_per_step * (-1.0 if pins.invert_encoder else 1.0)
        self.motor_sign = -1.0 if pins.invert_motor else 1.0
        self.pid = pid
        self.limits = limits
        self.setpoint = None
        self.duty = 0.0
        self.velocity = 0.0
        self.stalled = False
        self.stall_sign = 0.0
        self._stall_elapsed = None
        self._stall_ref = 0.0
        self._last_angle = self.angle()
        self.hold_logged = False

    def angle(self):
        """Output-shaft angle in rad from the encoder count."""
        return self.encoder.steps * self.rad_per_step

    def drive(self, duty):
        """Apply a duty in [-1, 1] (positive = towards larger angle)."""
        duty = max(-1.0, min(1.0, float(duty)))
        self.duty = duty
        out = duty * self.motor_sign
        if out > 0:
            self.motor.forward(out)
        elif out < 0:
            self.motor.backward(-out)
        else:
            self.motor.stop()

    def set_power(self, on):
        """Drive the L293D enable pin (if wired): low = outputs off, the motor coasts."""
        enable = getattr(self.motor, 'enable_device', None)
        if enable is not None:
            enable.value = bool(on)

    def off(self):
        """Zero duty and forget the PID history."""
        self.drive(0.0)
        self.pid.reset()
        self._stall_elapsed = None

    def close(self):
        """Release the pins."""
        try:
            self.motor.stop()
        finally:
            self.motor.close()
            self.encoder.close()


class MotorDriver:
    """Six motor channels with PID, stop latch, enable, stall cut-off and setpoint timeout."""

    def __init__(self, pin_map, limits, pin_factory, counts_per_rev=3.0, gear_ratio=250.0,
                 kp=2.5, ki=1.5, kd=0.04, integral_limit=0.4, derivative_filter_s=0.01,
                 stall_duty=0.6, stall_time_s=0.5, stall_motion_rad=0.05,
                 setpoint_timeout_s=0.5, velocity_filter_s=0.03, now=0.0):
        for name, value in (('counts_per_rev', counts_per_rev), ('gear_ratio', gear_ratio)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be > 0, got {value!r}')
        for name, value in (('stall_duty', stall_duty), ('stall_time_s', stall_time_s),
                            ('stall_motion_rad', stall_motion_rad),
                            ('setpoint_timeout_s', setpoint_timeout_s)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be > 0, got {value!r}')
        self.rad_per_step = 2.0 * math.pi / (counts_per_rev * gear_ratio)
        self.stall_duty = float(stall_duty)
        self.stall_time_s = float(stall_time_s)
        self.stall_motion_rad = float(stall_motion_rad)
        self.setpoint_timeout_s = float(setpoint_timeout_s)
        self.velocity_filter_s = max(0.0, float(velocity_filter_s))
        self.channels = []
        self._lock = threading.RLock()
        try:
            for pins in pin_map:
                pid = PID(kp, ki, kd, output_limit=1.0, integral_limit=integral_limit,
                          derivative_filter_s=derivative_filter_s)
                self.channels.append(MotorChannel(pins, pin_factory, self.rad_per_step, pid,
                                                  limits[pins.name]))
        except Exception:
            self.close()
            raise
        self.stopped = False
        self.enabled = True
        self.setpoint_time = None
        self.holding = False
        self._last_step = float(now)

    # ---------------------------------------------------------------- commands

    def stop(self):
        """Zero duty on every motor at once; latched until release()."""
        with self._lock:
            self.stopped = True
            for channel in self.channels:
                channel.off()

    def release(self):
        """Leave the stop latch (a new command): hold where each motor is until new setpoints."""
        with self._lock:
            if self.stopped:
                self.stopped = False
                self._hold_here()
            self.clear_faults()

    def set_enabled(self, enabled):
        """Motors off (False) or back on (True), holding where they are."""
        with self._lock:
            enabled = bool(enabled)
            if enabled == self.enabled:
                return
            self.enabled = enabled
            for channel in self.channels:
                channel.off()
                channel.set_power(enabled)
            if enabled:
                self._hold_here()

    def clear_faults(self):
        """Clear every stall cut-off."""
        with self._lock:
            for channel in self.channels:
                channel.stalled = False
                channel._stall_elapsed = None

    def _hold_here(self):
        for channel in self.channels:
            channel.pid.reset()
            if channel.setpoint is not None:
                channel.setpoint = channel.angle()

    def set_setpoints(self, names, positions, now):
        """Set targets by motor name (empty names = MOTOR_NAMES order); error string or None."""
        names = list(names) or list(MOTOR_NAMES[:len(positions)])
        if len(names) != len(positions):
            return f'setpoints refused: {len(names)} names but {len(positions)} positions'
        by_name = {c.name: c for c in self.channels}
        unknown = [n for n in names if n not in by_name]
        if unknown:
            return f'setpoints refused: unknown motor(s) {", ".join(unknown)}'
        if not all(math.isfinite(p) for p in positions):
            return 'setpoints refused: a position is not finite (NaN or inf)'
        with self._lock:
            clamped = []
            for name, value in zip(names, positions):
                channel = by_name[name]
                low, high = channel.limits
                target = min(high, max(low, float(value)))
                if target != value:
                    clamped.append(name)
                channel.setpoint = target
                channel.hold_logged = False
            self.setpoint_time = float(now)
            self.holding = False
        if clamped:
            return f'setpoints clamped to limits: {", ".join(clamped)}'
        return None

    # ---------------------------------------------------------------- control loop

    def step(self, now):
        """One control period: read encoders, PID, drive. Returns a list of fault messages."""
        faults = []
        with self._lock:
            dt = float(now) - self._last_step
            self._last_step = float(now)
            if dt <= 0:
                return faults
            if (self.setpoint_time is not None and not self.holding
                    and now - self.setpoint_time > self.setpoint_timeout_s):
                self.holding = True
                for channel in self.channels:
                    if channel.setpoint is not None:
                        channel.setpoint = channel.angle()
                faults.append(f'no setpoints for {self.setpoint_timeout_s:g} s: holding '
                              'position')
            for channel in self.channels:
                angle = channel.angle()
                raw_velocity = (angle - channel._last_angle) / dt
                channel._last_angle = angle
                if self.velocity_filter_s > 0:
                    alpha = dt / (self.velocity_filter_s + dt)
                    channel.velocity += alpha * (raw_velocity - channel.velocity)
                else:
                    channel.velocity = raw_velocity
                if self.stopped or not self.enabled or channel.setpoint is None:
                    if channel.duty != 0.0:
                        channel.off()
                    continue
                error = channel.setpoint - angle
                if channel.stalled:
                    if (error * channel.stall_sign < 0
                            and abs(error) > self.stall_motion_rad):
                        channel.stalled = False        # asked to move the other way
                        channel.pid.reset()
                    else:
                        continue
                duty = channel.pid.update(channel.setpoint, angle, dt)
                channel.drive(duty)
                fault = self._check_stall(channel, angle, dt)
                if fault:
                    faults.append(fault)
        return faults

    def _check_stall(self, channel, angle, dt):
        # Time at high duty without motion, counted in control steps of at most a tenth of
        # stall_time_s: a control loop that was itself held up (a busy machine) is no
        # evidence that the motor did not turn.
        if abs(channel.duty) < self.stall_duty:
            channel._stall_elapsed = None
            return None
        if (channel._stall_elapsed is None
                or abs(angle - channel._stall_ref) >= self.stall_motion_rad):
            channel._stall_elapsed = 0.0
            channel._stall_ref = angle
            return None
        channel._stall_elapsed += min(dt, 0.1 * self.stall_time_s)
        if channel._stall_elapsed < self.stall_time_s:
            return None
        channel.stall_sign = 1.0 if channel.duty > 0 else -1.0
        duty = channel.duty
        channel.off()
        channel.stalled = True
        return (f'{channel.name} stalled (duty {duty:+.2f}, no motion for '
                f'{self.stall_time_s:g} s at {angle:.2f} rad): motor cut')

    # ---------------------------------------------------------------- state

    def states(self):
        """Return (names, positions rad, velocities rad/s, duties) in MOTOR_NAMES order."""
        with self._lock:
            return (tuple(c.name for c in self.channels),
                    tuple(c.angle() for c in self.channels),
                    tuple(c.velocity for c in self.channels),
                    tuple(c.duty for c in self.channels))

    def close(self):
        """Motors off and pins released."""
        for channel in self.channels:
            try:
                channel.close()
            except Exception:
                pass
        self.channels = []
