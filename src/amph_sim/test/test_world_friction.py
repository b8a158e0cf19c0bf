"""World's friction knobs: rolling (0 by default) and spinning friction on fingers and object."""

import pybullet as pb
import pytest

from amph_sim import objects, world as world_module
from amph_sim.world import World


def _dynamics(world, body, link=-1):
    info = pb.getDynamicsInfo(body, link, physicsClientId=world.client)
    return dict(lateral=info[1], rolling=info[6], spinning=info[7])


def test_defaults_roll_freely_and_keep_the_spinning_friction():
    w = World()
    try:
        w.place_object('062_dice')
        tip = _dynamics(w, w.hand, w.link_index['index_distal'])
        obj = _dynamics(w, w.object)
        assert world_module.ROLLING_FRICTION == 0.0 and objects.ROLLING_FRICTION > 0.0
        assert tip['rolling'] == 0.0 and obj['rolling'] == 0.0      # the URDF's 1e-4 undone
        assert tip['spinning'] == pytest.approx(world_module.SPINNING_FRICTION)
        assert obj['spinning'] == pytest.approx(0.001)               # the object's own
    finally:
        w.close()


def test_the_knobs_set_fingers_and_object():
    w = World(rolling_friction=1e-4, spinning_friction=0.0)
    try:
        w.place_object('025_mug')
        for link in (-1, w.link_index['thumb_distal']):
            assert _dynamics(w, w.hand, link)['spinning'] == 0.0
            assert _dynamics(w, w.hand, link)['rolling'] == pytest.approx(1e-4)
        assert _dynamics(w, w.object)['spinning'] == 0.0
        assert _dynamics(w, w.object)['rolling'] == pytest.approx(1e-4)
    finally:
        w.close()


def _diagonal_slide(world, force=4.5, steps=240):
    """Push a 1 kg box on the floor (friction 0.5: 4.9 N) at 45 degrees; return how far it went."""
    c = world.client
    shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(0.05, 0.05, 0.05),
                                    physicsClientId=c)
    box = pb.createMultiBody(1.0, shape, basePosition=(1.0, 1.0, 0.05), physicsClientId=c)
    pb.changeDynamics(box, -1, lateralFriction=0.5, physicsClientId=c)
    pb.changeDynamics(world.floor, -1, lateralFriction=1.0, physicsClientId=c)
    for _ in range(20):
        pb.stepSimulation(physicsClientId=c)
    start = pb.getBasePositionAndOrientation(box, physicsClientId=c)[0]
    push = force / 2 ** 0.5
    for _ in range(steps):
        pb.applyExternalForce(box, -1, (push, push, 0.0), (0, 0, 0), pb.LINK_FRAME,
                              physicsClientId=c)
        pb.stepSimulation(physicsClientId=c)
    end = pb.getBasePositionAndOrientation(box, physicsClientId=c)[0]
    return ((end[0] - start[0]) ** 2 + (end[1] - start[1]) ** 2) ** 0.5


@pytest.mark.parametrize('cone', [True, False])
def test_cone_friction_limits_a_diagonal_push(cone):
    # 4.5 N at 45 degrees is 3.2 N along each axis, well under the pyramid's 4.9 N per
    # friction direction, and near the cone's 4.9 N in all (Bullet's cone is approximate:
    # the box creeps 7 cm in 1 s, against under 1 mm with the pyramid).
    w = World(cone_friction=cone)
    try:
        moved = _diagonal_slide(w)
    finally:
        w.close()
    if cone:
        assert moved > 0.03
    else:
        assert moved < 0.005
