"""The shapes-pretrained backbone: shipped file, loading, fallback, Recipe(init='shapes')."""

import json
import os
import warnings

from amph_common import GRASPS
import numpy as np
import pytest
import torch

from amph_perception.vision import PAPER_OBJECT_GRASPS, pretrain, synthetic
from amph_perception.vision.models import build_model, GraspCNN
from amph_perception.vision.preprocess import channels_of, PREPROCESSING, preprocess_batch
from amph_perception.vision.trainer import Recipe, recipe_for, train_default

torch.set_num_threads(1)


def _random_backbone(tmp_path, in_channels=6, seed=3, name='bb.safetensors'):
    torch.manual_seed(seed)
    model = GraspCNN(num_classes=20, in_channels=in_channels)
    with torch.no_grad():
        for module in model.features:
            if isinstance(module, torch.nn.BatchNorm2d):
                module.running_mean.uniform_(-1, 1)
                module.running_var.uniform_(0.5, 2)
    path = tmp_path / name
    path.write_bytes(pretrain.backbone_bytes(model, {'seed': seed}))
    return model, str(path)


def test_shipped_backbone_matches_its_sidecar_and_loads():
    path = pretrain.default_backbone_path()
    with open(path, 'rb') as stream:
        data = stream.read()
    with open(os.path.splitext(path)[0] + '.json', encoding='utf-8') as stream:
        sidecar = json.load(stream)
    assert sidecar['sha256'] == pretrain.sha256_of(data)
    assert sidecar['ycb_objects'] == [] and sidecar['preprocessing'] == PREPROCESSING
    assert len(sidecar['classes']) >= 8 and sidecar['images'] >= 5000
    tensors, meta = pretrain.read_backbone(path)
    assert meta['seed'] == sidecar['seed'] and meta['in_channels'] == channels_of(PREPROCESSING)
    model = build_model('cnn')
    assert pretrain.start_features(model, 'shapes') is True
    own = model.features.state_dict()
    assert set(tensors) == {f'features.{k}' for k in own}
    for key, value in own.items():
        assert torch.equal(value, tensors[f'features.{key}']), key
    # Features only: no output layer in the file (the grasp head is always new).
    assert not any(k.startswith('head') for k in tensors)


def test_backbone_round_trip_sets_features_and_leaves_the_head(tmp_path):
    source, path = _random_backbone(tmp_path)
    torch.manual_seed(0)
    model = build_model('cnn')
    head = {k: v.clone() for k, v in model.head.state_dict().items()}
    before = model.features[0].weight.clone()
    assert pretrain.start_features(model, 'shapes', path) is True
    assert not torch.equal(before, model.features[0].weight)
    for (k, a), b in zip(source.features.state_dict().items(),
                         model.features.state_dict().values()):
        assert torch.equal(a, b), k
    for k, v in model.head.state_dict().items():
        assert torch.equal(v, head[k])
    assert pretrain.start_features(build_model('cnn'), 'scratch', path) is False


def _features(model):
    return {k: v.clone() for k, v in model.features.state_dict().items()}


@pytest.mark.parametrize('damage', ['missing', 'garbage', 'truncated', 'pickle', 'layout'])
def test_a_bad_backbone_warns_one_line_and_leaves_the_model(tmp_path, damage):
    _, path = _random_backbone(tmp_path)
    if damage == 'missing':
        path = str(tmp_path / 'nothing.safetensors')
    elif damage == 'garbage':
        with open(path, 'wb') as stream:
            stream.write(b'\x10\x00\x00\x00\x00\x00\x00\x00{"a": 1} not a file at all')
    elif damage == 'truncated':
        data = open(path, 'rb').read()
        with open(path, 'wb') as stream:
            stream.write(data[:len(data) // 2])
    elif damage == 'pickle':
        torch.save({'x': torch.zeros(2)}, path)
    else:  # a 3-channel backbone for a 6-channel network
        _, path = _random_backbone(tmp_path, in_channels=3)
    model = build_model('cnn')
    before = _features(model)
    with pytest.warns(pretrain.BackboneWarning) as caught:
        assert pretrain.start_features(model, 'shapes', path) is False
    (warning,) = caught
    message = str(warning.message)
    assert '\n' not in message and message.endswith('training from scratch')
    assert path in message
    for k, v in model.features.state_dict().items():
        assert torch.equal(v, before[k]), k


def test_unknown_init_and_the_mlp_are_refused():
    with pytest.raises(ValueError, match='unknown init'):
        pretrain.start_features(build_model('cnn'), 'imagenet')
    with pytest.raises(ValueError, match='needs a CNN'):
        pretrain.start_features(build_model('paper_mlp'), 'shapes')
    assert recipe_for('cnn').init == 'shapes' and recipe_for('paper_mlp').init == 'scratch'
    assert Recipe().init == 'scratch'


def _data():
    objects = ('013_apple', '025_mug', '009_gelatin_box', '062_dice')
    images, names = synthetic.make_set(6, 1, objects, size=(160, 120))
    y = np.array([GRASPS.index(PAPER_OBJECT_GRASPS[n]) for n in names])
    return preprocess_batch(images), y


def test_train_default_starts_from_the_backbone_or_falls_back(tmp_path, monkeypatch):
    x, y = _data()
    recipe = Recipe('cnn', epochs=1, batch_size=8, init='shapes')
    _, good = _random_backbone(tmp_path)
    monkeypatch.setattr(pretrain, 'default_backbone_path', lambda: good)
    with warnings.catch_warnings():
        warnings.simplefilter('error', pretrain.BackboneWarning)
        result = train_default(x, y, recipe, holdout=0)
    assert result.metrics['features_from'] == 'shapes'
    bad = tmp_path / 'corrupt.safetensors'
    bad.write_bytes(b'corrupt')
    monkeypatch.setattr(pretrain, 'default_backbone_path', lambda: str(bad))
    with pytest.warns(pretrain.BackboneWarning, match='corrupt.safetensors'):
        result = train_default(x, y, recipe, holdout=0)
    assert result.metrics['features_from'] == 'scratch'
    assert np.isfinite(result.metrics['final_loss'])


def test_pretrain_learns_shape_classes_with_its_own_head():
    # Two toy "shape classes" (apple-like and dice-like synthetic images): the head has as
    # many outputs as classes and the loss falls.
    images, names = synthetic.make_set(10, 2, ('013_apple', '062_dice'), size=(160, 120))
    labels = np.array([0 if n == '013_apple' else 1 for n in names])
    model, history = pretrain.pretrain(preprocess_batch(images), labels, 2, epochs=6, seed=1)
    assert model.head.out_features == 2
    assert history[-1] < history[0]


def test_feature_lr_scales_the_feature_layers_learning_rate():
    x, y = _data()
    torch.manual_seed(0)
    frozen = build_model('cnn')
    start = {k: v.clone() for k, v in frozen.named_parameters()}
    from amph_perception.vision.trainer import fit
    fit(frozen, x, y, Recipe('cnn', epochs=1, batch_size=8, feature_lr=0.0))
    for name, value in frozen.named_parameters():
        moved = not torch.equal(value, start[name])
        assert moved == name.startswith('head'), name
    torch.manual_seed(0)
    free = build_model('cnn')
    fit(free, x, y, Recipe('cnn', epochs=1, batch_size=8))
    assert not torch.equal(free.features[0].weight, start['features.0.weight'])


def test_a_three_channel_cnn_starts_from_scratch_without_a_warning():
    from amph_perception.vision.preprocess import EXPOSURE_PREPROCESSING
    objects = ('013_apple', '062_dice')
    images, names = synthetic.make_set(6, 1, objects, size=(160, 120))
    y = np.array([GRASPS.index(PAPER_OBJECT_GRASPS[n]) for n in names])
    x = preprocess_batch(images, EXPOSURE_PREPROCESSING)
    assert x.shape[1] == 3
    with warnings.catch_warnings():
        warnings.simplefilter('error', pretrain.BackboneWarning)
        result = train_default(x, y, Recipe('cnn', epochs=1, batch_size=8, init='shapes'),
                               holdout=0)
    assert result.metrics['features_from'] == 'scratch'
    assert pretrain.init_for('shapes', 6) == 'shapes' and pretrain.init_for('scratch', 6) == (
        'scratch')
