"""Tendon, spring and DC gear-motor model of the hand (plain Python, no pybullet, no rclpy).

PyBullet has no tendons, so they are modelled here and turned into joint torques:

- each finger motor winds a cord on a spool: excursion = spool radius x motor angle;
- the cord pulls only when taut: tension = stiffness x stretch (+ damping x stretch rate),
  stretch = excursion - sum(moment arm x joint angle); a slack cord pulls nothing;
- each flexion joint feels tension x its moment arm, minus its extension spring (the
  paper's 0.42 in-lb torsion springs) and viscous damping;
- the motors are DC gear motors (130 RPM no-load, a stall torque; PWM duty -> voltage,
  back-EMF) read by quadrature encoders and driven by amph_control.pid.PID, the same PID
  code as the real hand's motor driver;
- the thumb rotation motor turns its joint through a stiff (slightly compliant) gear train.

Units: SI (m, rad, N, N m, s). Motor angles are output-shaft angles (after the gearbox).
"""

from dataclasses import dataclass, field, replace
import math

from amph_control.pid import PID
from amph_control.postures import MOTOR_NAMES

from amph_sim.hand_model import FINGER_RADIUS, ROTATION_JOINT, TENDON_JOINTS

IN_LB = 0.112985              # N m per inch-pound


@dataclass
class MotorParams:
    """A micro metal gear motor like the paper's (130 RPM no-load at 6 V).

    The stall torque (0.39 N m = 4 kg cm) is that class of motor's datasheet figure
    (e.g. a 250:1 high-power micro metal gearmotor at 6 V); inertia is output-referred.
    """

    no_load_speed: float = 130 * 2 * math.pi / 60     # rad/s at full duty
    stall_torque: float = 0.39                          # N m at full duty, at rest
    supply_voltage: float = 6.0                         # V at duty 1
    inertia: float = 2.0e-4                             # kg m^2 at the output shaft
    friction_torque: float = 0.004                      # N m, gearbox Coulomb friction
    encoder_counts_per_rev: int = 3000                  # 12 CPR x 250:1, both edges


@dataclass
class TendonParams:
    """One flexor cord: spool, stiffness (cord and routing compliance) and moment arms."""

    moment_arms: tuple = (0.010, 0.008, 0.006)          # m, proximal joint first
    spool_radius: float = 0.006                         # m
    stiffness: float = 1000.0                           # N/m
    damping: float = 0.5                                # N s/m, only while taut
    slack: float = 0.0                                  # m of cord to take up first


@dataclass
class SpringParams:
    """The extension spring and damping of one flexion joint.

    0.42 in-lb at 90 degrees of deflection (the paper's torsion springs), preloaded so an
    unloaded finger rests against its extension stop.
    """

    stiffness: float = 0.42 * IN_LB / (math.pi / 2)     # N m/rad
    rest_angle: float = -0.15                           # rad (preload: rest beyond 0)
    damping: float = 4e-5                               # N m s/rad
    friction: float = 0.001                             # N m, hinge Coulomb friction


@dataclass
class GearParams:
    """The thumb rotation motor's gear train to its joint."""

    stiffness: float = 1.2                              # N m/rad
    damping: float = 0.006                              # N m s/rad


DEFAULT_PID = dict(kp=2.0, ki=1.0, kd=0.02, output_limit=1.0, integral_limit=0.5,
                   derivative_filter_s=0.01)


class GearMotor:
    """A DC gear motor: torque = stall x (duty - speed / no-load speed), back-EMF included."""

    def __init__(self, params=None):
        self.params = params or MotorParams()
        self.angle = 0.0
        self.speed = 0.0

    def torque(self, duty, speed=None):
        """Return the electromagnetic output torque at `duty` and `speed` (N m)."""
        p = self.params
        speed = self.speed if speed is None else speed
        return p.stall_torque * (max(-1.0, min(1.0, duty)) - speed / p.no_load_speed)

    def step(self, duty, load_torque, dt):
        """Advance by dt with `load_torque` opposing positive rotation; return the speed.

        Back-EMF damping is integrated implicitly (stable at any dt); Coulomb friction
        holds the shaft at rest until the net torque exceeds it.
        """
        p = self.params
        duty = max(-1.0, min(1.0, duty))
        drive = p.stall_torque * duty - load_torque
        emf = p.stall_torque / p.no_load_speed
        if self.speed == 0.0 and abs(drive) <= p.friction_torque:
            return 0.0
        moving = self.speed if self.speed != 0.0 else drive
        drive -= math.copysign(p.friction_torque, moving)
        new_speed = (self.speed + dt * drive / p.inertia) / (1.0 + dt * emf / p.inertia)
        if self.speed != 0.0 and (new_speed > 0) != (self.speed > 0):
            new_speed = 0.0                       # friction stops it rather than reverses
        self.speed = new_speed
        self.angle += new_speed * dt
        return new_speed


class Encoder:
    """A quadrature encoder on the output shaft: angle quantised to its counts."""

    def __init__(self, counts_per_rev):
        self.step_rad = 2 * math.pi / counts_per_rev
        self.counts = 0

    def read(self, angle):
        """Return the measured angle (rad) for the true shaft angle."""
        self.counts = math.floor(angle / self.step_rad + 0.5)
        return self.counts * self.step_rad


class Tendon:
    """One flexor cord on a spool, pulling a chain of joints through their moment arms."""

    def __init__(self, params=None, spring=None):
        self.params = params or TendonParams()
        self.spring = spring or SpringParams()

    def stretch(self, motor_angle, joint_angles):
        """Return how far the cord is stretched (m); negative means slack."""
        p = self.params
        taken = sum(r * q for r, q in zip(p.moment_arms, joint_angles))
        return p.spool_radius * motor_angle - taken - p.slack

    def tension(self, motor_angle, motor_speed, joint_angles, joint_speeds):
        """Return how hard the cord pulls (N): zero when slack, never negative."""
        p = self.params
        stretch = self.stretch(motor_angle, joint_angles)
        if stretch <= 0.0:
            return 0.0
        rate = p.spool_radius * motor_speed - sum(
            r * v for r, v in zip(p.moment_arms, joint_speeds))
        return max(0.0, p.stiffness * stretch + p.damping * rate)

    def joint_torques(self, tension, joint_angles, joint_speeds):
        """Return each joint's torque: tension x moment arm - spring - damping."""
        s = self.spring
        return [r * tension - s.stiffness * (q - s.rest_angle) - s.damping * v
                for r, q, v in zip(self.params.moment_arms, joint_angles, joint_speeds)]

    def static_equilibrium(self, motor_angle):
        """Return (tension, joint angles) at rest without contact, ignoring joint limits.

        Solves r_j T = k_s (q_j - q_rest) for every joint together with
        T = k (r_s theta - sum r_j q_j - slack), or T = 0 if that would be slack.
        """
        p, s = self.params, self.spring
        arms = p.moment_arms
        free = p.spool_radius * motor_angle - p.slack - s.rest_angle * sum(arms)
        tension = max(0.0, p.stiffness * free
                      / (1.0 + p.stiffness * sum(r * r for r in arms) / s.stiffness))
        return tension, [s.rest_angle + r * tension / s.stiffness for r in arms]


#: Each finger's cord moment arms and spool radius relative to finger_tendon's (the index's):
#: a cord runs along the finger's palmar side, so its distance from the joint axes scales
#: with the finger's thickness (hand_model.FINGER_RADIUS; ring 0.947, little 0.842). The
#: spool scales alike, so a motor angle still flexes the free finger as far (nearly: the
#: cord is a little softer in joint terms, k a^2) and the stall grip torque (arm x stall
#: torque / spool) is unchanged. It also brings the little finger's fastest cord mode under
#: the explicit limit at 240 Hz (bench_sim.py --cord-modes).
ARM_SCALE = {f'{f}_flex': FINGER_RADIUS[f] / FINGER_RADIUS['index']
             for f in ('index', 'middle', 'ring', 'little')}


@dataclass
class HandParams:
    """Everything the hand model needs; defaults are the documented values above."""

    motor: MotorParams = field(default_factory=MotorParams)
    thumb_tendon: TendonParams = field(default_factory=lambda: TendonParams(
        moment_arms=(0.010, 0.008)))
    finger_tendon: TendonParams = field(default_factory=TendonParams)
    spring: SpringParams = field(default_factory=SpringParams)
    gear: GearParams = field(default_factory=GearParams)
    pid: dict = field(default_factory=lambda: dict(DEFAULT_PID))
    pid_divider: int = 1      # PIDs update every this many model steps (2: 120 Hz at 240)
    #: N m s/rad: when above 0, step() also applies the hinges' Coulomb friction itself, as
    #: -clip(this x joint speed, +-spring.friction) on every joint (explicit; for a World
    #: with hinge_friction=False, whose velocity motors then solve no friction). 0: off.
    explicit_friction_damping: float = 0.0
    #: {motor: factor} on finger_tendon's moment arms and spool radius (ARM_SCALE; {}: every
    #: finger as finger_tendon, the model before).
    arm_scale: dict = field(default_factory=lambda: dict(ARM_SCALE))

    def tendon_params(self, motor):
        """Return the TendonParams of tendon `motor` (thumb_tendon, or finger_tendon scaled)."""
        if motor == 'thumb_flex':
            return self.thumb_tendon
        a = self.arm_scale.get(motor, 1.0)
        if a == 1.0:
            return self.finger_tendon
        t = self.finger_tendon
        return replace(t, moment_arms=tuple(a * r for r in t.moment_arms),
                       spool_radius=a * t.spool_radius)


class TendonHand:
    """Six motors with encoders and PIDs, five tendons, one geared rotation joint.

    step(joint_angles, joint_speeds, dt) runs the PIDs on the encoder angles, advances the
    motors against their cord (or gear) loads and returns the torque to apply to every
    joint (dict joint name -> N m); step_lists() does the same on lists in a fixed joint
    order (the simulator's fast path). The PIDs update every `pid_divider` steps (default
    every step; 2 runs them at 120 Hz for 240 Hz physics, near the real driver's 200 Hz
    loop, and saves about 2 % of a step) and their duty is held in between (zero-order
    hold, as a PWM driver does); the motors and cords advance at every step.
    """

    def __init__(self, params=None):
        self.params = params or HandParams()
        p = self.params
        self.motors = {m: GearMotor(p.motor) for m in MOTOR_NAMES}
        self.encoders = {m: Encoder(p.motor.encoder_counts_per_rev) for m in MOTOR_NAMES}
        self.pids = {m: PID(**p.pid) for m in MOTOR_NAMES}
        self.tendons = {m: Tendon(p.tendon_params(m), p.spring) for m in TENDON_JOINTS}
        self.setpoints = {m: 0.0 for m in MOTOR_NAMES}
        self.duty = {m: 0.0 for m in MOTOR_NAMES}
        self.tension = {m: 0.0 for m in TENDON_JOINTS}
        self.measured = {m: 0.0 for m in MOTOR_NAMES}
        self.measured_speed = {m: 0.0 for m in MOTOR_NAMES}
        self.enabled = True
        self.pid_divider = max(1, int(p.pid_divider))
        self._count = 0
        self._order = None

    def reset(self, angles=None):
        """Put every motor at rest at `angles` (dict, default 0) and clear the PIDs."""
        for m in MOTOR_NAMES:
            angle = float((angles or {}).get(m, 0.0))
            self.motors[m].angle, self.motors[m].speed = angle, 0.0
            self.setpoints[m] = angle
            self.measured[m] = self.encoders[m].read(angle)
            self.measured_speed[m] = 0.0
            self.duty[m] = 0.0
            self.pids[m].reset()
        for m in self.tension:
            self.tension[m] = 0.0
        self._count = 0

    def set_enabled(self, enabled):
        """Enable or disable the motor drivers (disabled: zero duty, PIDs reset)."""
        enabled = bool(enabled)
        if enabled != self.enabled:
            for pid in self.pids.values():
                pid.reset()
        if not enabled:
            self.duty = {m: 0.0 for m in MOTOR_NAMES}
        self.enabled = enabled

    def freeze(self):
        """Hold every motor where it is measured now (STOP)."""
        for m in MOTOR_NAMES:
            self.setpoints[m] = self.measured[m]

    def set_setpoints(self, targets):
        """Set motor targets from a dict name -> rad (unknown names: ValueError)."""
        for name, value in targets.items():
            if name not in self.setpoints:
                raise ValueError(f'unknown motor {name!r}; valid: {", ".join(MOTOR_NAMES)}')
            if not math.isfinite(value):
                raise ValueError(f'setpoint for {name} is not finite: {value!r}')
        self.setpoints.update({k: float(v) for k, v in targets.items()})

    def step(self, joint_angles, joint_speeds, dt):
        """Advance the motors by dt; return the joint torques (dict joint -> N m)."""
        names = tuple(joint_angles)
        torques = self.step_lists(names, [joint_angles[n] for n in names],
                                  [joint_speeds[n] for n in names], dt)
        return dict(zip(names, torques))

    def _plan(self, names):
        """Precompute, per motor, what step_lists needs (for joints in `names` order)."""
        index = {n: i for i, n in enumerate(names)}
        plan = []
        for m in MOTOR_NAMES:
            if m == 'thumb_rotation':
                plan.append((m, None, index[ROTATION_JOINT], None, None))
            else:
                joints = [index[j] for j in TENDON_JOINTS[m]]
                plan.append((m, self.tendons[m], joints, self.tendons[m].params,
                             self.tendons[m].spring))
        self._order, self._steps = tuple(names), plan

    def step_lists(self, names, angles, speeds, dt):
        """Advance the motors by dt; joint angles/speeds and torques are in `names` order."""
        if self._order != tuple(names):
            self._plan(names)
        update_pid = self._count % self.pid_divider == 0
        self._count += 1
        torques = [0.0] * len(angles)
        gear = self.params.gear
        for m, tendon, joints, p, spring in self._steps:
            motor = self.motors[m]
            if update_pid:
                duty = (self.pids[m].update(self.setpoints[m], self.measured[m],
                                            dt * self.pid_divider)
                        if self.enabled else 0.0)
                self.duty[m] = duty
            else:
                duty = self.duty[m] if self.enabled else 0.0
            if tendon is None:
                q, v = angles[joints], speeds[joints]
                torque = gear.stiffness * (motor.angle - q) + gear.damping * (motor.speed - v)
                motor.step(duty, torque, dt)
                torques[joints] = torque
            else:
                arms = p.moment_arms
                qs = [angles[j] for j in joints]
                vs = [speeds[j] for j in joints]
                stretch = p.spool_radius * motor.angle - p.slack
                rate = p.spool_radius * motor.speed
                for r, q, v in zip(arms, qs, vs):
                    stretch -= r * q
                    rate -= r * v
                tension = (max(0.0, p.stiffness * stretch + p.damping * rate)
                           if stretch > 0.0 else 0.0)
                self.tension[m] = tension
                motor.step(duty, tension * p.spool_radius, dt)
                k, rest, c = spring.stiffness, spring.rest_angle, spring.damping
                for j, r, q, v in zip(joints, arms, qs, vs):
                    torques[j] = r * tension - k * (q - rest) - c * v
            previous = self.measured[m]
            measured = self.encoders[m].read(motor.angle)
            self.measured[m] = measured
            self.measured_speed[m] += 0.2 * ((measured - previous) / dt
                                             - self.measured_speed[m])
        b = self.params.explicit_friction_damping
        if b > 0.0:
            f = self.params.spring.friction
            for i, v in enumerate(speeds):
                torques[i] -= max(-f, min(f, b * v))
        return torques
