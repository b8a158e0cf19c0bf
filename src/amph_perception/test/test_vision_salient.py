"""The salient-view option (exposure-1-salient): the second view follows the object."""

import numpy as np

from amph_perception.vision.preprocess import (channels_of, HEIGHT, MEAN, preprocess,
                                               SALIENT_PREPROCESSING, SALIENT_SHIFT,
                                               salient_origin, STD, WIDTH)

SALIENT = SALIENT_PREPROCESSING


def _scene(row, col, size=8, seed=0):
    """Return a 160x120 frame: a flat wall with faint noise and a bright square at (row, col)."""
    frame = np.full((120, 160, 3), 70, np.uint8)
    frame += np.random.default_rng(seed).integers(0, 6, frame.shape, dtype=np.uint8)
    frame[row:row + size, col:col + size] = 240
    return frame


def test_the_window_moves_to_an_object_off_centre_and_stays_within_its_shift():
    # An object up and to the left (outside the fixed centre 80x60: rows 30-89, cols 40-119).
    top, left = salient_origin(_scene(14, 22))
    assert top <= 14 and top + HEIGHT >= 14 + 8 and left <= 22 and left + WIDTH >= 22 + 8
    # Far in a corner: the window goes only as far as SALIENT_SHIFT allows.
    top, left = salient_origin(_scene(6, 10))
    assert (top, left) == (30 - SALIENT_SHIFT[1], 40 - SALIENT_SHIFT[0])
    top, left = salient_origin(_scene(100, 140))
    assert (top, left) == (30 + SALIENT_SHIFT[1], 40 + SALIENT_SHIFT[0])


def test_the_salient_view_holds_the_object_the_centre_view_misses():
    frame = _scene(12, 20)
    x = preprocess(frame, SALIENT) * STD + MEAN
    centre = preprocess(frame, 'exposure-1-centre') * STD + MEAN
    assert x.shape == (6, HEIGHT, WIDTH) and channels_of(SALIENT) == 6
    # The first three channels are the same full view as the centre preprocessing's.
    assert np.allclose(x[:3], centre[:3], atol=1e-6)
    # The object (64 px at 160x120) is whole in the salient view, absent from the centre one.
    assert (x[3] > 0.9).sum() == 64 and (centre[3] > 0.9).sum() == 0
