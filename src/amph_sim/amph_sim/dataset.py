"""Palm-camera images of the YCB objects, labelled with their grasps (no rclpy).

Every image draws its own scene from a generator seeded by (seed, object, index), so the
same seed gives the same images whatever the order or the subset rendered: the object's
distance (7-35 cm along the optical axis), offset in the view, yaw and a small tilt; the
camera's small wobble (the wearer's arm); the floor and wall colours; the light's
direction, colour and strength; the object's colour (+-10 % of its own) and sensor noise.

Two scene versions (`SCENES`, the default 2; `render_dataset --scenes 1` for the old one):

1. The object stands on its own stand (World.load_object: a width that goes with the
   object, an identity cue a hand in use never sees), and any placement is kept, also one
   that leaves under a quarter of the object in the frame.
2. The stand's width is drawn per image, independently of the object (log-uniform 1-13 cm,
   covering every object's own stand: 1.2, 5 and 12 cm), and a placement is redrawn until
   the wearer's aim is plausible: the object's centre inside the frame and at least half of
   the bounding box of its projection (its convex hull's vertices through the palm camera's
   intrinsics, in front of the camera) inside the frame (`view_fraction`).
"""

import colorsys
import math
import random

import numpy as np

from amph_sim.objects import OBJECT_NAMES, lookup

#: The default scene version (see the module's docstring); 1 is the old generator.
SCENES = 2
VERSIONS = (1, 2)
#: Version 2: the stand's width is drawn log-uniformly from this range (m).
STAND_RANGE = (0.01, 0.13)
#: Version 2: the least fraction of the object's projected bounding box inside the frame.
MIN_IN_VIEW = 0.5
#: Version 2: placements drawn at most this many times (then ValueError: a bug, not data).
MAX_DRAWS = 200
#: The palm camera's yaw in the world (rad) in the render world (World(collision=False),
#: the hand at rest): level, turned -50 deg; test_dataset checks it against World.
CAMERA_YAW = math.radians(-50.0)
#: The palm camera's field of view (deg; world.CAMERA_FOV, kept here so that scene_for needs
#: no pybullet; test_dataset checks that they agree).
CAMERA_FOV = 75.0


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
_HULLS = {}


def hull_points(name):
    """Return the object's convex hull vertices (N x 3, its mesh frame) and bounding box."""
    if name not in _HULLS:
        import os

        from amph_sim.objects import prepare
        paths = prepare(name, collision=False)
        with open(os.path.join(paths['folder'], 'hull.obj'), encoding='utf-8') as stream:
            points = [[float(v) for v in line.split()[1:4]] for line in stream
                      if line.startswith('v ')]
        _HULLS[name] = (np.array(points), np.array(paths['meta']['bounds']))
    return _HULLS[name]


def frame_tangents(aspect=4 / 3):
    """Return the frame's half-width and half-height as tangents (World.render's camera)."""
    fov = CAMERA_FOV / aspect if aspect > 1 else CAMERA_FOV
    half_v = math.tan(math.radians(fov) / 2)
    return half_v * aspect, half_v


def camera_rotation(scene, camera_yaw=CAMERA_YAW):
    """Return the scene's camera rotation (columns: optical axis, left, up), as rendered."""
    rot = _rotation((0, 0, 1), camera_yaw)
    wobble = (_rotation(rot[:, 2], scene['cam_yaw']) @ _rotation(rot[:, 1], scene['cam_pitch'])
              @ _rotation(rot[:, 0], scene['cam_roll']))
    return wobble @ rot


def _object_rotation(yaw, roll):
    # pybullet's getQuaternionFromEuler((roll, 0, yaw)): Rz(yaw) Rx(roll).
    return _rotation((0, 0, 1), yaw) @ _rotation((1, 0, 0), roll)


def view_fraction(name, scene, aspect=4 / 3, camera_yaw=CAMERA_YAW):
    """Return (centre in view, fraction of the projected bounding box inside the frame).

    The object's hull vertices are put where render_scene puts them (its bounding-box
    centre at distance along the optical axis, offset right/up) and projected through the
    palm camera; a vertex closer than 2 cm to the camera plane makes the fraction 0.
    """
    points, bounds = hull_points(name)
    centre = bounds.mean(axis=0)
    cam = camera_rotation(scene, camera_yaw)
    rot = _object_rotation(scene['yaw'], scene['tilt'])
    d = scene['distance']
    local = (points - centre) @ (cam.T @ rot).T + np.array(
        [d, -scene['right'] * d, scene['up'] * d])
    half_u, half_v = frame_tangents(aspect)
    inside = abs(scene['right']) < half_u and abs(scene['up']) < half_v
    if local[:, 0].min() < 0.02:
        return inside, 0.0
    u, v = -local[:, 1] / local[:, 0], local[:, 2] / local[:, 0]
    area = (u.max() - u.min()) * (v.max() - v.min())
    cut_u = max(0.0, min(u.max(), half_u) - max(u.min(), -half_u))
    cut_v = max(0.0, min(v.max(), half_v) - max(v.min(), -half_v))
    return inside, float(cut_u * cut_v / area) if area > 0 else 0.0


def scene_for(seed, name, index, version=SCENES, aspect=4 / 3):
    """Return the random scene parameters of image `index` of object `name`.

    version 2 (default) also returns 'stand_width' (m), 'draws' (placements drawn) and
    'in_view' (view_fraction's fraction); version 1 is the old generator, image for image.
    aspect: the frame's width / height the placement is checked against (version 2).
    """
    if version not in VERSIONS:
        raise ValueError(f'scene version {version!r}; valid: {VERSIONS}')
    rng = random.Random(f'amph-{seed}-{name}-{index}')
    if version == 2:
        return _scene_v2(rng, name, aspect)
    colour, far = _object_look(rng, name)
    # Version 1's draw order (the placement, then the look) keeps its images pixel for pixel.
    scene = _placement(rng, far)
    scene.update(_surroundings(rng), object_colour=colour + (1.0,),
                 noise=rng.uniform(0.0, 6.0), noise_seed=rng.randrange(2 ** 31))
    return scene


def _object_look(rng, name):
    """Draw the object's colour (its own, jittered); return it and the farthest distance."""
    spec = lookup(name)
    jitter = rng.uniform(0.9, 1.1)
    colour = tuple(min(1.0, c * jitter + rng.uniform(-0.03, 0.03)) for c in spec.colour[:3])
    size = max(spec_extent(name), 1e-3)
    return colour, 0.35 * min(1.0, max(0.45, size / 0.12))


def _surroundings(rng):
    """Draw the floor, walls, stand colour and light of a scene."""
    return dict(
        floor=_random_colour(rng), wall=_random_colour(rng), stand=_random_colour(rng),
        side_wall=_random_colour(rng),
        wall_x=rng.uniform(0.6, 2.5), wall_y=rng.uniform(0.6, 2.5),
        light=dict(lightDirection=(rng.uniform(-1, 1), rng.uniform(-1, 1),
                                   rng.uniform(0.2, 1.5)),
                   lightColor=tuple(rng.uniform(0.8, 1.0) for _ in range(3)),
                   lightAmbientCoeff=rng.uniform(0.25, 0.7),
                   lightDiffuseCoeff=rng.uniform(0.3, 0.8),
                   lightSpecularCoeff=rng.uniform(0.0, 0.3), shadow=0))


def _placement(rng, far):
    """Draw where the object stands in the camera's view and the camera's wobble."""
    return dict(distance=rng.uniform(0.07, far),
                right=rng.uniform(-0.28, 0.28), up=rng.uniform(-0.2, 0.2),
                yaw=rng.uniform(-math.pi, math.pi), tilt=rng.uniform(-0.2, 0.2),
                cam_yaw=rng.uniform(-0.12, 0.12), cam_pitch=rng.uniform(-0.12, 0.12),
                cam_roll=rng.uniform(-0.3, 0.3))


def _scene_v2(rng, name, aspect):
    """Draw a version-2 scene: the v1 ranges, the stand's width, a plausible aim."""
    colour, far = _object_look(rng, name)
    scene = _surroundings(rng)
    scene.update(object_colour=colour + (1.0,),
                 noise=rng.uniform(0.0, 6.0), noise_seed=rng.randrange(2 ** 31),
                 stand_width=math.exp(rng.uniform(*(math.log(w) for w in STAND_RANGE))))
    for draws in range(1, MAX_DRAWS + 1):
        scene.update(_placement(rng, far))
        inside, fraction = view_fraction(name, scene, aspect)
        if inside and fraction >= MIN_IN_VIEW:
            scene.update(draws=draws, in_view=round(fraction, 4))
            return scene
    raise ValueError(f'{name}: no plausible placement in {MAX_DRAWS} draws')


def render_scene(world, scene, width, height):
    """Pose the loaded object as `scene` says and return the RGB image (uint8 HxWx3).

    A version-2 scene also sets the stand's width; a version-1 scene leaves the stand as
    World.load_object made it (the object's own).
    """
    if scene.get('stand_width') is not None:
        world.set_stand_width(scene['stand_width'])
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
                   progress=None, version=SCENES):
    """Write out_dir/<grasp>/<object>_<k>.png + .json for every object; return the records.

    When every image is written, out_dir/.complete names the scene version ('scenes 2'), so
    a cache of another version (or a partial one: the marker is removed first) is noticed.
    """
    import json
    import os

    import cv2
    if version not in VERSIONS:
        raise ValueError(f'scene version {version!r}; valid: {VERSIONS}')
    os.makedirs(out_dir, exist_ok=True)
    marker = os.path.join(out_dir, '.complete')
    if os.path.exists(marker):
        os.remove(marker)
    records = []
    for name in names or OBJECT_NAMES:
        spec = world.load_object(name)
        folder = os.path.join(out_dir, spec.grasp)
        os.makedirs(folder, exist_ok=True)
        for k in range(per_object):
            scene = scene_for(seed, name, k, version=version, aspect=width / height)
            image = render_scene(world, scene, width, height)
            stem = f'{name}_{k:04d}'
            path = os.path.join(folder, stem + '.png')
            cv2.imwrite(path, image[:, :, ::-1])
            meta = dict(object=name, grasp=spec.grasp, seed=seed, index=k, width=width,
                        height=height, distance_m=round(scene['distance'], 4), scenes=version)
            if version == 2:
                meta.update(stand_width_m=round(scene['stand_width'], 4),
                            draws=scene['draws'], in_view=scene['in_view'])
            with open(os.path.join(folder, stem + '.json'), 'w', encoding='utf-8') as f:
                json.dump(meta, f)
            records.append(dict(meta, path=path))
            if progress:
                progress(len(records))
    with open(marker, 'w', encoding='utf-8') as stream:
        stream.write(f'{marker_text(version)}\n')
    return records


def marker_text(version=SCENES):
    """Return the first line of a complete render folder's .complete marker."""
    return f'scenes {version}'


def folder_version(folder):
    """Return the scene version of a render folder, or None when it holds no render.

    The .complete marker's 'scenes N' if it names one; otherwise the first image sidecar's
    'scenes' (1 for sidecars written before versions existed, which have none).
    """
    import json
    import os
    try:
        with open(os.path.join(folder, '.complete'), encoding='utf-8') as stream:
            words = stream.readline().split()
        if len(words) == 2 and words[0] == 'scenes' and words[1].isdigit():
            return int(words[1])
    except OSError:
        pass
    try:
        grasps = sorted(os.listdir(folder))
    except OSError:
        return None
    for grasp in grasps:
        sub = os.path.join(folder, grasp)
        if not os.path.isdir(sub):
            continue
        for name in sorted(os.listdir(sub)):
            if name.endswith('.json'):
                try:
                    with open(os.path.join(sub, name), encoding='utf-8') as stream:
                        meta = json.load(stream)
                    return int(meta.get('scenes', 1))
                except (OSError, ValueError, TypeError, AttributeError):
                    return None
    return None
