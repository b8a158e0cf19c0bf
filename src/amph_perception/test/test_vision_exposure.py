"""Auto-exposure in the one preprocessing path; older model files keep their preprocessing."""

import json

from amph_common import GRASPS
import numpy as np
import pytest
from safetensors.torch import save as st_save
import torch

from amph_perception.vision import synthetic
from amph_perception.vision.classifier import GraspClassifier, posteriors_of
from amph_perception.vision.dataset import DatasetStore
from amph_perception.vision.model_io import (FORMAT, model_from_bytes, model_to_bytes,
                                             ModelInfo)
from amph_perception.vision.models import build_model
from amph_perception.vision.preprocess import (EXPOSURE_GAIN, exposure_gain,
                                               LEGACY_PREPROCESSING, MEAN, preprocess,
                                               preprocess_batch, PREPROCESSING, STD)
from amph_perception.vision.retrain import RetrainEngine
from amph_perception.vision.versions import ModelVersions

torch.set_num_threads(1)
EXPOSURE = 'exposure-1'  # the 80x60 auto-exposed view alone, 3 channels


def _scene(seed=0, top=120):
    return np.random.default_rng(seed).integers(0, top, (60, 80, 3), dtype=np.uint8)


def test_a_dim_and_a_bright_exposure_of_one_scene_give_the_same_input():
    scene = _scene()
    dim = (scene * 0.5).round().astype(np.uint8)
    x, x_dim = preprocess(scene, EXPOSURE), preprocess(dim, EXPOSURE)
    # The current path (full and centre view, one gain) too.
    assert np.abs(preprocess(scene) - preprocess(dim)).mean() < 0.02
    # Equal up to the rounding of the dim image's pixels (amplified by the gain).
    assert np.abs(x - x_dim).mean() < 0.02 and np.abs(x - x_dim).max() < 0.1
    # Without auto-exposure (the legacy path) they are far apart.
    old, old_dim = preprocess(scene, LEGACY_PREPROCESSING), preprocess(dim, LEGACY_PREPROCESSING)
    assert np.abs(old - old_dim).mean() > 0.3
    # Auto-exposure keeps colour: one gain for all three channels.
    ratio = (x[0] * STD + MEAN) / np.maximum(old[0] * STD + MEAN, 1e-6)
    assert np.allclose(ratio[old[0] * STD + MEAN > 0.05], exposure_gain(scene / 255.0),
                       rtol=1e-4)


def test_gain_limits_black_and_white_frames():
    black = np.zeros((60, 80, 3), np.uint8)
    white = np.full((60, 80, 3), 255, np.uint8)
    assert exposure_gain(black / 255.0) == EXPOSURE_GAIN[1]
    assert exposure_gain(white / 255.0) == EXPOSURE_GAIN[0]
    assert np.allclose(preprocess(black), -MEAN / STD)
    # Highlights saturate: nothing exceeds what a full-scale pixel gives.
    hot = _scene(1, 256)
    hot[20:40, 30:50] = 10  # a dark centre: metering raises the gain
    x = preprocess(hot)
    assert np.isfinite(x).all() and x.max() <= (1 - MEAN) / STD + 1e-6


def test_metering_is_centre_weighted():
    frame = np.full((60, 80, 3), 40, np.uint8)
    centre = frame.copy()
    centre[20:40, 27:53] = 200  # a bright object in the middle
    corner = frame.copy()
    corner[:20, :26] = 200  # the same patch in a corner
    assert exposure_gain(centre / 255.0) < 0.7 * exposure_gain(corner / 255.0)


def test_unknown_preprocessing_is_refused():
    with pytest.raises(ValueError, match='unknown preprocessing'):
        preprocess(_scene(), 'sharpen-9')
    with pytest.raises(ValueError, match='unknown preprocessing'):
        preprocess_batch([_scene()], 'sharpen-9')


def _file(model, extra=None, drop=()):
    tensors = {k: v.detach().contiguous().clone() for k, v in model.state_dict().items()}
    meta = {'format': FORMAT, 'architecture': 'cnn', 'version': 'v0004-full',
            'class_names': json.dumps(list(GRASPS)), 'metrics': '{}', 'temperature': '1.5'}
    meta.update(extra or {})
    for key in drop:
        meta.pop(key)
    return st_save(tensors, metadata=meta)


def test_new_files_name_their_preprocessing():
    torch.manual_seed(0)
    model = build_model('cnn').eval()
    loaded, info = model_from_bytes(model_to_bytes(model, ModelInfo('cnn', 'v1')))
    assert info.preprocessing == PREPROCESSING and loaded.preprocessing == PREPROCESSING
    assert info.warning == ''
    clf = GraspClassifier(loaded, 'cnn', 'v1')
    assert clf.preprocessing == PREPROCESSING and 'WARNING' not in clf.describe()


def test_older_files_load_and_run_with_the_preprocessing_they_were_trained_with():
    torch.manual_seed(0)
    model = build_model('cnn', 3).eval()  # a file from before auto-exposure: 3 channels
    loaded, info = model_from_bytes(_file(model))
    assert info.preprocessing == LEGACY_PREPROCESSING and info.calibrated
    assert 'older preprocessing' in info.warning and '\n' not in info.warning
    clf = GraspClassifier.from_bytes(_file(model))
    assert clf.preprocessing == LEGACY_PREPROCESSING
    assert 'WARNING' in clf.describe() and LEGACY_PREPROCESSING in clf.describe()
    img = (_scene(3) * 0.6).astype(np.uint8)  # dim: the two paths differ
    old_inputs = preprocess_batch([img], LEGACY_PREPROCESSING)
    want = posteriors_of(loaded, old_inputs)[0]
    assert np.allclose(clf.predict(img).posteriors, want, atol=1e-6)
    assert np.allclose(clf.posteriors([img])[0], want, atol=1e-6)
    assert not np.allclose(posteriors_of(loaded, preprocess_batch([img], EXPOSURE))[0], want,
                           atol=1e-4)
    # Saved again, it still says what it was trained with.
    again, info2 = model_from_bytes(model_to_bytes(loaded, ModelInfo('cnn', 'v2')))
    assert info2.preprocessing == LEGACY_PREPROCESSING
    with pytest.raises(ValueError, match='unknown preprocessing') as exc:
        model_from_bytes(_file(model, {'preprocessing': 'exposure-99'}))
    assert '\n' not in str(exc.value)


def test_adapting_an_older_model_keeps_its_preprocessing(tmp_path):
    store = DatasetStore(tmp_path / 'data')
    synthetic.write_dataset(store, 4, 1, ('013_apple', '009_gelatin_box'))
    engine = RetrainEngine(store, ModelVersions(tmp_path / 'models'), 'cnn', epochs=1,
                           holdout=0.25, adapt_newest=3)
    torch.manual_seed(0)
    engine.load_current(_file(build_model('cnn', 3).eval()))
    adapted = engine.adapt()
    assert model_from_bytes(adapted.data)[1].preprocessing == LEGACY_PREPROCESSING
    full = engine.full()
    assert model_from_bytes(full.data)[1].preprocessing == PREPROCESSING


def test_classify_warns_once_about_an_older_file_and_classifies(tmp_path, capsys):
    from amph_perception import classify_cli
    from amph_perception.vision.preprocess import encode_png
    torch.manual_seed(0)
    model_path = tmp_path / 'old.safetensors'
    model_path.write_bytes(_file(build_model('cnn', 3).eval()))
    image = tmp_path / 'scene.png'
    image.write_bytes(encode_png(_scene(1)))
    assert classify_cli.main(['--model', str(model_path), str(image), '--json']) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)['grasp'] in GRASPS
    assert err.count('\n') == 1 and 'warning' in err and LEGACY_PREPROCESSING in err
