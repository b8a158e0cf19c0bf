"""render_dataset: layout, labels, determinism and distinguishable objects."""

import json
import os

import cv2
import numpy as np
import pytest

from amph_sim import render_dataset_cli
from amph_sim.objects import OBJECTS


def _images(folder):
    out = {}
    for grasp in sorted(os.listdir(folder)):
        for name in sorted(os.listdir(os.path.join(folder, grasp))):
            if name.endswith('.png'):
                out[f'{grasp}/{name}'] = cv2.imread(os.path.join(folder, grasp, name))
    return out


@pytest.fixture(scope='module')
def rendered(tmp_path_factory):
    base = tmp_path_factory.mktemp('ds')
    runs = []
    for run, seed in (('a', 3), ('b', 3), ('c', 4)):
        out = str(base / run)
        assert render_dataset_cli.main(['--out', out, '--per-object', '3', '--seed', str(seed),
                                        '--width', '80', '--height', '60']) == 0
        runs.append(out)
    return runs


def test_layout_and_sidecars(rendered):
    images = _images(rendered[0])
    assert len(images) == 3 * len(OBJECTS)
    for key, image in images.items():
        grasp, name = key.split('/')
        assert image.shape == (60, 80, 3)
        with open(os.path.join(rendered[0], grasp, name[:-4] + '.json')) as f:
            meta = json.load(f)
        assert meta['object'] in OBJECTS
        assert OBJECTS[meta['object']].grasp == grasp
        assert name.startswith(meta['object'])


def test_same_seed_same_images_other_seed_other_images(rendered):
    a, b, c = (_images(r) for r in rendered)
    assert a.keys() == b.keys() == c.keys()
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert sum(np.array_equal(a[k], c[k]) for k in a) == 0


def test_every_object_is_in_view():
    # Each scene's object must cover part of the image: render it, then the same scene
    # with the object moved out of view, and count the pixels that changed.
    from amph_sim.dataset import render_scene, scene_for
    from amph_sim.world import World
    world = World(collision=False)
    try:
        for name in OBJECTS:
            world.load_object(name)
            for k in range(3):
                scene = scene_for(7, name, k)
                scene['noise'] = 0.0
                with_object = render_scene(world, scene, 80, 60)
                world.pose_object_at((5.0, 5.0, 1.0), 0.0, stand=False)
                empty = world.render(80, 60, light=scene['light'], eye=world._last_eye,
                                     rot=world._last_rot)
                changed = (np.abs(with_object.astype(int) - empty).sum(axis=2) > 30).mean()
                assert changed > 0.002, (name, k, changed)
    finally:
        world.close()


def test_bad_input_one_line(capsys, tmp_path):
    assert render_dataset_cli.main(['--out', str(tmp_path), '--objects', 'teapot']) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and '013_apple' in err
    assert render_dataset_cli.main(['--out', str(tmp_path), '--per-object', '0']) == 2
