"""render_dataset: layout, labels, determinism, scene versions and objects in view."""

import hashlib
import json
import math
import os

import cv2
import numpy as np
import pytest

from amph_sim import render_dataset_cli
from amph_sim.objects import OBJECTS


def _images(folder):
    out = {}
    for grasp in sorted(os.listdir(folder)):
        if not os.path.isdir(os.path.join(folder, grasp)):
            continue   # .complete
        for name in sorted(os.listdir(os.path.join(folder, grasp))):
            if name.endswith('.png'):
                out[f'{grasp}/{name}'] = cv2.imread(os.path.join(folder, grasp, name))
    return out


@pytest.fixture(scope='module')
def rendered(tmp_path_factory):
    base = tmp_path_factory.mktemp('ds')
    runs = []
    for run, seed, scenes in (('a', 3, 3), ('b', 3, 3), ('c', 4, 3), ('v1', 3, 1), ('v2', 3, 2)):
        out = str(base / run)
        assert render_dataset_cli.main(['--out', out, '--per-object', '3', '--seed', str(seed),
                                        '--width', '80', '--height', '60',
                                        '--scenes', str(scenes)]) == 0
        runs.append(out)
    return runs


#: Digests of images the version-1 generator rendered before version 2 existed (commit
#: ce28507; the 160x120 one is out/render/train/tripod/011_banana_0002.png).
OLD_DIGESTS = {(3, '062_dice', 1, 80, 60):
               '3c5aa4dc474d8db8fe5da7ddfe71c31e1364da032e24b96940fb5e6c3f1624ba',
               (3, '019_pitcher_base', 0, 80, 60):
               'e15a35127888942d5e58f7bfface16a060848439c40ad62f8e58ff0188bdd1ab',
               (1, '011_banana', 2, 160, 120):
               '5834a399267f8bf1e0e07ef2dd0e84f101815a892b89a2bfefd3d296bb45fe7e'}


def _digest(image):
    return hashlib.sha256(np.ascontiguousarray(image).tobytes()).hexdigest()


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
    a, b, c = (_images(r) for r in rendered[:3])
    assert a.keys() == b.keys() == c.keys()
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert sum(np.array_equal(a[k], c[k]) for k in a) == 0


def test_scene_version_1_reproduces_old_images(rendered):
    from amph_sim.dataset import render_scene, scene_for
    from amph_sim.world import World
    v1 = _images(rendered[3])
    assert _digest(v1['pinch/062_dice_0001.png'][:, :, ::-1]) == OLD_DIGESTS[
        (3, '062_dice', 1, 80, 60)]
    assert _digest(v1['hook/019_pitcher_base_0000.png'][:, :, ::-1]) == OLD_DIGESTS[
        (3, '019_pitcher_base', 0, 80, 60)]
    # Versions 2 and 3 (the default) draw other scenes from the same seed.
    v2 = _images(rendered[0])
    assert not np.array_equal(v1['pinch/062_dice_0001.png'], v2['pinch/062_dice_0001.png'])
    world = World(collision=False)
    try:
        world.load_object('011_banana')
        image = render_scene(world, scene_for(1, '011_banana', 2, version=1), 160, 120)
        assert _digest(image) == OLD_DIGESTS[(1, '011_banana', 2, 160, 120)]
    finally:
        world.close()


def test_complete_marker_names_the_version(rendered, tmp_path):
    from amph_sim.dataset import folder_version
    assert [folder_version(r) for r in rendered] == [3, 3, 3, 1, 2]
    with open(os.path.join(rendered[0], '.complete')) as stream:
        assert stream.read().strip() == 'scenes 3'
    with open(os.path.join(rendered[0], 'pinch', '062_dice_0000.json')) as stream:
        meta = json.load(stream)
    assert meta['scenes'] == 3 and 0.01 <= meta['stand_width_m'] <= 0.13
    assert meta['draws'] >= 1 and meta['in_view'] >= 0.5 and meta['visible'] >= 0.5
    assert folder_version(os.path.join(rendered[0], 'pinch')) is None
    # Without its marker a folder is known by its sidecars (none named: made before versions).
    os.remove(os.path.join(rendered[0], '.complete'))
    try:
        assert folder_version(rendered[0]) == 3
    finally:
        with open(os.path.join(rendered[0], '.complete'), 'w') as stream:
            stream.write('scenes 3\n')
    old = tmp_path / 'old'
    (old / 'pinch').mkdir(parents=True)
    (old / 'pinch' / '062_dice_0000.json').write_text(json.dumps({'object': '062_dice'}))
    assert folder_version(str(old)) == 1


def test_camera_constants_match_the_world():
    from amph_sim import dataset, world as world_module
    from amph_sim.world import World
    assert dataset.CAMERA_FOV == world_module.CAMERA_FOV
    world = World(collision=False)
    try:
        _eye, rot = world.camera_pose()
    finally:
        world.close()
    expected = dataset._rotation((0, 0, 1), dataset.CAMERA_YAW)
    assert np.allclose(rot, expected, atol=1e-4)


def test_stand_width_is_drawn_independently_of_the_object():
    from amph_sim.dataset import scene_for, STAND_RANGE
    widths = {name: [scene_for(5, name, k, version=2)['stand_width'] for k in range(60)]
              for name in OBJECTS}
    for name, values in widths.items():
        assert STAND_RANGE[0] <= min(values) < 0.015, name   # thinner than any own stand
        assert 0.11 < max(values) <= STAND_RANGE[1], name    # as wide as the pitcher's
    medians = [float(np.median(v)) for v in widths.values()]
    assert max(medians) / min(medians) < 1.6
    # Version 1 has no drawn width: the stand stays the object's own.
    assert 'stand_width' not in scene_for(5, '062_dice', 0, version=1)


def _wide_mask(world, scene, width=80, height=60, k=3):
    """Render the scene's object mask on a canvas k times wider and higher, same focal length.

    Return (fraction of the mask's bounding box inside the frame, mask pixels in the frame
    / all mask pixels); the frame is the canvas's centre width x height.
    """
    import pybullet as pb

    from amph_sim.dataset import frame_tangents, render_scene
    render_scene(world, dict(scene, noise=0.0), 8, 6)
    eye, rot = world._last_eye, world._last_rot
    fov = math.degrees(2 * math.atan(k * frame_tangents(width / height)[1]))
    view = pb.computeViewMatrix(tuple(eye), tuple(eye + rot[:, 0]), tuple(rot[:, 2]))
    proj = pb.computeProjectionMatrixFOV(fov, width / height, 0.01, 5.0)
    seg = pb.getCameraImage(width * k, height * k, view, proj, renderer=pb.ER_TINY_RENDERER,
                            physicsClientId=world.client)[4]
    mask = np.asarray(seg).reshape(height * k, width * k) == world.object
    ys, xs = np.nonzero(mask)
    if not len(xs):
        return 0.0, 0.0
    left, top = width * (k - 1) // 2, height * (k - 1) // 2
    cut_x = max(0, min(xs.max() + 1, left + width) - max(xs.min(), left))
    cut_y = max(0, min(ys.max() + 1, top + height) - max(ys.min(), top))
    box = (xs.max() + 1 - xs.min()) * (ys.max() + 1 - ys.min())
    frame = mask[top:top + height, left:left + width].sum()
    return cut_x * cut_y / box, frame / mask.sum()


def test_version_2_keeps_the_object_in_view():
    # Measured on the rendered segmentation mask (not on the generator's own geometry): the
    # object's bounding box at least half in the frame (less a pixel's rounding). The old
    # generator's pitcher #12 of seed 1 (7 cm away, a quarter in view) shows the check bites.
    from amph_sim.dataset import scene_for, scene_in_world, view_fraction
    from amph_sim.world import World
    world = World(collision=False)
    try:
        world.load_object('019_pitcher_base')
        old = scene_for(1, '019_pitcher_base', 12, version=1)
        box, _pixels = _wide_mask(world, old)
        assert box < 0.3 and view_fraction('019_pitcher_base', old)[1] < 0.5
        redrawn = 0
        for name in OBJECTS:
            world.load_object(name)
            for k in range(6):
                scene = scene_in_world(world, 11, name, k)
                box, pixels = _wide_mask(world, scene)
                assert box > 0.47 and pixels > 0.3, (name, k, box, pixels)
                # The generator's geometry never claims more than the mask shows.
                assert scene['in_view'] <= box + 0.03, (name, k, scene['in_view'], box)
                redrawn += scene['draws'] > 1
        assert redrawn > 0   # some placements were rejected: the constraint is active
    finally:
        world.close()


def test_every_object_is_in_view():
    # Each scene's object must cover part of the image: render it, then the same scene
    # with the object moved out of view, and count the pixels that changed.
    from amph_sim.dataset import render_scene, scene_in_world
    from amph_sim.world import World
    world = World(collision=False)
    try:
        for name in OBJECTS:
            world.load_object(name)
            for k in range(3):
                scene = scene_in_world(world, 7, name, k)
                scene['noise'] = 0.0
                with_object = render_scene(world, scene, 80, 60)
                world.pose_object_at((5.0, 5.0, 1.0), 0.0, stand=False)
                empty = world.render(80, 60, light=scene['light'], eye=world._last_eye,
                                     rot=world._last_rot)
                changed = (np.abs(with_object.astype(int) - empty).sum(axis=2) > 30).mean()
                assert changed > 0.002, (name, k, changed)
    finally:
        world.close()


def test_version_3_redraws_what_the_stand_hides(rendered):
    # Seed 1's dice #94 of version 2 sits on a stand wider than it, seen from below the
    # stand's top: not one of its pixels shows (version 2 keeps it: its geometry is in view).
    from amph_sim.dataset import (MIN_VISIBLE, pose_scene, render_scene, scene_for,
                                  scene_in_world)
    from amph_sim.world import World
    world = World(collision=False)
    try:
        world.load_object('062_dice')
        old = scene_for(1, '062_dice', 94, version=2)
        eye, rot = pose_scene(world, old)
        assert world.visible_fraction(160, 120, eye=eye, rot=rot) < 0.05
        assert world.object_pixels(160, 120, eye=eye, rot=rot) < 5
        new = scene_in_world(world, 1, '062_dice', 94)
        assert new['draws'] > old['draws'] and new['visible'] >= MIN_VISIBLE
        eye, rot = pose_scene(world, new)
        assert world.visible_fraction(160, 120, eye=eye, rot=rot) >= MIN_VISIBLE
        assert world.object_pixels(160, 120, eye=eye, rot=rot) > 50
        # The stand is back where the scene put it after the check (it was moved away).
        stand = world._statics[world.stand]
        render_scene(world, new, 80, 60)
        assert world._statics[world.stand] == stand
        # A version-2 scene the stand does not hide is kept as it was, draw for draw.
        kept = scene_in_world(world, 1, '062_dice', 0)
        assert {k: v for k, v in kept.items() if k != 'visible'} == scene_for(
            1, '062_dice', 0, version=2)
        with pytest.raises(ValueError, match='scene_in_world'):
            scene_for(1, '062_dice', 0, version=3)
        with pytest.raises(ValueError, match='062_dice'):
            scene_in_world(world, 1, '013_apple', 0)
    finally:
        world.close()
    # Rendered through the tool, version 3 and version 2 agree wherever nothing was hidden.
    v3, v2 = _images(rendered[0]), _images(rendered[4])
    assert v3.keys() == v2.keys()
    same = sum(np.array_equal(v3[k], v2[k]) for k in v3)
    assert same >= len(v3) - 2, same


def test_bad_input_one_line(capsys, tmp_path):
    assert render_dataset_cli.main(['--out', str(tmp_path), '--objects', 'teapot']) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and '013_apple' in err
    assert render_dataset_cli.main(['--out', str(tmp_path), '--per-object', '0']) == 2
    with pytest.raises(SystemExit) as exit_info:
        render_dataset_cli.main(['--out', str(tmp_path), '--scenes', '4'])
    assert exit_info.value.code == 2


def test_help_documents_scenes(capsys):
    with pytest.raises(SystemExit):
        render_dataset_cli.main(['--help'])
    out = capsys.readouterr().out
    assert '--scenes' in out and 'old generator' in out


def test_a_scene_no_placement_satisfies_is_one_line(capsys, tmp_path, monkeypatch):
    from amph_sim import dataset
    monkeypatch.setattr(dataset, 'MIN_VISIBLE', 1.5)   # no placement can show 150 %
    assert render_dataset_cli.main(['--out', str(tmp_path), '--objects', '062_dice',
                                    '--per-object', '1', '--width', '40',
                                    '--height', '30']) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'no plausible placement' in err
