"""A pretend hand on gpiozero's MockFactory: reads the H-bridge pins, drives the encoder pins.

For tests and benches of the motor driver without a Raspberry Pi. Each motor's bridge
output is read back from the mock pins themselves (enable PWM x (forward - backward), or
forward PWM - backward PWM when EN is tied high), fed to a motor model, and the resulting
shaft angle is turned into quadrature edges on the encoder's A/B mock pins
(pin.drive_high()/drive_low()), which gpiozero's RotaryEncoder counts as on the real hand.

Plain Python, no rclpy.
"""

import math

#: Quadrature phases (A, B) in the order gpiozero's RotaryEncoder counts as positive steps.
PHASES = ((1, 1), (0, 1), (0, 0), (1, 0))


class FirstOrderMotor:
    """Gear motor as a first-order lag: speed -> duty x no_load_speed with time constant tau.

    `blocked_above`: an angle (rad) the shaft cannot pass while winding (an object in the
    grasp, a jammed tendon): it stops there, as a stalled motor does. `deadband`: duties
    smaller than this do not overcome static friction.
    """

    def __init__(self, no_load_speed=30.0, tau_s=0.03, deadband=0.05, blocked_above=None):
        self.no_load_speed = float(no_load_speed)
        self.tau_s = float(tau_s)
        self.deadband = float(deadband)
        self.blocked_above = blocked_above
        self.angle = 0.0
        self.speed = 0.0

    def step(self, duty, dt):
        """Advance by dt with this duty; return the shaft angle (rad)."""
        drive = 0.0 if abs(duty) < self.deadband else duty
        target = drive * self.no_load_speed
        self.speed += (target - self.speed) * min(1.0, dt / self.tau_s)
        self.angle += self.speed * dt
        if self.blocked_above is not None and self.angle > self.blocked_above:
            self.angle = self.blocked_above
            self.speed = 0.0
        return self.angle


def bridge_output(factory, pins):
    """Signed duty actually on the L293D channel of `pins`, read from the mock pins."""
    def level(pin):
        state = factory.pin(pin).state
        return float(state)
    drive = level(pins.forward) - level(pins.backward)
    if pins.enable is not None:
        drive *= level(pins.enable)
    return drive


class MockHand:
    """The six motors of a MotorDriver built on `factory` (a MockFactory with MockPWMPin)."""

    def __init__(self, driver, factory, models=None, wiring_signs=None):
        self.driver = driver
        self.factory = factory
        self.channels = list(driver.channels)
        self.models = list(models) if models else [FirstOrderMotor() for _ in self.channels]
        # wiring_signs: +1 if a positive bridge output winds the tendon in (angle up).
        self.wiring_signs = list(wiring_signs or [1.0] * len(self.channels))
        self.edges = [0] * len(self.channels)
        self.edges_driven = 0

    def couple(self, max_dt=0.02):
        """Advance the motors inside every driver.step(now), by that step's own dt.

        The motors then turn on exactly the clock of the driver's PID and stall timing, in
        its thread, with the duty the driver last set (as on a real H-bridge). A step after
        a longer pause (a busy test machine) advances the motors by at most max_dt.
        """
        driver = self.driver
        real_step = driver.step

        def step(now):
            dt = float(now) - driver._last_step
            if dt > 0:
                self.advance(min(dt, max_dt))
            return real_step(now)
        driver.step = step
        return self

    def outputs(self):
        """Signed bridge outputs of every channel, as the pins show them."""
        return [bridge_output(self.factory, c.pins) for c in self.channels]

    def advance(self, dt):
        """Run the motor models for dt with the current bridge outputs; emit encoder edges."""
        for i, channel in enumerate(self.channels):
            duty = bridge_output(self.factory, channel.pins) * self.wiring_signs[i]
            angle = self.models[i].step(duty, dt)
            self.set_angle(i, angle)

    def set_angle(self, index, angle):
        """Drive the encoder pins of motor `index` until its count matches `angle` (rad)."""
        channel = self.channels[index]
        rad_per_edge = abs(self.driver.rad_per_step) / 4.0
        sign = -1 if channel.pins.invert_encoder else 1
        target = int(math.floor(sign * angle / rad_per_edge + 0.5))
        a = self.factory.pin(channel.pins.encoder_a)
        b = self.factory.pin(channel.pins.encoder_b)
        while self.edges[index] != target:
            step = 1 if target > self.edges[index] else -1
            old = PHASES[self.edges[index] % 4]
            self.edges[index] += step
            new = PHASES[self.edges[index] % 4]
            for pin, before, after in ((a, old[0], new[0]), (b, old[1], new[1])):
                if before != after:
                    pin.drive_high() if after else pin.drive_low()
            self.edges_driven += 1
