"""Temperature scaling: fitted right, stored in the model file, applied at inference."""

import json

from amph_common import GRASPS
import numpy as np
import pytest
from safetensors.torch import save as st_save
import torch

from amph_perception.vision import PAPER_OBJECT_GRASPS, synthetic
from amph_perception.vision.calibration import (expected_calibration_error, fit_temperature,
                                                posteriors_from_logits, reliability, softmax)
from amph_perception.vision.classifier import GraspClassifier, logits_of, posteriors_of
from amph_perception.vision.model_io import FORMAT, model_from_bytes, model_to_bytes, ModelInfo
from amph_perception.vision.models import build_model
from amph_perception.vision.preprocess import channels_of, preprocess_batch, PREPROCESSING
from amph_perception.vision.trainer import Recipe, train_default, train_paper

torch.set_num_threads(1)


def _sampled(true_t, n=4000, seed=0):
    """Logits and labels drawn from softmax(logits / true_t): calibrated at true_t."""
    rng = np.random.default_rng(seed)
    logits = rng.normal(0, 2.0, (n, 6))
    p = softmax(logits, true_t)
    labels = np.array([rng.choice(6, p=row) for row in p])
    return logits, labels


@pytest.mark.parametrize('true_t', [0.4, 1.0, 2.5])
def test_fitted_temperature_recovers_the_true_one_and_lowers_the_ece(true_t):
    logits, labels = _sampled(true_t)
    t = fit_temperature([logits], labels)
    assert abs(np.log(t / true_t)) < 0.12, (t, true_t)
    raw = expected_calibration_error(softmax(logits), labels)
    fitted = expected_calibration_error(softmax(logits, t), labels)
    assert fitted < 0.03
    if true_t != 1.0:
        assert raw > 2 * fitted


def test_ece_and_reliability_measure_the_gap():
    labels = np.zeros(100, np.int64)
    post = np.full((100, 6), 0.02)
    post[:, 0] = 0.9
    post[:20, 0], post[:20, 1] = 0.02, 0.9  # 80 % right at confidence 0.9
    assert expected_calibration_error(post, labels) == pytest.approx(0.1)
    rel = reliability(post, labels, 0.6)
    assert rel['accepted'] == 1.0 and rel['accepted_correct'] == pytest.approx(0.8)
    assert rel['correct_rejected'] == 0.0
    assert np.isnan(expected_calibration_error(np.zeros((0, 6)), []))
    assert fit_temperature([np.zeros((0, 6))], []) == 1.0


def test_temperature_travels_in_the_file_and_scales_the_published_posteriors():
    torch.manual_seed(0)
    model = build_model('cnn').eval()
    x = np.random.default_rng(1).normal(0, 1, (4, channels_of(PREPROCESSING), 60, 80)).astype(
        np.float32)
    views = logits_of(model, x)
    assert len(views) == 2  # the image and its mirror
    model.temperature = 0.25
    loaded, info = model_from_bytes(model_to_bytes(model, ModelInfo('cnn', 'v1')))
    assert info.temperature == 0.25 and info.calibrated and loaded.temperature == 0.25
    got = posteriors_of(loaded, x)
    assert np.allclose(got, posteriors_from_logits(views, 0.25), atol=1e-5)
    assert not np.allclose(got, posteriors_from_logits(views, 1.0), atol=1e-3)
    clf = GraspClassifier.from_bytes(model_to_bytes(model, ModelInfo('cnn', 'v1')))
    assert clf.temperature == 0.25 and 'temperature 0.25' in clf.describe()


def _old_file(model, extra=None):
    """Write a model file as it was before calibration existed (no temperature)."""
    tensors = {k: v.detach().contiguous().clone() for k, v in model.state_dict().items()}
    meta = {'format': FORMAT, 'architecture': 'cnn', 'version': 'v0003-full',
            'class_names': json.dumps(list(GRASPS)), 'metrics': '{}'}
    meta.update(extra or {})
    return st_save(tensors, metadata=meta)


def test_older_files_load_uncalibrated_and_bad_temperatures_are_refused():
    torch.manual_seed(0)
    model = build_model('cnn', 3).eval()  # older files are 3-channel, fixed-0
    loaded, info = model_from_bytes(_old_file(model))
    assert info.temperature == 1.0 and not info.calibrated
    x = np.random.default_rng(2).normal(0, 1, (2, 3, 60, 80)).astype(np.float32)
    assert np.allclose(posteriors_of(loaded, x), posteriors_of(model, x), atol=1e-6)
    clf = GraspClassifier.from_bytes(_old_file(model))
    assert 'uncalibrated' in clf.describe()
    for bad in ('nan', '-1', 'hot', '0'):
        with pytest.raises(ValueError, match='temperature') as exc:
            model_from_bytes(_old_file(model, {'temperature': bad}))
        assert '\n' not in str(exc.value)


def test_training_calibrates_on_the_held_out_split():
    objects = ('013_apple', '025_mug', '009_gelatin_box', '062_dice')
    images, names = synthetic.make_set(12, 1, objects, size=(80, 60))
    x = preprocess_batch(images)
    y = np.array([GRASPS.index(PAPER_OBJECT_GRASPS[n]) for n in names])
    res = train_default(x, y, Recipe('cnn', epochs=6, batch_size=16, lr=3e-3,
                                     label_smoothing=0.1), holdout=0.25)
    cal = res.metrics['calibration']
    assert cal['source'] == 'held-out split' and cal['n'] == res.metrics['n_test']
    assert res.model.temperature == cal['temperature'] != 1.0
    # The same ECE (float32 against float64 softmax: equal to ~1e-9).
    assert cal['ece_after'] == pytest.approx(res.metrics['ece'], abs=1e-6)
    # Nothing held out: calibrated on new placements and lighting of the training images.
    res = train_default(x, y, Recipe('cnn', epochs=2, batch_size=16), holdout=0)
    assert res.metrics['calibration']['source'] == 'augmented training views'
    assert res.metrics['calibration']['n'] == 2 * len(y)
    res = train_paper(x, y, Recipe('paper_mlp', epochs=2, batch_size=8, augment=False), folds=2)
    assert res.metrics['calibration']['source'].startswith('validation split')
    assert res.model.temperature == res.metrics['calibration']['temperature']
