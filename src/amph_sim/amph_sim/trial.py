"""One grasp trial: offer the object, execute the grasp, lift, shake, judge (no rclpy).

The object stands at a randomised pose within reach in front of the palm (a handle offered
for a hook grasp: around the straight fingers, see offer_through_handle); the grasp is
executed by amph_control's HandController (the same code as the live system, at its node's
50 Hz default rate): the thumb pre-shapes to the grasp's opposition, then the fingers close
at the posture's speed, and the posture is held until the motors settle. Then the hand lifts
12 cm off the stand in 1 s and shakes (+-2 cm at 2.5 Hz along each axis in turn, peaks of
about 0.5 g). Held means the object is still in the hand at the end: it has moved less
than 3 cm relative to the palm between 0.2 s after the grasp settled and the end of the
shake, i.e. it travelled up with the hand and stayed there.
"""

from dataclasses import dataclass
import math
import random

import numpy as np
import pybullet as pb

from amph_control.hand_controller import HOLDING, HandController
from amph_control.postures import load_postures, MOTOR_NAMES

from amph_sim import objects

LIFT_M = 0.12
SHAKE_M = 0.02
SHAKE_HZ = 2.5
HELD_TOLERANCE_M = 0.03
CONTROL_HZ = 50.0          # the hand_controller node's default rate_hz
SETTLE_S = 0.8             # a grasp is judged no sooner than this after the hand holds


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


def execute_grasp(world, grasp, table=None, settle_s=SETTLE_S, timeout_s=6.0):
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


@dataclass(frozen=True)
class Handle:
    """Where a handle's opening is, for a hook grasp through it.

    anchor: a mesh-frame point in the opening, midway between the body and the bar, at the
    height of the middle of the finger stack; yaw: the object's turn on its stand that
    points the opening along the fingers (bar on their palmar side, body on their back);
    palm: the palm-frame point the anchor is put at (on the fingers' axis, x = 0.004).
    """

    anchor: tuple
    yaw: float
    palm: tuple


_PITCHER_AXIS = objects.PITCHER_AXIS      # the body's axis in the mesh
_PITCHER_HANDLE_DEG = 42.0                # the bar's direction round it (36-48 deg)

#: Handles offered for a hook. The pitcher's opening is 2.1-2.5 cm between body and bar (the
#: mesh; 2.1 cm in its upper third) and 9.9 cm tall (z 0.104-0.203 m); the fingers are
#: 1.6-1.9 cm thick and stack 7.7 cm. Its centre line is 7.05 cm from the axis; the stack's
#: top (the index) 1.3 cm under the upper junction; the bar on the proximal phalanges
#: just short of the PIP joints (palm z 0.123, PIP at 0.135) so that the PIP and DIP
#: joints curl round it, and the back of the palm clears the body (it needs z >= 0.121).
HANDLES = {
    '019_pitcher_base': Handle(
        anchor=(_PITCHER_AXIS[0] + 0.0705 * math.cos(math.radians(_PITCHER_HANDLE_DEG)),
                _PITCHER_AXIS[1] + 0.0705 * math.sin(math.radians(_PITCHER_HANDLE_DEG)),
                0.1515),
        yaw=-math.radians(_PITCHER_HANDLE_DEG), palm=(0.004, 0.0, 0.123)),
}


def offer(world, name, seed, randomize=True):
    """Open the hand at once and offer `name` at a trial's pose (seeded); return the spec.

    The pose is the object's own (objects.py: its place or offset in the palm frame, yaw
    and stand), jittered by `seed` when randomize; the object then rests 0.1 s on its stand.
    An object with a handle in HANDLES is offered through it instead (offer_through_handle).
    grasp_trial and the live simulator's /sim/place_object both offer objects this way.
    """
    world.reset_hand()
    if name in HANDLES:
        return offer_through_handle(world, name, seed, randomize)
    spec = world.place_object(name, randomize=randomize, seed=seed)
    world.step(24)
    return spec


def offer_through_handle(world, name, seed, randomize=True):
    """Offer `name` with its handle's opening round the straight fingers (a hook grasp).

    Where a wearer's slide ends: the fingers, extended, through the handle (the bar on
    their palmar side, the body behind them) up to the proximal phalanges, the object
    still on its stand. When randomize, the object is shifted by `seed` +-3 mm along the
    fingers and vertically, +-0.5 mm across the opening (it has about 1 mm of play round
    the index) and turned +-2 degrees. Rests 0.1 s. The slide itself is not simulated:
    the index has under 1 mm of play in the opening's upper third, so its friction drags
    the pitcher along (2 cm, until the bar sits at the PIP joints, where flexing buckles
    the fingers).
    """
    handle = HANDLES[name]
    spec = world.load_object(name)
    jitter, yaw = np.zeros(3), handle.yaw
    if randomize:
        rng = random.Random(seed)
        jitter = np.array((rng.uniform(-0.0005, 0.0005), rng.uniform(-0.003, 0.003),
                           rng.uniform(-0.003, 0.003)))
        yaw += rng.uniform(-0.035, 0.035)
    world.pose_object_at(world.palm_to_world(np.array(handle.palm) + jitter), yaw,
                         anchor=handle.anchor)
    world.step(24)
    return spec


def settle(world, timeout_s=1.0):
    """Step until the motors have stopped (or timeout_s of simulated time); return seconds."""
    t = 0.0
    while t < timeout_s and not all(abs(world.model.motors[m].speed) < 0.05
                                    for m in MOTOR_NAMES):
        world.step(4)
        t += 4 * world.timestep
    return t


def lift_and_shake(world, snapshot=None):
    """Judge the grasp as it is: lift LIFT_M, shake, hold; return a dict (hand stays up).

    0.2 s after the grasp closed, the palm-relative object position is taken; the hand
    lifts LIFT_M in 1 s, (snapshot(world) after 0.3 s), shakes +-SHAKE_M at SHAKE_HZ along
    each axis in turn, then holds still 0.5 s. held: the object moved less than
    HELD_TOLERANCE_M relative to the palm. Keys: held, moved_m, worst_m, height_m, lifted
    (the hand's lifted position).
    """
    dt = world.timestep
    world.step(int(0.2 / dt))
    closed = _palm_relative(world)        # the grasp as it sits when the hand has closed
    start = np.array(world.hand_position)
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
    return dict(held=bool(moved < HELD_TOLERANCE_M), moved_m=round(moved, 4),
                worst_m=round(max(worst, moved), 4), height_m=round(height, 4),
                lifted=lifted)


def check_hold(world, holding_since=None):
    """Judge the hand as it is, as a grasp trial does (the live simulator's hold test).

    holding_since: the simulated time the controller reported holding; as execute_grasp
    does, the grasp is judged no sooner than SETTLE_S after it. Then waits (at most 1 s
    simulated) for the motors to stop and lift_and_shake, exactly as run_trial judges;
    lowers the hand back. Returns (held, message).
    """
    if world.object_position() is None:
        return False, 'no object in front of the palm'
    if holding_since is not None:
        remaining = holding_since + SETTLE_S - world.sim_time
        if remaining > 0:
            world.step(int(math.ceil(remaining / world.timestep)))
    settle(world)
    result = lift_and_shake(world)
    lift_hand(world, result['lifted'], -LIFT_M)
    return result['held'], (
        f'{"held" if result["held"] else "dropped"}: moved {result["moved_m"] * 100:.1f} cm '
        f'relative to the palm while lifted {LIFT_M * 100:.0f} cm and shaken '
        f'(+-{SHAKE_M * 100:.0f} cm at {SHAKE_HZ:g} Hz)')


def run_trial(world, name, grasp, seed, table=None, snapshot=None):
    """Run one trial of `grasp` (a posture of `table`) on object `name`; return a dict.

    snapshot(world) is called once while the object is lifted (for pictures).
    """
    offer(world, name, seed)
    execute_grasp(world, grasp, table)
    result = lift_and_shake(world, snapshot)
    del result['lifted']
    return dict(object=name, seed=seed, **result)
