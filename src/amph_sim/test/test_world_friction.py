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
