"""One grasp trial: offer the object, execute the grasp, lift, shake, judge (no rclpy).

The object stands at a randomised pose within reach in front of the palm; the grasp is
executed by amph_control's HandController (the same code as the live system, at its node's
50 Hz default rate): the thumb pre-shapes to the grasp's opposition, then the fingers close
at the posture's speed, and the posture is held until the motors settle. Then the hand lifts
12 cm off the stand in 1 s and shakes (+-2 cm at 2.5 Hz along each axis in turn, peaks of
about 0.5 g). Held means the object is still in the hand at the end: it has moved less
than 3 cm relative to the palm between 0.2 s after the grasp settled and the end of the
shake, i.e. it travelled up with the hand and stayed there.
"""

import math

import numpy as np
import pybullet as pb

from amph_control.hand_controller import HOLDING, HandController
from amph_control.postures import load_postures, MOTOR_NAMES

LIFT_M = 0.12
SHAKE_M = 0.02
SHAKE_HZ = 2.5
HELD_TOLERANCE_M = 0.03
CONTROL_HZ = 50.0          # the hand_controller node's default rate_hz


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


def execute_grasp(world, grasp, table=None, settle_s=0.8, timeout_s=6.0):
    """Execute `grasp` with amph_control's HandController, as the live system does.

    The controller runs at CONTROL_HZ on the simulated time, reading the simulated encoders;
    its setpoints drive the simulated motors. Returns once it holds and the motors have
    stopped (at least settle_s after it holds), or after timeout_s; returns the controller.
    """
    table = table or load_postures()
    controller = HandController(table, now=world.sim_time)
    controller.set_measured(world.motor_states()[0], world.sim_time)
    error = controller.command('grasp', grasp, 'grasp_trial', now=world.sim_time)
    if error:
        raise ValueError(error)
    per_tick = max(1, int(round(1.0 / (CONTROL_HZ * world.timestep))))
    start, held_since = world.sim_time, None
    while world.sim_time - start < timeout_s:
        now = world.sim_time
        controller.set_measured(world.motor_states()[0], now)
        world.set_setpoints(dict(zip(MOTOR_NAMES, controller.step(now))))
        world.step(per_tick)
        if controller.state == HOLDING:
            held_since = now if held_since is None else held_since
            if now - held_since >= settle_s and all(
                    abs(world.model.motors[m].speed) < 0.05 for m in MOTOR_NAMES):
                break
    return controller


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


def run_trial(world, name, grasp, seed, table=None, snapshot=None):
    """Run one trial of `grasp` (a posture of `table`) on object `name`; return a dict.

    snapshot(world) is called once while the object is lifted (for pictures).
    """
    world.reset_hand()
    world.place_object(name, randomize=True, seed=seed)
    world.step(24)
    execute_grasp(world, grasp, table)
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
