"""Procedural-shape scenes: deterministic per seed, every family, in view, no YCB object."""

import numpy as np
import pybullet as pb
import pytest

from amph_sim import dataset
from amph_sim.world import World


def test_shape_scenes_are_deterministic_per_seed():
    a = [dataset.shape_scene_for(5, i) for i in range(20)]
    b = [dataset.shape_scene_for(5, i) for i in reversed(range(20))][::-1]
    assert a == b
    other = [dataset.shape_scene_for(6, i) for i in range(20)]
    assert all(x != y for x, y in zip(a, other))


def test_shape_scenes_cover_every_family_size_and_stay_in_view():
    scenes = [dataset.shape_scene_for(0, i) for i in range(300)]
    labels = {s['shape']['label'] for s in scenes}
    assert labels == set(range(len(dataset.shape_classes())))
    lo, hi = dataset.SHAPE_SIZE_RANGE
    for scene in scenes:
        shape = scene['shape']
        assert lo <= shape['size'] <= hi
        # The bounding box's diagonal spans the shape's largest extent (the drawn size),
        # and the shape fits in a ball of diameter sqrt(3) x that size (a cube's).
        sides = np.subtract(shape['bounds'][1], shape['bounds'][0])
        assert np.linalg.norm(sides) >= shape['size'] * 0.999
        assert sides.max() <= shape['size'] * 3 ** 0.5 + 1e-9
        assert scene['in_view'] >= dataset.MIN_IN_VIEW
        assert dataset.STAND_RANGE[0] <= scene['stand_width'] <= dataset.STAND_RANGE[1]
        assert dataset.shape_classes()[shape['label']].split('/')[0] == shape['family']


def test_unknown_family_is_refused():
    import random
    with pytest.raises(ValueError, match='unknown shape family'):
        dataset._shape_parts(random.Random(0), 'banana', 0.1)


@pytest.fixture(scope='module')
def world():
    w = World(collision=False)
    yield w
    w.close()


def _body_names(world):
    c = world.client
    return sorted(pb.getBodyInfo(pb.getBodyUniqueId(i, physicsClientId=c),
                                 physicsClientId=c)[1].decode()
                  for i in range(pb.getNumBodies(physicsClientId=c)))


def test_shape_renders_replace_any_object_and_are_deterministic(world):
    bare = _body_names(world)
    world.load_object('011_banana')
    assert len(_body_names(world)) == len(bare) + 1
    first = [image for image, _ in dataset.render_shapes(world, 2, range(12), 80, 60)]
    # The banana is gone: the scene holds the bare world and one unnamed shape body.
    names = _body_names(world)
    assert len(names) == len(bare) + 1 and world.object_name.startswith('shape:')
    assert sorted(set(names) - set(bare)) in ([], [''])
    again = [image for image, _ in dataset.render_shapes(world, 2, range(12), 80, 60)]
    assert all(np.array_equal(x, y) for x, y in zip(first, again))
    assert len({x.tobytes() for x in first}) == 12


def test_the_shape_is_in_the_picture(world):
    # Only the shape's own pixels change with its colour (the noise is the scene's own).
    for index in range(6):
        scene = dataset.shape_scene_for(1, index, aspect=160 / 120)
        dataset.load_shape(world, scene['shape'])
        red = dataset.render_scene(world, dict(scene, object_colour=(1, 0, 0, 1)), 160, 120)
        blue = dataset.render_scene(world, dict(scene, object_colour=(0, 0, 1, 1)), 160, 120)
        changed = np.abs(red.astype(int) - blue.astype(int)).max(axis=2) > 40
        assert changed.sum() >= 10, (index, scene['shape']['family'], changed.sum())
        # ... and they are around the middle of the frame, where the scene put the shape.
        rows, cols = np.nonzero(changed)
        u = 80 * (1 + scene['right'] / dataset.frame_tangents()[0])
        assert abs(np.median(cols) - u) < 40, (index, np.median(cols), u)
