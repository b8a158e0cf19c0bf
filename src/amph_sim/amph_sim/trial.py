"""One grasp trial: offer the object, close the posture, lift, shake, judge (no rclpy).

The thumb turns to the grasp's opposition first (the hand approaches pre-shaped), then the
object stands at a randomised pose within reach in front of the palm and the grasp's
posture (amph_control's table) is ramped in at the posture's speed, as the hand
controller would, and held until the motors settle; then the hand lifts 12 cm off the
stand in 1 s and shakes (+-2 cm at 2.5 Hz along each axis in turn, peaks of about 0.5 g).
Held means the object is still in the hand at the end: it has moved less than 3 cm
relative to the palm between 0.2 s after the grasp settled and the end of the shake,
i.e. it travelled up with the hand and stayed there.
"""

import math

import numpy as np
import pybullet as pb

from amph_control.postures import MOTOR_NAMES

LIFT_M = 0.12
SHAKE_M = 0.02
SHAKE_HZ = 2.5
HELD_TOLERANCE_M = 0.03


def _palm_relative(world):
    origin, orn = world.palm_pose()
    rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
    return rot.T @ (np.array(world.object_position()) - np.array(origin))


def ramp_to(world, targets, speed, settle_s=0.8, timeout_s=3.0, on_step=None):
    """Ramp setpoints from where they are to `targets` at `speed` rad/s, then settle."""
    model = world.model
    start = dict(model.setpoints)
    distance = max(abs(targets[m] - start[m]) for m in MOTOR_NAMES)
    duration = distance / speed if speed > 0 else 0.0
    t = 0.0
    dt = world.timestep
    while t < duration:
        t += dt
        f = min(1.0, t / duration)
        world.set_setpoints({m: start[m] + f * (targets[m] - start[m]) for m in MOTOR_NAMES})
        world.step()
        if on_step:
            on_step()
    world.set_setpoints(dict(targets))
    # Settle: until the motors stop (or the timeout), and at least settle_s.
    t = 0.0
    while t < timeout_s:
        world.step(4)
        t += 4 * dt
        if t >= settle_s and all(abs(model.motors[m].speed) < 0.05 for m in MOTOR_NAMES):
            break


def lift_hand(world, start, height, seconds=1.0):
    """Move the hand smoothly from `start` by `height` (m, up) in `seconds`; return the end."""
    steps = max(1, int(seconds / world.timestep))
    for i in range(1, steps + 1):
        f = 0.5 - 0.5 * math.cos(math.pi * i / steps)
        world.move_hand(start + (0, 0, height * f))
        world.step()
    return np.array(world.hand_position)


def check_hold(world, hold_s=0.5):
    """Lift the hand as it is, hold, judge, and lower it back; return (held, message).

    The live simulator's version of a trial's test: the object counts as held when it moved
    less than HELD_TOLERANCE_M relative to the palm while lifted LIFT_M off its stand.
    """
    if world.object_position() is None:
        return False, 'no object in front of the palm'
    before = _palm_relative(world)
    start = np.array(world.hand_position)
    lifted = lift_hand(world, start, LIFT_M)
    world.step(int(hold_s / world.timestep))
    moved = float(np.linalg.norm(_palm_relative(world) - before))
    lift_hand(world, lifted, -LIFT_M)
    held = moved < HELD_TOLERANCE_M
    return held, (f'{"held" if held else "dropped"}: moved {moved * 100:.1f} cm relative to '
                  f'the palm while lifted {LIFT_M * 100:.0f} cm')


def run_trial(world, name, targets, speed, seed, snapshot=None):
    """Run one trial of grasp `targets` on object `name`; return a result dict.

    snapshot(world) is called once while the object is lifted (for pictures).
    """
    world.reset_hand()
    # Pre-shape: the thumb turns to its opposition first (as a wearer approaches an object
    # with the hand pre-shaped), then the object is offered and the fingers close.
    preshape = dict(world.model.setpoints, thumb_rotation=targets[-1])
    ramp_to(world, preshape, speed, settle_s=0.2)
    world.place_object(name, randomize=True, seed=seed)
    world.step(24)
    ramp_to(world, dict(zip(MOTOR_NAMES, targets)), speed)
    world.step(int(0.2 / world.timestep))
    closed = _palm_relative(world)        # the grasp as it sits when the hand has closed
    start = np.array(world.hand_position)
    dt = world.timestep
    lifted = lift_hand(world, start, LIFT_M)
    if snapshot:
        world.step(int(0.3 / dt))
        snapshot(world)
    period = int(1.0 / (SHAKE_HZ * dt))
    worst = 0.0
    for axis in range(3):
        for i in range(2 * period):
            offset = np.zeros(3)
            offset[axis] = SHAKE_M * math.sin(2 * math.pi * i / period)
            world.move_hand(lifted + offset)
            world.step()
        worst = max(worst, float(np.linalg.norm(_palm_relative(world) - closed)))
    world.move_hand(lifted)
    world.step(int(0.5 / dt))
    moved = float(np.linalg.norm(_palm_relative(world) - closed))
    height = float(world.object_position()[2] - start[2])
    held = moved < HELD_TOLERANCE_M
    return dict(object=name, seed=seed, held=bool(held), moved_m=round(moved, 4),
                worst_m=round(max(worst, moved), 4), height_m=round(height, 4))
