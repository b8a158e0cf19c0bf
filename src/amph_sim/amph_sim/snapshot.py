"""PNG pictures of the simulated hand from outside (for the README and reports)."""

import numpy as np
import pybullet as pb


def external_view(world, width=320, height=240, eye_offset=(0.15, -0.13, 0.16),
                  look_at=(0.05, 0.0, 0.09)):
    """Return an RGB image of the hand seen from `eye_offset` (world, from the look-at point).

    look_at is a palm-frame point (default: in front of the palm at the fingers).
    """
    # pybullet's frame: the world's less the hand's travel on a base fixed in its frame.
    target = np.array(world.palm_to_world(look_at)) - world.frame_offset
    eye = target + np.array(eye_offset)
    view = pb.computeViewMatrix(tuple(eye), tuple(target), (0, 0, 1))
    proj = pb.computeProjectionMatrixFOV(45, width / height, 0.01, 5.0)
    _, _, rgba, _, _ = pb.getCameraImage(width, height, view, proj,
                                         renderer=pb.ER_TINY_RENDERER,
                                         lightDirection=(0.5, -0.6, 1.0), shadow=0,
                                         physicsClientId=world.client)
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()


def save_snapshot(world, path, width=320, height=240):
    """Write the external view to `path` (PNG)."""
    import os

    import cv2
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    cv2.imwrite(path, external_view(world, width, height)[:, :, ::-1])
