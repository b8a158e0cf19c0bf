"""Palm-camera images of the YCB objects, labelled with their grasps (no rclpy).

Every image draws its own scene from a generator seeded by (seed, object, index), so the
same seed gives the same images whatever the order or the subset rendered: the object's
distance (7-35 cm along the optical axis), offset in the view, yaw and a small tilt; the
camera's small wobble (the wearer's arm); the floor and wall colours; the light's
direction, colour and strength; the object's colour (+-10 % of its own) and sensor noise.

Three scene versions (`SCENES`, the default 3; `render_dataset --scenes 1|2` for older ones):

1. The object stands on its own stand (World.load_object: a width that goes with the
   object, an identity cue a hand in use never sees), and any placement is kept, also one
   that leaves under a quarter of the object in the frame.
2. The stand's width is drawn per image, independently of the object (log-uniform 1-13 cm,
   covering every object's own stand: 1.2, 5 and 12 cm), and a placement is redrawn until
   the wearer's aim is plausible: the object's centre inside the frame and at least half of
   the bounding box of its projection (its convex hull's vertices through the palm camera's
   intrinsics, in front of the camera) inside the frame (`view_fraction`).
3. Version 2, and a placement is also redrawn while the stand hides more than half of the
   object (`MIN_VISIBLE`): a palm camera under the top of a stand wider than the object
   sees the stand's side, not a dice on it (the segmentation masks of the scene with and
   without the stand, World.visible_fraction). Version 2's scenes in which at least half of
   the object shows are kept pixel for pixel (the redraws continue the same random stream).
   Needs a World with the object loaded (`scene_in_world`); `scene_for` alone gives
   versions 1 and 2.
"""

import colorsys
import math
import random

import numpy as np

from amph_sim.objects import OBJECT_NAMES, lookup

#: The default scene version (see the module's docstring); 1 is the old generator.
SCENES = 3
VERSIONS = (1, 2, 3)
#: Version 2: the stand's width is drawn log-uniformly from this range (m).
STAND_RANGE = (0.01, 0.13)
#: Version 2: the least fraction of the object's projected bounding box inside the frame.
MIN_IN_VIEW = 0.5
#: Version 2: placements drawn at most this many times (then ValueError: a bug, not data).
MAX_DRAWS = 200
#: Version 3: the least fraction of the object's pixels that the stand may leave in view.
#: In the version-2 sets the stand hid more than three quarters of 4 of 120 training and 2
#: of 100 held-out dice and under half of no other view of any object.
MIN_VISIBLE = 0.5
#: Version 3: the frame width (px) the visibility is judged at, whatever the image's size,
#: so a seed gives the same scenes at every resolution (the height follows the aspect).
VISIBLE_WIDTH = 160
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
    return points_view_fraction(points, bounds.mean(axis=0), scene, aspect, camera_yaw)


def points_view_fraction(points, centre, scene, aspect=4 / 3, camera_yaw=CAMERA_YAW):
    """Return view_fraction's figures for a body's points (N x 3, its frame) and centre."""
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


def scene_for(seed, name, index, version=SCENES, aspect=4 / 3, visible=None):
    """Return the random scene parameters of image `index` of object `name`.

    version 2 also returns 'stand_width' (m), 'draws' (placements drawn) and 'in_view'
    (view_fraction's fraction); version 3 (default) also 'visible' (the fraction of the
    object's pixels the stand leaves in view) and needs `visible`: a callable that poses a
    scene and returns that fraction (scene_in_world gives one); version 1 is the old
    generator, image for image.
    aspect: the frame's width / height the placement is checked against (versions 2, 3).
    """
    if version not in VERSIONS:
        raise ValueError(f'scene version {version!r}; valid: {VERSIONS}')
    if version == 3 and visible is None:
        raise ValueError('scene version 3 judges what the stand hides: use scene_in_world '
                         '(a World with the object loaded)')
    rng = random.Random(f'amph-{seed}-{name}-{index}')
    if version >= 2:
        return _scene_v2(rng, name, aspect, visible if version == 3 else None)
    colour, far = _object_look(rng, name)
    # Version 1's draw order (the placement, then the look) keeps its images pixel for pixel.
    scene = _placement(rng, far)
    scene.update(_surroundings(rng), object_colour=colour + (1.0,),
                 noise=rng.uniform(0.0, 6.0), noise_seed=rng.randrange(2 ** 31))
    return scene


def scene_in_world(world, seed, name, index, version=SCENES, aspect=4 / 3):
    """Return scene_for's scene, judging a version-3 placement in `world`.

    `world` (a World, collision=False) must have `name` loaded; each placement is posed in
    it and its visibility measured at VISIBLE_WIDTH px wide (the frame's aspect).
    """
    if world.object_name != name:
        raise ValueError(f'the world holds {world.object_name or "no object"!r}, not {name!r}')
    width = VISIBLE_WIDTH
    height = max(1, round(width / aspect))

    def visible(scene):
        eye, rot = pose_scene(world, scene)
        return world.visible_fraction(width, height, eye=eye, rot=rot)
    return scene_for(seed, name, index, version=version, aspect=aspect,
                     visible=visible if version == 3 else None)


def _object_look(rng, name):
    """Draw the object's colour (its own, jittered); return it and the farthest distance."""
    spec = lookup(name)
    jitter = rng.uniform(0.9, 1.1)
    colour = tuple(min(1.0, c * jitter + rng.uniform(-0.03, 0.03)) for c in spec.colour[:3])
    return colour, _farthest(spec_extent(name))


def _farthest(size):
    """Return the farthest distance (m) an object whose largest extent is `size` is drawn at."""
    return 0.35 * min(1.0, max(0.45, max(size, 1e-3) / 0.12))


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


def _scene_v2(rng, name, aspect, visible=None):
    """Draw a version-2 scene, or version 3 with `visible` (the object not hidden).

    The v1 ranges, the stand's width and a plausible aim.
    """
    colour, far = _object_look(rng, name)
    scene = _surroundings(rng)
    scene.update(object_colour=colour + (1.0,),
                 noise=rng.uniform(0.0, 6.0), noise_seed=rng.randrange(2 ** 31),
                 stand_width=math.exp(rng.uniform(*(math.log(w) for w in STAND_RANGE))))
    for draws in range(1, MAX_DRAWS + 1):
        scene.update(_placement(rng, far))
        inside, fraction = view_fraction(name, scene, aspect)
        if not (inside and fraction >= MIN_IN_VIEW):
            continue
        if visible is not None:
            shown = float(visible(scene))
            if not shown >= MIN_VISIBLE:
                continue
            scene.update(visible=round(shown, 4))
        scene.update(draws=draws, in_view=round(fraction, 4))
        return scene
    raise ValueError(f'{name}: no plausible placement in {MAX_DRAWS} draws')


def pose_scene(world, scene):
    """Pose the loaded object, its stand, the colours and walls as `scene` says.

    Returns the palm camera's (eye, rotation) with the scene's wobble. A version-2 or 3
    scene also sets the stand's width; a version-1 scene leaves the stand as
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
    return eye, cam


def render_scene(world, scene, width, height):
    """Pose the loaded object as `scene` says (pose_scene); return the RGB image (uint8 HxWx3)."""
    eye, cam = pose_scene(world, scene)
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

    When every image is written, out_dir/.complete names the scene version ('scenes 3'), so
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
            scene = scene_in_world(world, seed, name, k, version=version, aspect=width / height)
            image = render_scene(world, scene, width, height)
            stem = f'{name}_{k:04d}'
            path = os.path.join(folder, stem + '.png')
            cv2.imwrite(path, image[:, :, ::-1])
            meta = dict(object=name, grasp=spec.grasp, seed=seed, index=k, width=width,
                        height=height, distance_m=round(scene['distance'], 4), scenes=version)
            if version >= 2:
                meta.update(stand_width_m=round(scene['stand_width'], 4),
                            draws=scene['draws'], in_view=scene['in_view'])
            if version == 3:
                meta.update(visible=scene['visible'])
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


# ------------------------------------------------------------------ procedural shapes
#: Shape families of the procedural pretraining scenes (shape_scene_for): pybullet
#: primitives only, no YCB mesh. Each is drawn with its largest extent log-uniform in
#: SHAPE_SIZE_RANGE, standing, lying or turned at random (_shape_rotation).
SHAPE_FAMILIES = ('cube', 'box', 'plate', 'sphere', 'ellipsoid', 'cylinder', 'disc', 'rod',
                  'capsule', 'blob_on_rod')
#: Range (m) of a shape's largest extent (log-uniform).
SHAPE_SIZE_RANGE = (0.01, 0.15)
#: Shapes whose largest extent is under this (m) are 'small', the others 'large': the
#: label is family x size (shape_label), 2 x len(SHAPE_FAMILIES) classes.
SHAPE_SMALL = 0.04


def shape_classes():
    """Return the names of the shape labels ('<family>/small', '<family>/large')."""
    return [f'{family}/{size}' for family in SHAPE_FAMILIES for size in ('small', 'large')]


def shape_label(shape):
    """Return the label index (into shape_classes) of a shape_scene_for shape."""
    small = shape['size'] < SHAPE_SMALL
    return 2 * SHAPE_FAMILIES.index(shape['family']) + (0 if small else 1)


def _random_rotation(rng):
    """Return a uniformly random rotation matrix (a random unit quaternion)."""
    q = np.array([rng.gauss(0.0, 1.0) for _ in range(4)])
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


#: The fraction of shapes turned uniformly at random; the others stand upright or lie
#: (their long axis vertical or horizontal, as objects rest), spun about that axis and
#: tilted up to SHAPE_TILT (rad); the scene's yaw and tilt turn every shape further.
SHAPE_RANDOM_POSE = 0.2
SHAPE_TILT = 0.3


def _shape_rotation(rng):
    """Draw a shape's rotation in its body frame (see SHAPE_RANDOM_POSE)."""
    if rng.random() < SHAPE_RANDOM_POSE:
        return _random_rotation(rng)
    rest = np.eye(3) if rng.random() < 0.5 else _rotation((0, 1, 0), math.pi / 2)
    return (_rotation((1, 0, 0), rng.uniform(-SHAPE_TILT, SHAPE_TILT)) @ rest
            @ _rotation((0, 0, 1), rng.uniform(-math.pi, math.pi)))


def _part_extent(part, rot):
    """Return the half-extents along the body's axes of a part turned by `rot`."""
    kind = part['kind']
    if kind == 'box':
        return np.abs(rot) @ np.array(part['half'])
    if kind in ('sphere', 'ellipsoid'):
        axes = np.array(part['half'])
        return np.sqrt((rot ** 2) @ (axes ** 2))
    # Cylinder and capsule: the local z axis is theirs, half_length the cylinder's half.
    axis = np.abs(rot[:, 2])
    r, h = part['radius'], part['half_length']
    if kind == 'capsule':
        return axis * h + r
    return axis * h + r * np.sqrt(np.clip(1 - axis ** 2, 0.0, 1.0))


def _shape_parts(rng, family, size):
    """Draw the parts (in the shape's own frame, its long axis z) of a family of `size`."""
    def u(lo, hi):
        return rng.uniform(lo, hi)
    if family == 'cube':
        return [dict(kind='box', half=(size / 2,) * 3, at=(0.0, 0.0, 0.0))]
    if family in ('box', 'plate'):
        a, b = (u(0.3, 0.8), u(0.3, 0.8)) if family == 'box' else (u(0.4, 1.0), u(0.05, 0.15))
        return [dict(kind='box', half=(size * a / 2, size * b / 2, size / 2),
                     at=(0.0, 0.0, 0.0))]
    if family == 'sphere':
        return [dict(kind='sphere', half=(size / 2,) * 3, at=(0.0, 0.0, 0.0))]
    if family == 'ellipsoid':
        return [dict(kind='ellipsoid', half=(size * u(0.3, 0.8) / 2, size * u(0.3, 0.8) / 2,
                                             size / 2), at=(0.0, 0.0, 0.0))]
    if family in ('cylinder', 'disc', 'rod'):
        if family == 'cylinder':  # height 0.7-1.5 x the diameter
            ratio = u(0.7, 1.5)
            length, radius = (size, size / ratio / 2) if ratio >= 1 else (size * ratio,
                                                                          size / 2)
        elif family == 'disc':
            length, radius = size * u(0.1, 0.3), size / 2
        else:
            length, radius = size, max(0.0015, size * u(0.03, 0.08))
        return [dict(kind='cylinder', radius=radius, half_length=length / 2,
                     at=(0.0, 0.0, 0.0))]
    if family == 'capsule':
        radius = size * u(0.1, 0.22)
        return [dict(kind='capsule', radius=radius, half_length=size / 2 - radius,
                     at=(0.0, 0.0, 0.0))]
    if family == 'blob_on_rod':
        blob = size * u(0.25, 0.4)
        rod = size - blob
        radius = max(0.0015, size * u(0.02, 0.05))
        head = rng.choice(('sphere', 'box', 'capsule'))
        centre = size / 2 - blob / 2
        if head == 'sphere':
            part = dict(kind='sphere', half=(blob / 2,) * 3, at=(0.0, 0.0, centre))
        elif head == 'box':
            part = dict(kind='box', half=(blob * u(0.4, 0.8) / 2, blob * u(0.1, 0.4) / 2,
                                          blob / 2), at=(0.0, 0.0, centre))
        else:
            r = blob * u(0.25, 0.45)
            part = dict(kind='capsule', radius=r, half_length=max(0.0, blob / 2 - r),
                        at=(0.0, 0.0, centre))
        return [dict(kind='cylinder', radius=radius, half_length=rod / 2,
                     at=(0.0, 0.0, -size / 2 + rod / 2)), part]
    raise ValueError(f'unknown shape family {family!r}; valid: {SHAPE_FAMILIES}')


def _shape_colour(rng):
    """Draw a shape's colour: a third whites and greys, the rest any hue."""
    if rng.random() < 1 / 3:
        grey = rng.uniform(0.35, 1.0)
        return tuple(min(1.0, grey + rng.uniform(-0.04, 0.04)) for _ in range(3))
    return _random_colour(rng, sat=(0.0, 0.9), val=(0.2, 1.0))[:3]


def shape_scene_for(seed, index, aspect=4 / 3):
    """Return the random scene of procedural-shape image `index` (pretraining, no YCB object).

    The camera, surroundings, stand widths, lighting, noise and placements are drawn as in
    scene version 2 (the far distance follows the shape's size as an object's does); the
    object is a `shape`: {'family', 'size' (largest extent, m), 'parts' (pybullet
    primitives in the body's frame, upright or lying or turned at random), 'bounds'
    (its bounding box), 'label' (shape_label)}. Deterministic per (seed, index).
    """
    rng = random.Random(f'amph-shapes-{seed}-{index}')
    family = SHAPE_FAMILIES[rng.randrange(len(SHAPE_FAMILIES))]
    size = math.exp(rng.uniform(*(math.log(s) for s in SHAPE_SIZE_RANGE)))
    rot = _shape_rotation(rng)
    parts = []
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for part in _shape_parts(rng, family, size):
        at = rot @ np.array(part['at'])
        half = _part_extent(part, rot)
        lo, hi = np.minimum(lo, at - half), np.maximum(hi, at + half)
        parts.append(dict(part, at=tuple(float(v) for v in at),
                          rotation=tuple(tuple(float(v) for v in row) for row in rot)))
    shape = dict(family=family, size=size, parts=parts,
                 bounds=(tuple(float(v) for v in lo), tuple(float(v) for v in hi)))
    shape['label'] = shape_label(shape)
    scene = _surroundings(rng)
    scene.update(shape=shape, object_colour=_shape_colour(rng) + (1.0,),
                 noise=rng.uniform(0.0, 6.0), noise_seed=rng.randrange(2 ** 31),
                 stand_width=math.exp(rng.uniform(*(math.log(w) for w in STAND_RANGE))))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    centre = (lo + hi) / 2
    far = _farthest(size)
    for draws in range(1, MAX_DRAWS + 1):
        scene.update(_placement(rng, far))
        inside, fraction = points_view_fraction(corners, centre, scene, aspect)
        if inside and fraction >= MIN_IN_VIEW:
            scene.update(draws=draws, in_view=round(fraction, 4))
            return scene
    raise ValueError(f'shape {index}: no plausible placement in {MAX_DRAWS} draws')


def _quaternion(rot):
    """Return the (x, y, z, w) quaternion of a rotation matrix."""
    m = np.asarray(rot)
    w = math.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return (x, y, z, w)


def _ellipsoid_mesh(half, subdivisions=2):
    """Return (vertices, indices, normals) of an ellipsoid: a subdivided icosahedron."""
    t = (1 + math.sqrt(5)) / 2
    verts = [np.array(v, float) for v in (
        (-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
        (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1))]
    verts = [v / np.linalg.norm(v) for v in verts]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(subdivisions):
        cache, new = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                v = verts[a] + verts[b]
                verts.append(v / np.linalg.norm(v))
                cache[key] = len(verts) - 1
            return cache[key]
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    unit = np.array(verts)
    half = np.array(half, float)
    normals = unit / half
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return (unit * half).tolist(), [i for f in faces for i in f], normals.tolist()


def load_shape(world, shape):
    """Put a shape_scene_for shape in `world` in place of its object (visual only).

    The world's object is removed (no YCB object stays in the scene) and the shape's body
    takes its slot, so render_scene poses, colours and stands it as it does an object.
    """
    import pybullet as pb
    c = world.client
    world.remove_object()
    simple = [p for p in shape['parts'] if p['kind'] != 'ellipsoid']
    if len(simple) != len(shape['parts']):  # an ellipsoid: one mesh
        (part,) = shape['parts']
        vertices, indices, normals = _ellipsoid_mesh(part['half'])
        visual = pb.createVisualShape(
            pb.GEOM_MESH, vertices=vertices, indices=indices, normals=normals,
            visualFramePosition=part['at'],
            visualFrameOrientation=_quaternion(part['rotation']), physicsClientId=c)
    else:
        kinds = {'box': pb.GEOM_BOX, 'sphere': pb.GEOM_SPHERE, 'cylinder': pb.GEOM_CYLINDER,
                 'capsule': pb.GEOM_CAPSULE}
        visual = pb.createVisualShapeArray(
            shapeTypes=[kinds[p['kind']] for p in simple],
            halfExtents=[list(p.get('half', (0.0, 0.0, 0.0))) for p in simple],
            radii=[p.get('radius', p.get('half', (0.0,))[0]) for p in simple],
            lengths=[2 * p.get('half_length', 0.0) for p in simple],
            visualFramePositions=[list(p['at']) for p in simple],
            visualFrameOrientations=[list(_quaternion(p['rotation'])) for p in simple],
            physicsClientId=c)
    world.object = pb.createMultiBody(0, -1, visual, basePosition=(0, 5, 1),
                                      physicsClientId=c)
    world.object_name = f'shape:{shape["family"]}'
    world._object_meta = dict(bounds=[list(shape['bounds'][0]), list(shape['bounds'][1])],
                              com=[0.0, 0.0, 0.0],
                              extents=[h - lo for lo, h in zip(*shape['bounds'])])
    return world.object


def render_shapes(world, seed, indices, width=160, height=120):
    """Yield (image, scene) of the procedural-shape scenes `indices` of `seed`."""
    for index in indices:
        scene = shape_scene_for(seed, index, aspect=width / height)
        load_shape(world, scene['shape'])
        yield render_scene(world, scene, width, height), scene
