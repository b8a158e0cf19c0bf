"""Every hinge of the default hand stays within its URDF limits while grasps close.

The little finger's cord used to be explicit-unstable at 240 Hz and Bullet left any hinge
more than 0.04 rad past its stop there (split impulse): closing on nothing, the little
finger ended 0.5 rad hyperextended and the thumb's IP 0.2-0.4 rad past its flexion limit.
"""

import pybullet as pb
import pytest

from amph_control.postures import load_postures, MOTOR_NAMES
from amph_sim import trial

#: rad past a limit a settled hinge may rest (Bullet's limits correct 20 % a step).
END_TOLERANCE = 0.05
#: rad past a limit a hinge may pass while a free hand closes or opens.
MOTION_TOLERANCE = 0.08
POSTURES = [name for name in load_postures().postures if name != 'open']


def _limits(world):
    return {n: pb.getJointInfo(world.hand, i, physicsClientId=world.client)[8:10]
            for n, i in world.joint_index.items()}


def _past(world, limits):
    """Return {joint: rad past its nearer limit (0 within)} now."""
    out = {}
    for name, (lo, hi) in limits.items():
        q = pb.getJointState(world.hand, world.joint_index[name],
                             physicsClientId=world.client)[0]
        out[name] = max(lo - q, q - hi, 0.0)
    return out


def _close(world, posture, direct, limits):
    """Close `posture` (setpoints at once, or the controller's sequence).

    Returns the worst excess over the motion and the excess at the end, {joint: rad}.
    """
    worst = {n: 0.0 for n in limits}
    step = world.step

    def watched(n=1):
        for _ in range(n):
            step()
            for name, e in _past(world, limits).items():
                worst[name] = max(worst[name], e)

    world.step = watched
    try:
        if direct:
            world.set_setpoints(dict(zip(MOTOR_NAMES, load_postures()[posture].targets)))
            world.step(480)
        else:
            trial.execute_grasp(world, posture)
            world.step(120)
    finally:
        del world.step
    return worst, _past(world, limits)


def _beyond(excess, tolerance):
    return {n: round(e, 3) for n, e in excess.items() if e > tolerance}


@pytest.mark.parametrize('direct', [True, False], ids=['setpoints', 'controller'])
@pytest.mark.parametrize('posture', POSTURES)
def test_closing_on_nothing_keeps_every_hinge_within_its_limits(world, posture, direct):
    limits = _limits(world)
    world.remove_object()
    world.reset_hand()
    worst, end = _close(world, posture, direct, limits)
    assert not _beyond(end, END_TOLERANCE), posture
    assert not _beyond(worst, MOTION_TOLERANCE), posture


@pytest.mark.parametrize('direct', [True, False], ids=['setpoints', 'controller'])
@pytest.mark.parametrize('posture', POSTURES)
def test_closing_on_the_mug_leaves_every_hinge_within_its_limits(world, posture, direct):
    limits = _limits(world)
    trial.offer(world, '025_mug', 0)
    _, end = _close(world, posture, direct, limits)
    assert not _beyond(end, END_TOLERANCE), posture
