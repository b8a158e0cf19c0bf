"""Image conversion and the single preprocessing path."""

import numpy as np
import pytest

from amph_perception.vision.preprocess import (channels_of, encode_png, HEIGHT,
                                               image_from_fields, load_image, preprocess,
                                               preprocess_batch, PREPROCESSING, WIDTH)


def _rgb(h=30, w=40, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_encodings_agree():
    rgb = _rgb()
    bgr = rgb[:, :, ::-1].copy()
    rgba = np.concatenate([rgb, np.full(rgb.shape[:2] + (1,), 255, np.uint8)], axis=2)
    h, w = rgb.shape[:2]
    assert np.array_equal(image_from_fields('rgb8', h, w, w * 3, rgb.tobytes()), rgb)
    assert np.array_equal(image_from_fields('bgr8', h, w, w * 3, bgr.tobytes()), rgb)
    assert np.array_equal(image_from_fields('rgba8', h, w, w * 4, rgba.tobytes()), rgb)
    mono = rgb[:, :, 0].copy()
    out = image_from_fields('mono8', h, w, w, mono.tobytes())
    assert out.shape == (h, w, 3) and np.array_equal(out[:, :, 2], mono)


def test_row_padding_is_skipped():
    rgb = _rgb(10, 12)
    padded = np.zeros((10, 12 * 3 + 4), np.uint8)
    padded[:, :36] = rgb.reshape(10, 36)
    assert np.array_equal(image_from_fields('rgb8', 10, 12, 40, padded.tobytes()), rgb)


@pytest.mark.parametrize('args,word', [
    (('yuv422', 10, 10, 20, bytes(200)), 'encoding'),
    (('rgb8', 4, 10, 30, bytes(120)), 'size'),
    (('rgb8', 10, 10, 30, bytes(299)), 'bytes'),
    (('rgb8', 10, 10, 20, bytes(200)), 'step'),
    (('rgb8', 10, 10000, 30000, bytes(10)), 'size'),
])
def test_bad_images_are_refused_with_one_line(args, word):
    with pytest.raises(ValueError) as err:
        image_from_fields(*args)
    assert word in str(err.value) and '\n' not in str(err.value)


def test_preprocess_shape_range_and_determinism():
    x = preprocess(_rgb(120, 160))
    assert x.shape == (channels_of(PREPROCESSING), HEIGHT, WIDTH) and x.dtype == np.float32
    assert -2.01 <= x.min() and x.max() <= 2.01
    assert np.array_equal(x, preprocess(_rgb(120, 160)))
    # A uniform image maps to one value per channel; red differs from blue.
    red = np.zeros((60, 80, 3), np.uint8)
    red[:, :, 0] = 255
    xr = preprocess(red)
    assert np.allclose(xr[0], 2.0) and np.allclose(xr[2], -2.0)
    assert preprocess_batch([]).shape == (0, channels_of(PREPROCESSING), HEIGHT, WIDTH)


def test_png_round_trip_and_unreadable_files(tmp_path):
    rgb = _rgb()
    path = tmp_path / 'a.png'
    path.write_bytes(encode_png(rgb))
    assert np.array_equal(load_image(path), rgb)
    (tmp_path / 'b.png').write_bytes(b'not an image')
    with pytest.raises(ValueError, match='not a decodable image'):
        load_image(tmp_path / 'b.png')
    with pytest.raises(ValueError, match='no such file'):
        load_image(tmp_path / 'missing.png')
