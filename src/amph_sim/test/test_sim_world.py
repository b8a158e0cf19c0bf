"""The PyBullet world: a tendon-driven finger settles at the model's static equilibrium."""

import pytest

from amph_sim.tendon import Tendon
from amph_sim.world import World


@pytest.fixture(scope='module')
def world():
    w = World()
    yield w
    w.close()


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
    # The other fingers' cords stayed slack: springs hold them open.
    assert abs(angles['ring_mcp']) < 0.02 and world.model.tension['ring_flex'] < 0.05


def test_opening_releases_the_finger(world):
    world.set_setpoints({'index_flex': 0.0})
    world.step(480)
    assert world.read_joints()['index_mcp'] < 0.05
    assert world.model.tension['index_flex'] < 0.05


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
