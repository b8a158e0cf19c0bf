"""Synthetic palm-camera images of coloured shapes, standing in for rendered YCB objects.

Only for tests and for running the benchmark without rendered data; every result made from
these images says so.
"""

import cv2
import numpy as np

from amph_perception.vision import PAPER_OBJECT_GRASPS

# object -> (shape, RGB colour)
_LOOK = {
    '013_apple': ('disc', (200, 30, 30)),
    '025_mug': ('mug', (40, 60, 200)),
    '019_pitcher_base': ('pitcher', (40, 160, 200)),
    '009_gelatin_box': ('box', (220, 60, 160)),
    '031_spoon': ('spoon', (170, 170, 180)),
    '062_dice': ('dice', (240, 240, 240)),
    '011_banana': ('arc', (230, 210, 40)),
}
OBJECTS = tuple(PAPER_OBJECT_GRASPS)


def render(obj, rng, size=(160, 120)):
    """Return one RGB image (H, W, 3) of `obj` with random pose, scale, light and noise."""
    w, h = size
    bg = rng.integers(60, 140, size=3)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = bg
    shape, colour = _LOOK[obj]
    colour = tuple(int(np.clip(c * rng.uniform(0.8, 1.2), 0, 255)) for c in colour)
    cx = int(w / 2 + rng.uniform(-0.15, 0.15) * w)
    cy = int(h / 2 + rng.uniform(-0.15, 0.15) * h)
    s = rng.uniform(0.8, 1.2) * h / 4
    ang = rng.uniform(-30, 30)
    if shape == 'disc':
        cv2.circle(img, (cx, cy), int(s), colour, -1)
    elif shape in ('mug', 'pitcher'):
        bw, bh = (s * 1.2, s * 1.6) if shape == 'mug' else (s * 1.6, s * 2.2)
        _rot_rect(img, (cx, cy), (bw, bh), ang, colour)
        hx = int(cx + bw * 0.7)
        cv2.ellipse(img, (hx, cy), (int(s * 0.4), int(s * 0.6)), ang, -90, 90, colour,
                    max(2, int(s * 0.15)))
    elif shape == 'box':
        _rot_rect(img, (cx, cy), (s * 2.6, s * 0.6), ang, colour)
    elif shape == 'spoon':
        _rot_rect(img, (cx, cy), (s * 3.0, s * 0.18), ang, colour)
        tip = (int(cx + 1.5 * s * np.cos(np.radians(ang))),
               int(cy + 1.5 * s * np.sin(np.radians(ang))))
        cv2.ellipse(img, tip, (int(s * 0.45), int(s * 0.3)), ang, 0, 360, colour, -1)
    elif shape == 'dice':
        _rot_rect(img, (cx, cy), (s * 0.7, s * 0.7), ang, colour)
        cv2.circle(img, (cx, cy), max(1, int(s * 0.08)), (20, 20, 20), -1)
    elif shape == 'arc':
        cv2.ellipse(img, (cx, cy), (int(s * 1.4), int(s * 0.9)), ang, 200, 340, colour,
                    max(3, int(s * 0.4)))
    noise = rng.normal(0, 6, img.shape)
    return np.clip(img.astype(np.float64) + noise, 0, 255).astype(np.uint8)


def _rot_rect(img, centre, dims, angle, colour):
    box = cv2.boxPoints(((float(centre[0]), float(centre[1])),
                         (float(dims[0]), float(dims[1])), float(angle)))
    cv2.fillPoly(img, [box.astype(np.int32)], colour)


def make_set(per_object, seed, objects=OBJECTS, size=(160, 120)):
    """Return (images, object names) with `per_object` images of each object."""
    rng = np.random.default_rng(seed)
    images, names = [], []
    for obj in objects:
        for _ in range(per_object):
            images.append(render(obj, rng, size))
            names.append(obj)
    return images, names


def make_inputs(per_object, seed, objects=OBJECTS, size=(80, 60)):
    """Return make_set's images as network inputs, their grasps' indices and object names."""
    from amph_common import GRASPS
    from amph_perception.vision.preprocess import preprocess_batch
    images, names = make_set(per_object, seed, objects, size)
    labels = np.array([GRASPS.index(PAPER_OBJECT_GRASPS[n]) for n in names])
    return preprocess_batch(images), labels, np.array(names)


def write_dataset(store, per_object, seed, objects=OBJECTS):
    """Write a synthetic dataset through a DatasetStore (sidecars carry the object)."""
    images, names = make_set(per_object, seed, objects)
    for i, (img, obj) in enumerate(zip(images, names)):
        store.add(img, PAPER_OBJECT_GRASPS[obj], {'object': obj, 'source': 'synthetic'},
                  example_id=f'{obj}-{seed}-{i:04d}')
    return len(images)
