"""Models travel as safetensors bytes; pickle checkpoints are refused without running code."""

import os
import pickle

import numpy as np
import pytest
import torch

from amph_perception.vision.classifier import GraspClassifier
from amph_perception.vision.model_io import (load_model_file, model_from_bytes,
                                             model_to_bytes, ModelInfo, save_model_file)
from amph_perception.vision.models import build_model
from amph_perception.vision.preprocess import channels_of, PREPROCESSING

torch.set_num_threads(1)


@pytest.mark.parametrize('arch', ['cnn', 'paper_mlp'])
def test_round_trip_gives_identical_outputs(arch):
    torch.manual_seed(0)
    model = build_model(arch).eval()
    data = model_to_bytes(model, ModelInfo(arch, 'v0007-test', metrics={'accuracy': 0.5}))
    loaded, info = model_from_bytes(data)
    assert info.architecture == arch and info.version == 'v0007-test'
    assert info.metrics['accuracy'] == 0.5
    x = torch.randn(3, channels_of(PREPROCESSING), 60, 80)
    with torch.no_grad():
        assert torch.equal(model(x), loaded(x))
    clf = GraspClassifier.from_bytes(data)
    img = np.random.default_rng(1).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    pred = clf.predict(img)
    assert abs(pred.posteriors.sum() - 1) < 1e-6 and pred.inference_ms > 0
    assert pred.index == int(np.argmax(clf.posteriors([img])[0]))


class _Evil:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, 'w'))


def test_pickle_checkpoints_are_refused_and_run_no_code(tmp_path):
    marker = tmp_path / 'pwned'
    evil = tmp_path / 'evil.pt'
    with open(evil, 'wb') as f:
        pickle.dump(_Evil(str(marker)), f)
    with pytest.raises(ValueError, match='pickle'):
        load_model_file(evil)
    assert not marker.exists()
    zipped = tmp_path / 'torch.pt'
    torch.save(build_model('cnn').state_dict(), zipped)
    with pytest.raises(ValueError, match='pickle'):
        load_model_file(zipped)


@pytest.mark.parametrize('first', [b'\x80', b'PK'])
def test_a_safetensors_header_whose_length_begins_like_a_pickle_loads(first):
    # The header's length comes first (8 bytes, little-endian): 128 modulo 256 begins with
    # pickle's 0x80, 19280 modulo 65536 with zip's "PK". Such a model was refused.
    model = build_model('paper_mlp')
    for pad in range(0, 70000, 8):
        data = model_to_bytes(model, ModelInfo('paper_mlp', 'v', metrics={'pad': 'x' * pad}))
        if data[:len(first)] == first:
            break
    else:
        pytest.fail(f'no header length begins with {first!r}')
    loaded, info = model_from_bytes(data)
    assert info.metrics['pad'] == 'x' * pad
    x = torch.rand(2, channels_of(PREPROCESSING), 60, 80)
    assert torch.equal(loaded(x[:, :3]), model.eval()(x[:, :3]))


def test_invalid_models_are_refused(tmp_path):
    model = build_model('cnn')
    data = model_to_bytes(model, ModelInfo('cnn', 'v1'))
    with pytest.raises(ValueError, match='safetensors'):
        model_from_bytes(b'garbage-garbage-garbage')
    with pytest.raises(ValueError):
        model_from_bytes(data[:len(data) // 2])
    # Weights of one architecture labelled as the other.
    mlp = model_to_bytes(build_model('paper_mlp'), ModelInfo('paper_mlp', 'v2'))
    relabelled = mlp.replace(b'"paper_mlp"', b'"cnn"      ', 1)
    with pytest.raises(ValueError, match='do not fit'):
        model_from_bytes(relabelled)
    with pytest.raises(ValueError, match='no such file'):
        load_model_file(tmp_path / 'none.safetensors')


def test_save_is_atomic_and_replaces(tmp_path):
    path = tmp_path / 'm.pt'
    save_model_file(path, build_model('cnn'), ModelInfo('cnn', 'a'))
    save_model_file(path, build_model('cnn'), ModelInfo('cnn', 'b'))
    assert load_model_file(path)[1].version == 'b'
    assert os.listdir(tmp_path) == ['m.pt']


@pytest.mark.parametrize('channels', [3, 6])
def test_files_with_and_without_the_block_one_tap_load_in_their_own_layout(channels):
    torch.manual_seed(2)
    old = build_model('cnn', channels).eval()
    new = build_model('cnn', channels, tap_first=True).eval()
    assert new.tap_first and not old.tap_first
    assert new.head.in_features == old.head.in_features + 2 * 16
    prep = 'exposure-1-centre' if channels == 6 else 'exposure-1'
    old.preprocessing = new.preprocessing = prep
    for model in (old, new):
        loaded, _info = model_from_bytes(model_to_bytes(model, ModelInfo('cnn', 'v1')))
        assert loaded.tap_first == model.tap_first
        x = torch.randn(2, channels, 60, 80)
        with torch.no_grad():
            assert torch.equal(model(x), loaded(x))
    # A head that fits neither layout is refused with the layer's shapes, not a traceback.
    state = old.state_dict()
    state['head.weight'] = torch.zeros(6, 7)
    from safetensors.torch import save as st_save
    data = model_to_bytes(old, ModelInfo('cnn', 'v1'))
    meta = __import__('json').loads(data[8:8 + int.from_bytes(data[:8], 'little')])
    bad = st_save({k: v.contiguous() for k, v in state.items()}, metadata=meta['__metadata__'])
    with pytest.raises(ValueError, match='weights do not fit cnn'):
        model_from_bytes(bad)


def test_a_model_file_is_readable_as_the_umask_allows(tmp_path):
    old = os.umask(0o022)
    try:
        save_model_file(tmp_path / 'm.safetensors', build_model('cnn'), ModelInfo('cnn', 'a'))
        os.umask(0o077)
        save_model_file(tmp_path / 'p.safetensors', build_model('cnn'), ModelInfo('cnn', 'b'))
    finally:
        os.umask(old)
    assert os.stat(tmp_path / 'm.safetensors').st_mode & 0o777 == 0o644   # was 0600
    assert os.stat(tmp_path / 'p.safetensors').st_mode & 0o777 == 0o600
