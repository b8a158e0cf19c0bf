"""The PyBullet world: a tendon-driven finger settles at the model's static equilibrium."""

import pytest

from amph_sim.tendon import Tendon
from amph_sim.world import World


def test_free_finger_settles_at_static_equilibrium(world):
    world.reset_hand()
    world.set_setpoints({'index_flex': 3.0})
    world.step(480)
    angles = world.read_joints()
    _, expected = Tendon().static_equilibrium(world.model.motors['index_flex'].angle)
    measured = [angles[j] for j in ('index_mcp', 'index_pip', 'index_dip')]
    assert world.model.measured['index_flex'] == pytest.approx(3.0, abs=0.01)
    # Hinge friction (1 mN m) leaves the joints a little short of the frictionless answer.
    assert measured == pytest.approx(expected, abs=0.04)
    assert all(m > 0.3 for m in measured)
    # The other fingers' cords stayed slack: springs hold them open. (A distal joint rests up
    # to 4.3 degrees past its soft extension stop, which pulls its cord 0.4 mm, 0.44 N, taut;
    # the flexed index pulls 2.9 N.)
    assert abs(angles['ring_mcp']) < 0.02 and world.model.tension['ring_flex'] < 0.6
    assert world.model.tension['index_flex'] > 2.0


def test_opening_releases_the_finger(world):
    world.set_setpoints({'index_flex': 0.0})
    world.step(480)
    angles = world.read_joints()
    assert all(abs(angles[f'index_{j}']) < 0.05 for j in ('mcp', 'pip', 'dip'))
    # Slack but for the pull of joints resting just past their soft extension stops (the
    # DIP 0.02 rad: 0.3 N); the flexed finger pulled 2.9 N.
    assert world.model.tension['index_flex'] < 0.5


def test_unknown_object_lists_valid_names(world):
    with pytest.raises(ValueError, match='013_apple'):
        world.place_object('teapot')


def _rolling(world, body, link=-1):
    import pybullet as pb
    return pb.getDynamicsInfo(body, link, physicsClientId=world.client)[6]


def test_rolling_friction_knob_sets_fingers_and_object(world):
    from amph_sim import world as world_module
    world.place_object('062_dice')
    tip = world.link_index['index_distal']
    assert _rolling(world, world.hand, tip) == pytest.approx(world_module.ROLLING_FRICTION)
    assert _rolling(world, world.object) == pytest.approx(world_module.ROLLING_FRICTION)
    other = World(rolling_friction=0.0)
    try:
        other.place_object('062_dice')
        assert _rolling(other, other.hand, tip) == 0.0
        assert _rolling(other, other.object) == 0.0
    finally:
        other.close()


def _contacts_at_gap(w, gap):
    """Put the dice `gap` in front of the palm (no stand), step once, count the contacts."""
    import pybullet as pb
    w.reset_hand()
    w.place_object('062_dice')
    w.drop_stand()
    lo, hi = w._object_meta['bounds']
    half = (hi[0] - lo[0]) / 2
    w.pose_object_at(w.palm_to_world((0.015 + gap + half, -0.01, 0.04)), 0.0, stand=False)
    w.step(1)
    return len(pb.getContactPoints(w.hand, w.object, physicsClientId=w.client))


def test_contact_threshold_knob_drops_contacts_made_before_touching():
    default = World()
    try:
        assert _contacts_at_gap(default, 0.001) > 0      # made while still 0.1 mm apart
        assert _contacts_at_gap(default, 0.005) == 0
    finally:
        default.close()
    tight = World(contact_threshold=0.002)
    try:
        assert _contacts_at_gap(tight, 0.001) == 0
        assert _contacts_at_gap(tight, -0.001) > 0       # touching: contact either way
    finally:
        tight.close()
    # The threshold is process-wide: a World with the default sets it back.
    again = World()
    try:
        assert _contacts_at_gap(again, 0.001) > 0
    finally:
        again.close()


def test_the_mug_collides_as_few_parts_with_its_opening_and_handle_open(world):
    import math

    import numpy as np
    import pybullet as pb

    from amph_sim import objects
    c = world.client
    world.load_object('025_mug')
    shapes = pb.getCollisionShapeData(world.object, -1, physicsClientId=c)
    assert len(shapes) == 16                               # V-HACD made 25
    world.pose_object_at((0.0, 2.0, 0.5), 0.0, stand=False, anchor=(0.0, 0.0, 0.0))
    origin = np.array((0.0, 2.0, 0.5))
    axis = origin + (*objects._MUG_AXIS, 0.0)

    def hit(start, end):
        return pb.rayTest(tuple(start), tuple(end), physicsClientId=c)[0]

    # Down the axis: the first surface is the inside bottom (4 cm up), not a lid at the rim.
    inside = hit(axis + (0, 0, 0.2), axis)
    assert inside[0] == world.object and 0.035 < inside[3][2] - origin[2] < 0.045
    # Across the opening, 1 cm under the rim: the wall is 3.2-4.2 cm from the axis.
    for a in np.radians(np.arange(0, 360, 30)):
        out = np.array((math.cos(a), math.sin(a), 0.0))
        wall = hit(axis + (0, 0, 0.07), axis + (0, 0, 0.07) + 0.06 * out)
        assert wall[0] == world.object
        assert 0.032 < np.linalg.norm(np.array(wall[3][:2]) - axis[:2]) < 0.042
    # Through the handle's hole (5 cm from the axis, along the handle's tangent): nothing.
    hole = axis + (0.05, 0.0, 0.045)
    assert hit(hole - (0, 0.01, 0), hole + (0, 0.01, 0))[0] == -1
    assert hit(hole - (0.02, 0, 0), hole + (0.03, 0, 0))[0] == world.object
    # On its stand it rests on one flat base: at most one manifold (4 points), V-HACD's 15.
    world.place_object('025_mug')
    world.step(48)
    assert 1 <= len(pb.getContactPoints(world.stand, world.object, physicsClientId=c)) <= 4
    world.remove_object()
