"""Palm-camera images of the YCB objects, labelled with their grasps (no rclpy).

Every image draws its own scene from a generator seeded by (seed, object, index), so the
same seed gives the same images whatever the order or the subset rendered: the object's
distance (7-35 cm along the optical axis), offset in the view, yaw and a small tilt; the
camera's small wobble (the wearer's arm); the floor and wall colours; the light's
direction, colour and strength; the object's colour (+-10 % of its own) and sensor noise.
"""

import colorsys
import math
import random

import numpy as np

from amph_sim.objects import OBJECT_NAMES, lookup


def _rotation(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    C = 1 - c
    return np.array([[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
                     [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
                     [z * x * C - y * s, z * y * C + x * s, c + z * z * C]])


def _random_colour(rng, sat=(0.0, 0.7), val=(0.25, 0.95)):
    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.uniform(*sat), rng.uniform(*val))
    return (r, g, b, 1.0)


def spec_extent(name):
    """Return the largest extent (m) of the object's mesh."""
    if name not in _EXTENTS:
        from amph_sim.objects import prepare
        _EXTENTS[name] = max(prepare(name, collision=False)['meta']['extents'])
    return _EXTENTS[name]


_EXTENTS = {}


def scene_for(seed, name, index):
    """Return the random scene parameters of image `index` of object `name`."""
    rng = random.Random(f'amph-{seed}-{name}-{index}')
    spec = lookup(name)
    jitter = rng.uniform(0.9, 1.1)
    colour = tuple(min(1.0, c * jitter + rng.uniform(-0.03, 0.03)) for c in spec.colour[:3])
    size = max(spec_extent(name), 1e-3)
    far = 0.35 * min(1.0, max(0.45, size / 0.12))
    return dict(
        distance=rng.uniform(0.07, far),
        right=rng.uniform(-0.28, 0.28), up=rng.uniform(-0.2, 0.2),
        yaw=rng.uniform(-math.pi, math.pi), tilt=rng.uniform(-0.2, 0.2),
        cam_yaw=rng.uniform(-0.12, 0.12), cam_pitch=rng.uniform(-0.12, 0.12),
        cam_roll=rng.uniform(-0.3, 0.3),
        floor=_random_colour(rng), wall=_random_colour(rng), stand=_random_colour(rng),
        side_wall=_random_colour(rng),
        wall_x=rng.uniform(0.6, 2.5), wall_y=rng.uniform(0.6, 2.5),
        light=dict(lightDirection=(rng.uniform(-1, 1), rng.uniform(-1, 1),
                                   rng.uniform(0.2, 1.5)),
                   lightColor=tuple(rng.uniform(0.8, 1.0) for _ in range(3)),
                   lightAmbientCoeff=rng.uniform(0.25, 0.7),
                   lightDiffuseCoeff=rng.uniform(0.3, 0.8),
                   lightSpecularCoeff=rng.uniform(0.0, 0.3), shadow=0),
        object_colour=colour + (1.0,),
        noise=rng.uniform(0.0, 6.0), noise_seed=rng.randrange(2 ** 31))


def render_scene(world, scene, width, height):
    """Pose the loaded object as `scene` says and return the RGB image (uint8 HxWx3)."""
    eye, rot = world.camera_pose()
    wobble = (_rotation(rot[:, 2], scene['cam_yaw']) @ _rotation(rot[:, 1], scene['cam_pitch'])
              @ _rotation(rot[:, 0], scene['cam_roll']))
    cam = wobble @ rot
    d = scene['distance']
    point = eye + cam[:, 0] * d - cam[:, 1] * scene['right'] * d + cam[:, 2] * scene['up'] * d
    world.pose_object_at(tuple(point), scene['yaw'], roll=scene['tilt'])
    world.set_colours(floor=scene['floor'], wall=scene['wall'], obj=scene['object_colour'],
                      stand=scene['stand'], side_wall=scene['side_wall'])
    world.set_wall_distance(scene['wall_x'], scene['wall_y'])
    image = world.render(width, height, light=scene['light'], eye=eye, rot=cam)
    if scene['noise'] > 0:
        rng = np.random.default_rng(scene['noise_seed'])
        noisy = image.astype(np.int16) + rng.normal(0, scene['noise'], image.shape).astype(
            np.int16)
        image = np.clip(noisy, 0, 255).astype(np.uint8)
    return image


def render_dataset(world, out_dir, per_object, seed, width=160, height=120, names=None,
                   progress=None):
    """Write out_dir/<grasp>/<object>_<k>.png + .json for every object; return the records."""
    import json
    import os

    import cv2
    records = []
    for name in names or OBJECT_NAMES:
        spec = world.load_object(name)
        folder = os.path.join(out_dir, spec.grasp)
        os.makedirs(folder, exist_ok=True)
        for k in range(per_object):
            scene = scene_for(seed, name, k)
            image = render_scene(world, scene, width, height)
            stem = f'{name}_{k:04d}'
            path = os.path.join(folder, stem + '.png')
            cv2.imwrite(path, image[:, :, ::-1])
            meta = dict(object=name, grasp=spec.grasp, seed=seed, index=k, width=width,
                        height=height, distance_m=round(scene['distance'], 4))
            with open(os.path.join(folder, stem + '.json'), 'w', encoding='utf-8') as f:
                json.dump(meta, f)
            records.append(dict(meta, path=path))
            if progress:
                progress(len(records))
    return records
