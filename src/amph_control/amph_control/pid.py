"""PID position control of one motor: encoder angle in, PWM duty in [-1, 1] out.

The one implementation shared by the real hand's motor driver (amph_control.motor_driver)
and the simulated motors (amph_sim), so what is tuned in simulation is what runs on the hand.
Plain Python, no rclpy.
"""

import math


class PID:
    """A PID controller with output clamping and conditional-integration anti-windup.

    update(setpoint, measured, dt) returns a duty cycle in [-output_limit, output_limit].
    The derivative acts on the measurement (no kick on setpoint steps) and is low-pass
    filtered with time constant `derivative_filter_s`. While the output is saturated, the
    integral only integrates errors that drive the output back out of saturation.
    """

    def __init__(self, kp, ki=0.0, kd=0.0, output_limit=1.0, integral_limit=None,
                 derivative_filter_s=0.0):
        for name, value in (('kp', kp), ('ki', ki), ('kd', kd), ('output_limit', output_limit)):
            if not math.isfinite(value) or value < 0:
                raise ValueError(f'PID gain {name} must be finite and >= 0, got {value!r}')
        if output_limit == 0:
            raise ValueError('PID output_limit must be > 0')
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.output_limit = float(output_limit)
        self.integral_limit = None if integral_limit is None else abs(float(integral_limit))
        self.derivative_filter_s = max(0.0, float(derivative_filter_s))
        self.reset()

    def reset(self):
        """Forget the integral and derivative history (e.g. after a stop or re-enable)."""
        self.integral = 0.0
        self._last_measured = None
        self._derivative = 0.0
        self.last_output = 0.0

    def update(self, setpoint, measured, dt):
        """Return the duty for this step; ValueError on NaN inputs or dt <= 0."""
        if not (math.isfinite(setpoint) and math.isfinite(measured)):
            raise ValueError(f'PID input is not finite (setpoint={setpoint!r}, '
                             f'measured={measured!r})')
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f'PID dt must be > 0, got {dt!r}')
        error = setpoint - measured
        if self._last_measured is None:
            raw_derivative = 0.0
        else:
            raw_derivative = -(measured - self._last_measured) / dt
        self._last_measured = measured
        if self.derivative_filter_s > 0:
            alpha = dt / (self.derivative_filter_s + dt)
            self._derivative += alpha * (raw_derivative - self._derivative)
        else:
            self._derivative = raw_derivative

        unclamped_without_i = self.kp * error + self.kd * self._derivative
        candidate = self.integral + error * dt
        if self.integral_limit is not None:
            candidate = max(-self.integral_limit, min(self.integral_limit, candidate))
        output = unclamped_without_i + self.ki * candidate
        saturated = abs(output) > self.output_limit
        # Anti-windup: integrate only when not saturated, or when the error unwinds saturation.
        if not saturated or (output > 0) != (error > 0):
            self.integral = candidate
        output = unclamped_without_i + self.ki * self.integral
        output = max(-self.output_limit, min(self.output_limit, output))
        self.last_output = output
        return output
