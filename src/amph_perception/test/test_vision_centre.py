"""The centre view (exposure-1-centre): its input, its networks, and older files beside it."""

import cv2
import numpy as np
import pytest
import torch

from amph_perception.vision.classifier import GraspClassifier, posteriors_of
from amph_perception.vision.model_io import model_from_bytes, model_to_bytes, ModelInfo
from amph_perception.vision.models import build_model
from amph_perception.vision.preprocess import (CENTRE_PREPROCESSING, channels_of,
                                               exposure_gain, HEIGHT, LEGACY_PREPROCESSING,
                                               MEAN, preprocess, preprocess_batch, STD, WIDTH)
from amph_perception.vision.trainer import augment_batch, recipe_for, train_default

torch.set_num_threads(1)
CENTRE = CENTRE_PREPROCESSING
EXPOSURE = 'exposure-1'


def _frame(seed=0, h=120, w=160, top=140):
    return np.random.default_rng(seed).integers(0, top, (h, w, 3), dtype=np.uint8)


def _pixels(x):
    """Undo the normalisation: 0..1 pixels (C, H, W)."""
    return x * STD + MEAN


def test_the_input_is_the_full_view_then_the_native_centre_with_one_gain():
    frame = _frame()
    x = preprocess(frame, CENTRE)
    assert x.shape == (6, HEIGHT, WIDTH) and x.dtype == np.float32 and channels_of(CENTRE) == 6
    # The first three channels are exactly what exposure-1 gives the same frame.
    assert np.allclose(x[:3], preprocess(frame, EXPOSURE), atol=1e-6)
    # The last three are the middle 80x60 of the 160x120 frame, unresized, with the gain of
    # the full view (not one metered on the crop).
    small = cv2.resize(frame, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA) / 255.0
    gain = exposure_gain(small)
    crop = frame[30:90, 40:120].transpose(2, 0, 1) / 255.0
    assert np.allclose(_pixels(x[3:]), np.minimum(crop * gain, 1.0), atol=1e-5)
    assert np.array_equal(x, preprocess(frame, CENTRE))
    assert preprocess_batch([], CENTRE).shape == (0, 6, HEIGHT, WIDTH)
    assert preprocess_batch([frame, frame], CENTRE).shape == (2, 6, HEIGHT, WIDTH)


def test_a_small_object_in_the_middle_has_four_times_the_pixels_in_the_centre_view():
    frame = np.full((120, 160, 3), 60, np.uint8)
    frame[58:62, 78:82] = 250  # a 4x4 px dice at 160x120
    x = _pixels(preprocess(frame, CENTRE))
    bright = (x[0] > x[0].mean() + 0.2).sum(), (x[3] > x[3].mean() + 0.2).sum()
    assert bright == (4, 16)


def test_any_size_is_brought_to_160x120_first():
    big = _frame(1, 240, 320)
    want = preprocess(cv2.resize(big, (160, 120), interpolation=cv2.INTER_AREA), CENTRE)
    assert np.allclose(preprocess(big, CENTRE), want, atol=1e-6)
    small = _frame(2, 30, 40)
    grown = cv2.resize(small, (160, 120), interpolation=cv2.INTER_LINEAR)
    assert np.allclose(preprocess(small, CENTRE), preprocess(grown, CENTRE), atol=1e-6)
    # The 80x60 paths are unchanged for a small frame: area interpolation, as before.
    assert np.allclose(preprocess(small, EXPOSURE)[0] * STD + MEAN,
                       np.minimum(cv2.resize(small, (80, 60), interpolation=cv2.INTER_AREA)
                                  [:, :, 0] / 255.0 * exposure_gain(
                                      cv2.resize(small, (80, 60),
                                                 interpolation=cv2.INTER_AREA) / 255.0), 1),
                       atol=1e-5)


def test_a_centre_network_round_trips_and_classifies_its_own_input():
    torch.manual_seed(0)
    net = build_model('cnn', 6).eval()
    assert net.features[0].in_channels == 6
    loaded, info = model_from_bytes(model_to_bytes(net, ModelInfo('cnn', 'v1',
                                                                  preprocessing=CENTRE)))
    assert info.preprocessing == CENTRE and loaded.in_channels == 6
    clf = GraspClassifier(loaded, 'cnn', 'v1')
    assert clf.preprocessing == CENTRE
    frame = _frame(3)
    want = posteriors_of(loaded, preprocess_batch([frame], CENTRE))[0]
    assert np.allclose(clf.predict(frame).posteriors, want, atol=1e-6)
    assert np.allclose(clf.posteriors([frame])[0], want, atol=1e-6)
    # A fresh 6-channel network is taken to need the centre view.
    assert GraspClassifier(build_model('cnn', 6), 'cnn').preprocessing == CENTRE


def test_a_network_cannot_be_stored_under_a_preprocessing_of_another_channel_count():
    for channels, method in ((6, EXPOSURE), (3, CENTRE), (6, LEGACY_PREPROCESSING)):
        net = build_model('cnn', channels)
        net.preprocessing = method
        with pytest.raises(ValueError, match='input channels') as exc:
            model_to_bytes(net, ModelInfo('cnn', 'v1'))
        assert '\n' not in str(exc.value)
    with pytest.raises(ValueError, match='channel count'):
        build_model('cnn', 4)


def test_older_exposure_1_files_still_load_and_classify_as_before():
    torch.manual_seed(0)
    old = build_model('cnn', 3).eval()
    old.preprocessing = EXPOSURE
    loaded, info = model_from_bytes(model_to_bytes(old, ModelInfo('cnn', 'v0003-full')))
    assert info.preprocessing == EXPOSURE and loaded.in_channels == 3
    clf = GraspClassifier(loaded, 'cnn', 'v0003-full')
    frame = (_frame(4) * 0.5).astype(np.uint8)
    want = posteriors_of(old, preprocess_batch([frame], EXPOSURE))[0]
    assert np.allclose(clf.predict(frame).posteriors, want, atol=1e-6)


def test_the_paper_mlp_reads_the_full_view_only():
    torch.manual_seed(0)
    mlp = build_model('paper_mlp').eval()
    frames = [_frame(5), _frame(6)]
    six, three = preprocess_batch(frames, CENTRE), preprocess_batch(frames, EXPOSURE)
    assert np.allclose(posteriors_of(mlp, six), posteriors_of(mlp, three), atol=1e-6)
    for method in (CENTRE, EXPOSURE):  # stored under either, it loads and runs
        mlp.preprocessing = method
        loaded, info = model_from_bytes(model_to_bytes(mlp, ModelInfo('paper_mlp', 'm')))
        assert info.preprocessing == method
        clf = GraspClassifier(loaded, 'paper_mlp')
        assert np.allclose(clf.posteriors(frames), posteriors_of(mlp, three), atol=1e-6)


def test_augmentation_moves_both_views_as_one_picture():
    # A bright dot in the middle of the full view is the middle of the centre view too: the
    # same transform (twice the shift in the centre view) keeps the two views in register.
    x = torch.full((16, 6, 60, 80), -1.0)
    x[:, :3, 29:31, 39:41] = 1.0
    x[:, 3:, 28:32, 38:42] = 1.0
    out = augment_batch(x, torch.Generator().manual_seed(0))
    assert out.shape == x.shape

    def centroid(img):
        w = (img - img.min()).clamp(min=0)
        w = torch.where(w > 0.5 * w.max(), w, torch.zeros_like(w))
        ys, xs = torch.meshgrid(torch.arange(60.0), torch.arange(80.0), indexing='ij')
        return float((w * xs).sum() / w.sum() - 39.5), float((w * ys).sum() / w.sum() - 29.5)
    moved = 0
    for i in range(16):
        (fx, fy), (cx, cy) = centroid(out[i, 0]), centroid(out[i, 3])
        assert abs(cx - 2 * fx) < 1.0 and abs(cy - 2 * fy) < 1.0
        moved += abs(fx) + abs(fy) > 1
    assert moved >= 8
    # One lighting per colour channel across the two views.
    flat = torch.ones(2, 6, 60, 80)
    lit = augment_batch(flat, torch.Generator().manual_seed(3))
    assert torch.allclose(lit[:, :3], lit[:, 3:], atol=1e-5)


def test_a_centre_network_trains_and_keeps_its_preprocessing():
    rng = np.random.default_rng(7)
    frames, labels = [], []
    for k in range(24):  # a small red or blue square in the middle: visible in the crop
        f = rng.integers(40, 80, (120, 160, 3), dtype=np.uint8)
        f[56:64, 76:84] = (220, 30, 30) if k % 2 else (30, 30, 220)
        frames.append(f)
        labels.append(k % 2)
    x = preprocess_batch(frames, CENTRE)
    recipe = recipe_for('cnn')
    recipe.epochs = 4
    result = train_default(x, np.array(labels), recipe, holdout=0)
    assert result.model.in_channels == 6
    data = model_to_bytes(result.model, ModelInfo('cnn', 't', preprocessing=CENTRE))
    assert model_from_bytes(data)[1].preprocessing == CENTRE
