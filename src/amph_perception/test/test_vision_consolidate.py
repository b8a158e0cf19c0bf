"""Consolidation: the base model trained further on every stored example, and cancelled."""

import threading

import numpy as np
import pytest
import torch

from amph_perception.vision import retrain, synthetic, trainer
from amph_perception.vision.dataset import DatasetStore
from amph_perception.vision.model_io import model_from_bytes
from amph_perception.vision.retrain import Cancelled, RetrainEngine, RetrainError
from amph_perception.vision.versions import ModelVersions

torch.set_num_threads(1)
SMALL = (80, 60)
OBJECTS = ('013_apple', '009_gelatin_box')


def _engine(tmp_path, **kwargs):
    store = DatasetStore(tmp_path / 'data')
    synthetic.write_dataset(store, 6, 1, OBJECTS)
    kwargs.setdefault('consolidate_epochs', 2)
    engine = RetrainEngine(store, ModelVersions(tmp_path / 'models'), 'cnn', epochs=2,
                           adapt_newest=3, **kwargs)
    return store, engine


def _features(model):
    return torch.cat([p.detach().flatten() for p in model.features.parameters()])


def test_consolidation_trains_the_base_model_further_on_every_stored_example(tmp_path):
    store, engine = _engine(tmp_path)
    with pytest.raises(RetrainError, match='FULL retrain first'):
        engine.consolidate()
    full = engine.full()
    base = model_from_bytes(full.data)[0]
    synthetic.write_dataset(store, 3, 2, ('025_mug',))
    adapted = engine.adapt()
    assert engine.base[1].version == full.version  # fast adaptation leaves the base
    out = engine.consolidate()
    assert out.version == 'v0003-consolidate' and out.num_examples == len(store.examples())
    assert out.metrics['mode'] == 'consolidate'
    assert out.metrics['base_version'] == full.version  # not the adapted model
    assert out.metrics['recipe']['epochs'] == 2
    model = model_from_bytes(out.data)[0]
    # Every layer moved from the base, the feature layers too (fast adaptation's do not).
    assert not torch.allclose(_features(model), _features(base))
    assert torch.equal(_features(model_from_bytes(adapted.data)[0]), _features(base))
    assert engine.current[1].version == engine.base[1].version == out.version
    # The figures are of the published model on the stored examples.
    _, x, y, _ = engine._inputs(store.examples(), model.preprocessing)
    assert out.metrics['accuracy'] == pytest.approx(trainer.evaluate(model, x, y)['accuracy'])
    assert out.metrics['calibration']['temperature'] == pytest.approx(model.temperature)


def test_consolidation_refuses_bad_settings_in_one_line(tmp_path):
    for epochs, scale in ((0, 0.3), (2, float('nan')), (2, -1.0), (1.5, 0.3)):
        with pytest.raises(ValueError, match='fine-tune'):
            RetrainEngine(DatasetStore(tmp_path / 'd'), ModelVersions(tmp_path / 'm'),
                          consolidate_epochs=epochs, consolidate_lr_scale=scale)


def _hold_in_fit(monkeypatch):
    """Make trainer.fit wait after each epoch until released: (started, release) events."""
    started, release = threading.Event(), threading.Event()
    real_fit = trainer.fit

    def slow_fit(model, inputs, labels, recipe, progress=None, rows=None):
        def held(epoch, epochs, loss):
            started.set()
            release.wait(10)
            if progress is not None:
                progress(epoch, epochs, loss)
        return real_fit(model, inputs, labels, recipe, held, rows)
    monkeypatch.setattr(trainer, 'fit', slow_fit)
    return started, release


def test_a_fast_adaptation_runs_at_once_and_outdates_a_running_consolidation(
        tmp_path, monkeypatch):
    store, engine = _engine(tmp_path, consolidate_epochs=5)
    engine.full()
    synthetic.write_dataset(store, 3, 2, ('025_mug',))
    started, release = _hold_in_fit(monkeypatch)
    result = {}

    def consolidate():
        try:
            result['out'] = engine.consolidate()
        except RetrainError as exc:
            result['error'] = exc
    worker = threading.Thread(target=consolidate)
    worker.start()
    assert started.wait(30)
    # A second consolidation waits for the first (here: too short a wait, so refused).
    monkeypatch.setattr(retrain, 'CANCEL_WAIT_S', 0.2)
    with pytest.raises(RetrainError, match='still running'):
        engine.consolidate()
    # A fast adaptation does not wait for the consolidation held in its first epoch.
    out = engine.adapt()
    assert out.version == 'v0002-adapt' and worker.is_alive()
    release.set()
    worker.join(60)
    assert isinstance(result.get('error'), Cancelled)
    assert 'after epoch 1 of 5' in str(result['error'])
    assert 'out' not in result
    assert engine.current[1].version == 'v0002-adapt' and engine.base[1].version == 'v0001-full'
    assert engine.versions.versions() == ['v0001-full', 'v0002-adapt']
    # The next consolidation starts from the base and publishes.
    monkeypatch.setattr(retrain, 'CANCEL_WAIT_S', 60.0)
    assert engine.consolidate().version == 'v0003-consolidate'


def test_a_full_retrain_is_refused_while_another_full_retrain_runs(tmp_path, monkeypatch):
    _store, engine = _engine(tmp_path)
    started, release = _hold_in_fit(monkeypatch)
    worker = threading.Thread(target=engine.full)
    worker.start()
    assert started.wait(30)
    engine.cancel()  # stops consolidations only
    with pytest.raises(RetrainError, match='already running'):
        engine.adapt()
    release.set()
    worker.join(60)
    assert engine.current[1].version == 'v0001-full'
    assert np.isfinite(engine.current[1].metrics['accuracy'])


def test_a_consolidation_outdated_while_it_loads_stops_there(tmp_path, monkeypatch):
    _store, engine = _engine(tmp_path)
    engine.full()
    real_preprocess, seen = retrain.preprocess, []

    def preprocess(image, method):
        seen.append(1)
        if len(seen) == 3:
            engine.cancel()  # as a fast adaptation starting now does
        return real_preprocess(image, method)
    monkeypatch.setattr(retrain, 'preprocess', preprocess)
    with pytest.raises(Cancelled, match='while it loaded the examples'):
        engine.consolidate()
    assert len(seen) == 3  # not all 12 stored examples
    assert engine.current[1].version == 'v0001-full'
