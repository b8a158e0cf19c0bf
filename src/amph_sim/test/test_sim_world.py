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
