"""Training learns, the paper protocol splits right, adaptation learns without forgetting."""

import dataclasses

from amph_common import GRASPS
import numpy as np
import pytest
import torch

from amph_perception.vision import synthetic, trainer
from amph_perception.vision.dataset import DatasetStore
from amph_perception.vision.model_io import model_from_bytes, preprocessing_of
from amph_perception.vision.preprocess import preprocess_batch
from amph_perception.vision.retrain import RetrainEngine, RetrainError
from amph_perception.vision.trainer import (adapt, adapt_recipe_for, AdaptRecipe, evaluate,
                                            Recipe, stratified_split, train_default,
                                            train_paper)
from amph_perception.vision.versions import ModelVersions

torch.set_num_threads(1)
SMALL = (80, 60)


def _data(objects, per_object, seed):
    return synthetic.make_inputs(per_object, seed, objects)


def test_stratified_split_keeps_class_proportions():
    labels = np.repeat(np.arange(4), [8, 8, 12, 4])
    parts = stratified_split(labels, [0.5, 0.25, 0.25], seed=3)
    assert sorted(np.concatenate(parts).tolist()) == list(range(len(labels)))
    for cls, n in zip(range(4), [8, 8, 12, 4]):
        counts = [int((labels[p] == cls).sum()) for p in parts]
        assert counts == [n // 2, n // 4, n // 4]


def test_cnn_learns_a_separable_toy_set():
    objects = ('013_apple', '025_mug', '009_gelatin_box', '062_dice')
    x, y, _ = _data(objects, 14, seed=1)
    result = train_default(x, y, Recipe('cnn', epochs=10, batch_size=16, lr=3e-3),
                           holdout=0.25)
    assert result.metrics['n_test'] == 16
    assert result.metrics['accuracy'] >= 0.9, result.metrics
    conf = np.array(result.metrics['confusion'])
    assert conf.sum() == 16 and np.trace(conf) >= 15


def test_paper_protocol_keeps_best_of_five_folds():
    objects = ('013_apple', '009_gelatin_box')
    x, y, _ = _data(objects, 8, seed=2)
    res = train_paper(x, y, Recipe('paper_mlp', epochs=3, batch_size=8, lr=1e-3, augment=False),
                      folds=5)
    m = res.metrics
    assert m['protocol'] == 'paper' and len(m['fold_val_accuracy']) == 5
    assert m['fold_val_accuracy'][m['best_fold']] == max(m['fold_val_accuracy'])
    assert m['n_train'] == 8 and m['n_test'] == 4
    with pytest.raises(ValueError, match='two grasps'):
        train_paper(x[y == y[0]], y[y == y[0]])


@pytest.mark.parametrize('recipe', [AdaptRecipe(), adapt_recipe_for('cnn')],
                         ids=['AdaptRecipe()', 'the CNN\'s'])
def test_adaptation_learns_new_object_without_forgetting(recipe):
    old_objects = ('013_apple', '025_mug', '031_spoon', '062_dice')
    x_old, y_old, _ = _data(old_objects, 14, seed=3)
    base = train_default(x_old, y_old, Recipe('cnn', epochs=4, batch_size=16), holdout=0).model
    # Judged on raw posteriors: calibration on this tiny toy set sharpens them to ~1.
    base.temperature = 1.0
    x_test, y_test, names = _data(old_objects + ('011_banana',), 8, seed=4)
    banana = names == '011_banana'
    before_old = evaluate(base, x_test[~banana], y_test[~banana])['accuracy']
    before_banana = evaluate(base, x_test[banana], y_test[banana])['mean_true_posterior']
    x_new, y_new, _ = _data(('011_banana',), 10, seed=5)
    adapted = adapt(base, x_new, y_new, x_old, y_old, recipe)
    after_old = evaluate(adapted, x_test[~banana], y_test[~banana])['accuracy']
    after_banana = evaluate(adapted, x_test[banana], y_test[banana])
    assert after_banana['mean_true_posterior'] > before_banana + 0.2
    assert after_banana['accuracy'] >= 0.75
    assert after_old >= before_old - 0.07
    # The base model is untouched (adaptation works on a copy).
    assert evaluate(base, x_test[~banana], y_test[~banana])['accuracy'] == before_old


def test_engine_full_adapt_versions_and_failures(tmp_path):
    store = DatasetStore(tmp_path / 'data')
    versions = ModelVersions(tmp_path / 'models')
    engine = RetrainEngine(store, versions, 'cnn', epochs=2, holdout=0.25, adapt_newest=4)
    with pytest.raises(RetrainError, match='no stored examples'):
        engine.full()
    with pytest.raises(RetrainError, match='FULL retrain first'):
        engine.adapt()
    for i, img in enumerate(synthetic.make_set(1, 0, ('013_apple',), SMALL)[0]):
        store.add(img, 'spherical')
    with pytest.raises(RetrainError, match='two grasps'):
        engine.full()
    assert engine.current is None and versions.versions() == []
    synthetic.write_dataset(store, 6, 1, ('013_apple', '009_gelatin_box'))
    out = engine.full()
    assert out.version == 'v0001-full' and versions.versions() == ['v0001-full']
    assert model_from_bytes(out.data)[1].version == 'v0001-full'
    out2 = engine.adapt(3)
    assert out2.version == 'v0002-adapt' and out2.metrics['n_new'] == 3
    assert out2.metrics['base_version'] == 'v0001-full'
    assert versions.latest()[0] == 'v0002-adapt'
    # The figures of the adapted model (one pass over every example) are what evaluate()
    # gives the published model on the old, the new and all examples; the CNN's recipe
    # refits the temperature, and the metrics say so.
    adapted = model_from_bytes(out2.data)[0]
    _, x, y, _ = engine._inputs(store.examples(), preprocessing_of(adapted))
    assert out2.metrics['accuracy'] == pytest.approx(evaluate(adapted, x, y)['accuracy'])
    assert out2.metrics['ece'] == pytest.approx(evaluate(adapted, x, y)['ece'], abs=1e-6)
    assert out2.metrics['new_accuracy'] == pytest.approx(
        evaluate(adapted, x[-3:], y[-3:])['accuracy'])
    assert out2.metrics['old_accuracy_after'] == pytest.approx(
        evaluate(adapted, x[:-3], y[:-3])['accuracy'])
    assert out2.metrics['temperature_source'].startswith('refitted')
    # A failing training keeps the current model.
    engine.epochs = 1
    engine.holdout = 0.99
    current = engine.current
    with pytest.raises(RetrainError):
        engine.full()
    assert engine.current is current and versions.versions() == ['v0001-full', 'v0002-adapt']


@pytest.mark.parametrize('init', ['shapes', 'scratch'])
def test_engine_full_retrain_starts_the_cnn_features_as_init_says(init, tmp_path):
    store = DatasetStore(tmp_path / 'data')
    synthetic.write_dataset(store, 6, 1, ('013_apple', '009_gelatin_box'))
    engine = RetrainEngine(store, ModelVersions(tmp_path / 'models'), 'cnn', epochs=1,
                           init=init)
    out = engine.full()
    assert out.metrics['features_from'] == init and out.metrics['recipe']['init'] == init


def test_engine_refuses_an_unknown_init(tmp_path):
    with pytest.raises(ValueError, match='unknown init'):
        RetrainEngine(DatasetStore(tmp_path / 'd'), ModelVersions(tmp_path / 'm'), init='imagenet')


def _adapt_setup():
    """Return a small six-grasp base CNN, its old examples and ten new banana examples."""
    old_objects = ('013_apple', '031_spoon', '062_dice')
    x_old, y_old, _ = _data(old_objects, 10, seed=6)
    base = train_default(x_old, y_old, Recipe('cnn', epochs=2, batch_size=16), holdout=0).model
    x_new, y_new, _ = _data(('011_banana',), 10, seed=7)
    return base, x_old, y_old, x_new, y_new


def _head(model):
    return torch.cat([p.detach().flatten() for p in model.head.parameters()])


def test_adaptation_uses_augmented_copies_of_the_new_examples(monkeypatch):
    base, x_old, y_old, x_new, y_new = _adapt_setup()
    plain = adapt(base, x_new, y_new, x_old, y_old, AdaptRecipe(steps=30))
    seen = []
    real_views = trainer.augmented_views

    def counted(inputs, copies, seed):
        out = real_views(inputs, copies, seed)
        seen.append(out.shape)
        return out
    monkeypatch.setattr(trainer, 'augmented_views', counted)
    copied = adapt(base, x_new, y_new, x_old, y_old, AdaptRecipe(steps=30, new_copies=3))
    assert seen == [(3 * len(y_new),) + x_new.shape[1:]]
    assert not torch.allclose(_head(copied), _head(plain), atol=1e-4)
    # Copies identical to the examples share their weight: the same head as without copies.
    monkeypatch.setattr(trainer, 'augmented_views',
                        lambda inputs, copies, seed: np.tile(inputs, (copies, 1, 1, 1)))
    same = adapt(base, x_new, y_new, x_old, y_old, AdaptRecipe(steps=30, new_copies=3))
    assert torch.allclose(_head(same), _head(plain), atol=1e-5)


def test_adaptation_can_weigh_the_new_examples_as_a_class_of_their_own():
    base, x_old, y_old, x_new, y_new = _adapt_setup()
    tripod = GRASPS.index('tripod')
    assert set(y_new.tolist()) == {tripod} and (y_old == tripod).sum() == 10  # the spoon

    def p_new(recipe):
        model = adapt(base, x_new, y_new, x_old, y_old, recipe)
        model.temperature = 1.0
        return evaluate(model, x_new, y_new)['mean_true_posterior']
    shared, own = p_new(AdaptRecipe(steps=50)), p_new(AdaptRecipe(steps=50, new_group=True))
    # Sharing tripod's weight with 10 spoon views, the 10 bananas get half a class's weight;
    # as a group of their own a whole one, so they are fitted more closely.
    assert own > shared + 0.01, (own, shared)


@pytest.mark.parametrize('field, value, words', [
    ('new_copies', -1, 'new_copies must be a whole number >= 0'),
    ('new_copies', 2.5, 'new_copies must be a whole number'),
    ('steps', 0, 'steps must be a whole number >= 1'),
    ('lr', float('nan'), 'lr must be a finite number > 0'),
    ('new_weight', 0.0, 'new_weight must be a finite number > 0'),
    ('anchor', -0.1, 'anchor must be a finite number >= 0'),
    ('distill', 1.5, 'distill must be between 0 and 1'),
    ('new_group', 'yes', 'new_group must be True or False'),
    ('recalibrate', 'yes', 'recalibrate must be one of off, augmented'),
    ('recalibrate_max', 0, 'recalibrate_max must be a whole number >= 1'),
    ('refit', 'all', 'refit must be one of head, last_block, last_block_bn'),
    ('block_steps', 0, 'block_steps must be a whole number >= 1'),
    ('block_batch', 2.5, 'block_batch must be a whole number >= 1'),
    ('block_lr', 0.0, 'block_lr must be a finite number > 0'),
    ('logit_adjust', -0.5, 'logit_adjust must be a finite number >= 0'),
    ('logit_adjust', float('inf'), 'logit_adjust must be a finite number >= 0'),
])
def test_adaptation_refuses_a_bad_recipe(field, value, words):
    recipe = AdaptRecipe(**{field: value})
    with pytest.raises(ValueError, match=words):
        recipe.check()
    x = np.zeros((2, 6, 60, 80), np.float32)
    with pytest.raises(ValueError, match=words):  # before any work
        adapt(None, x, [0, 1], x, [0, 1], recipe)


def test_the_cnn_recipe_fits_the_new_object_closer_than_the_anchored_one():
    base, x_old, y_old, x_new, y_new = _adapt_setup()
    x_test, y_test, _ = _data(('011_banana',), 8, seed=8)

    def p_banana(recipe):
        model = adapt(base, x_new, y_new, x_old, y_old, recipe)
        model.temperature = 1.0
        return evaluate(model, x_test, y_test)['mean_true_posterior']
    cnn, anchored = adapt_recipe_for('cnn'), AdaptRecipe()
    assert cnn.anchor < anchored.anchor and cnn.steps > anchored.steps
    assert p_banana(cnn) > p_banana(anchored) + 0.02
    assert adapt_recipe_for('paper_mlp') == AdaptRecipe(new_weight=4.0)  # measured as it was


def test_recalibrating_after_adaptation_brings_confidence_towards_accuracy():
    base, x_old, y_old, x_new, y_new = _adapt_setup()
    t_base = base.temperature  # fitted at training time on augmented views

    def gap(model):  # published confidence against accuracy on new views of the examples
        x = trainer.augmented_views(np.concatenate([x_new, x_old]), 2, seed=11)
        m = evaluate(model, x, np.tile(np.concatenate([y_new, y_old]), 2))
        return abs(m['mean_confidence'] - m['accuracy'])
    cnn = adapt_recipe_for('cnn')
    assert cnn.recalibrate == 'augmented' and AdaptRecipe().recalibrate == 'off'
    refit = adapt(base, x_new, y_new, x_old, y_old, cnn)
    kept = adapt(base, x_new, y_new, x_old, y_old, dataclasses.replace(cnn, recalibrate='off'))
    assert kept.temperature == t_base and refit.temperature != t_base
    assert torch.allclose(_head(kept), _head(refit))  # the same layer, only T refitted
    # The refitted layer's logits grew: the training-time T leaves it overconfident.
    assert gap(refit) < gap(kept) - 0.02, (gap(refit), gap(kept))


@pytest.mark.parametrize('architecture', ['cnn', 'paper_mlp'])
def test_posteriors_from_embeddings_are_the_published_posteriors(architecture):
    from amph_perception.vision.classifier import (embed_views, posteriors_from_embeddings,
                                                   posteriors_of)
    x, y, _ = _data(('013_apple', '031_spoon'), 5, seed=8)
    model = train_default(x, y, Recipe(architecture, epochs=1, batch_size=8), holdout=0).model
    model.temperature = 1.7
    feats = embed_views(model, x)
    views = 2 if architecture == 'cnn' else 1  # the CNN averages each image with its mirror
    assert feats.shape == (len(x), views, model.head.in_features)
    assert np.allclose(posteriors_from_embeddings(model, feats), posteriors_of(model, x),
                       atol=1e-6)
    assert embed_views(model, x[:0]).shape == (0, views, model.head.in_features)
    with pytest.raises(ValueError, match='embeddings must be'):
        posteriors_from_embeddings(model, feats[:, :, :5])


@pytest.mark.parametrize('recipe', [adapt_recipe_for('cnn', 0), AdaptRecipe(steps=40),
                                    AdaptRecipe(steps=40, new_copies=2, max_replay=12)],
                         ids=['the CNN\'s', 'anchored', 'copies and a replay subset'])
def test_adaptation_from_given_features_fits_the_same_layer(recipe):
    from amph_perception.vision.classifier import embed_views
    base, x_old, y_old, x_new, y_new = _adapt_setup()
    plain = adapt(base, x_new, y_new, x_old, y_old, dataclasses.replace(recipe))
    given = adapt(base, x_new, y_new, x_old, y_old, dataclasses.replace(recipe),
                  features=(embed_views(base, x_new)[:, 0], embed_views(base, x_old)[:, 0]))
    assert torch.allclose(_head(plain), _head(given), atol=1e-4)
    assert given.temperature == pytest.approx(plain.temperature, rel=1e-4)
    with pytest.raises(ValueError, match='features for 3 new'):
        adapt(base, x_new, y_new, x_old, y_old, recipe,
              features=(embed_views(base, x_new[:3])[:, 0], embed_views(base, x_old)[:, 0]))


@pytest.mark.parametrize('given', [True, False], ids=['features given', 'features computed'])
def test_adaptation_loads_only_the_old_inputs_it_reads(given):
    from amph_perception.vision.classifier import embed_views
    base, x_old, y_old, x_new, y_new = _adapt_setup()
    recipe = dataclasses.replace(adapt_recipe_for('cnn'), steps=100, max_replay=12,
                                 recalibrate_max=16)
    features = (embed_views(base, x_new)[:, 0], embed_views(base, x_old)[:, 0]) if given else None
    asked = []

    def loader(rows):
        asked.append(rows.tolist())
        return x_old[rows]
    lazy = adapt(base, x_new, y_new, loader, y_old, dataclasses.replace(recipe),
                 features=features)
    full = adapt(base, x_new, y_new, x_old, y_old, dataclasses.replace(recipe),
                 features=features)
    assert torch.equal(_head(lazy), _head(full)) and lazy.temperature == full.temperature
    # Of the 30 old examples: the 12 replayed ones (to embed them, unless their features
    # are given), and the 16 - 10 of those that the recalibration reads, each once.
    recalibration = asked[-1]
    assert len(recalibration) == len(set(recalibration)) == 6
    if given:
        assert len(asked) == 1
    else:
        replayed = asked[0]
        assert len(asked) == 2 and len(set(replayed)) == 12 and set(recalibration) <= set(replayed)
    asked.clear()
    adapt(base, x_new, y_new, loader, y_old, dataclasses.replace(recipe, recalibrate='off'),
          features=features)
    assert asked == ([] if given else [replayed])
    with pytest.raises(ValueError, match='old inputs of 6 examples must have the shape'):
        adapt(base, x_new, y_new, lambda rows: x_old[rows][:, :3], y_old, recipe,
              features=(embed_views(base, x_new)[:, 0], embed_views(base, x_old)[:, 0]))


def test_engine_embeds_each_stored_example_once_per_feature_layers(tmp_path, monkeypatch):
    from amph_perception.vision import retrain
    store = DatasetStore(tmp_path / 'data')
    engine = RetrainEngine(store, ModelVersions(tmp_path / 'models'), 'cnn', epochs=1,
                           holdout=0.25)
    assert engine.prepare() == 0  # no model yet: nothing to prepare
    synthetic.write_dataset(store, 5, 1, ('013_apple', '009_gelatin_box'))
    engine.full()
    embedded = []
    real = retrain.embed_views

    def counting(model, inputs, *args):
        embedded.append(len(inputs))
        return real(model, inputs, *args)
    monkeypatch.setattr(retrain, 'embed_views', counting)
    assert engine.prepare() == 10 and embedded == [10]
    base_key = retrain.features_key(engine.current[0])
    first = engine.adapt(3)
    # The adapted model keeps the feature layers, so nothing is embedded again ...
    assert embedded == [10] and retrain.features_key(engine.current[0]) == base_key
    for img in synthetic.make_set(2, 9, ('011_banana',), SMALL)[0]:
        store.add(img, 'tripod')
    second = engine.adapt(2)
    assert embedded == [10, 2]  # ... but the two new examples
    assert second.metrics['n'] == 12 and second.metrics['base_version'] == first.version
    # A full retrain changes the feature layers: every example is embedded afresh.
    engine.full()
    assert retrain.features_key(engine.current[0]) != base_key
    engine.adapt(2)
    assert embedded == [10, 2, 12]


def _input_bytes_held(obj):
    """Bytes of network inputs (arrays ending in 60 x 80) among `obj`'s attributes."""
    todo, total, seen = list(vars(obj).values()), 0, set()
    while todo:
        item = todo.pop()
        if id(item) in seen:
            continue
        seen.add(id(item))
        if isinstance(item, np.ndarray):
            total += item.nbytes if item.shape[-2:] == (60, 80) else 0
        elif isinstance(item, dict):
            todo.extend(item.keys())
            todo.extend(item.values())
        elif isinstance(item, (list, tuple, set)):
            todo.extend(item)
    return total


def _counting_loads(monkeypatch):
    from amph_perception.vision import dataset
    loads = []
    real = dataset.Example.image

    def counted(example):
        loads.append(example.id)
        return real(example)
    monkeypatch.setattr(dataset.Example, 'image', counted)
    return loads


def _same_weights(a, b):
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_engine_keeps_the_embeddings_of_stored_examples_not_their_inputs(tmp_path, monkeypatch):
    import tracemalloc
    store = DatasetStore(tmp_path / 'data')
    synthetic.write_dataset(store, 5, 1, ('013_apple', '009_gelatin_box', '062_dice'))
    engine = RetrainEngine(store, ModelVersions(tmp_path / 'models'), 'cnn', epochs=1)
    first = engine.full()
    assert engine.prepare() == 15 and _input_bytes_held(engine) == 0
    # A full retrain reloads its inputs from the PNGs: the same model as from the first load.
    again = engine.full()
    assert _same_weights(model_from_bytes(first.data)[0], model_from_bytes(again.data)[0])
    # What preparing keeps: the embeddings (2 views x 344 floats), far less than the inputs.
    other = RetrainEngine(store, ModelVersions(tmp_path / 'other'), 'cnn')
    other.load_current(again.data)
    tracemalloc.start()
    try:
        assert other.prepare() == 15
        retained = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert retained < 15 * 6 * 60 * 80 * 4 / 4, retained
    # Fast adaptation loads what it reads: the new examples (once, to embed them and refit)
    # and, to recalibrate, recalibrate_max of them and the old ones. It keeps the inputs it
    # read for the next call, at most keep_inputs of them.
    loads = _counting_loads(monkeypatch)
    for img in synthetic.make_set(2, 9, ('011_banana',), SMALL)[0]:
        store.add(img, 'tripod')
    one = 6 * 60 * 80 * 4
    engine.adapt_recipe = dataclasses.replace(adapt_recipe_for('cnn'), recalibrate='off')
    engine.adapt(2)
    assert len(loads) == len(set(loads)) == 2 and _input_bytes_held(engine) == 2 * one
    loads.clear()
    engine.adapt_recipe = dataclasses.replace(adapt_recipe_for('cnn'), recalibrate_max=6)
    engine.adapt(2)
    assert len(loads) == 4 and _input_bytes_held(engine) == 6 * one
    loads.clear()
    engine.keep_inputs = 3
    engine.adapt(2)  # the same examples as the last call: none loaded
    assert loads == [] and _input_bytes_held(engine) == 3 * one
    engine.keep_inputs = 0
    engine.adapt(2)
    assert len(loads) == 3 and _input_bytes_held(engine) == 0
    loads.clear()
    assert engine.prepare() == 17 and loads == []


def _adapted_by_trainer(data, store, n_new, recipe):
    """Return what the old engine made: trainer.adapt with every input in memory."""
    from amph_perception.vision.classifier import embed_views, posteriors_from_embeddings
    from amph_perception.vision.dataset import load_examples
    model = model_from_bytes(data)[0]
    images, labels, _, _ = load_examples(store.examples())
    x, y = preprocess_batch(images, preprocessing_of(model)), np.array(labels)
    feats = embed_views(model, x)  # one pass over every example
    ref = adapt(model, x[-n_new:], y[-n_new:], x[:-n_new], y[:-n_new],
                dataclasses.replace(recipe), features=(feats[-n_new:, 0], feats[:-n_new, 0]))
    return ref, posteriors_from_embeddings(ref, feats), y


def _assert_adapted_as(out, ref, post, y, n_new):
    adapted = model_from_bytes(out.data)[0]
    assert torch.allclose(_head(adapted), _head(ref), atol=1e-6)
    assert adapted.temperature == pytest.approx(ref.temperature, rel=1e-6)
    assert out.metrics['temperature'] == pytest.approx(ref.temperature, rel=1e-6)
    assert out.metrics['accuracy'] == trainer.metrics_of(post, y)['accuracy']
    assert out.metrics['ece'] == pytest.approx(trainer.metrics_of(post, y)['ece'], abs=1e-6)
    assert out.metrics['new_accuracy'] == trainer.metrics_of(post[-n_new:],
                                                             y[-n_new:])['accuracy']


@pytest.mark.parametrize('recipe', [adapt_recipe_for('cnn'),
                                    dataclasses.replace(adapt_recipe_for('cnn'), max_replay=7,
                                                        new_copies=2, recalibrate_max=9),
                                    AdaptRecipe(steps=40)],
                         ids=['the CNN\'s', 'replay subset, copies', 'anchored'])
def test_engine_adapts_as_trainer_adapt_does_on_every_input(recipe, tmp_path):
    store = DatasetStore(tmp_path / 'data')
    synthetic.write_dataset(store, 5, 1, ('013_apple', '031_spoon', '062_dice'))
    base = RetrainEngine(store, ModelVersions(tmp_path / 'base'), 'cnn', epochs=1).full().data
    bananas = synthetic.make_set(5, 9, ('011_banana',), SMALL)[0]
    for img in bananas[:3]:
        store.add(img, 'pinch')
    ref, post, y = _adapted_by_trainer(base, store, 3, recipe)
    engines = []
    for prepared in (True, False):
        engine = RetrainEngine(store, ModelVersions(tmp_path / f'm{prepared}'), 'cnn',
                               adapt_recipe=dataclasses.replace(recipe))
        engine.load_current(base)
        if prepared:
            assert engine.prepare() == 18
        out = engine.adapt(3)
        _assert_adapted_as(out, ref, post, y, 3)
        engines.append((engine, out))
    # A second call reads most inputs from those the first kept.
    for img in bananas[3:]:
        store.add(img, 'pinch')
    engine, first = engines[0]
    ref, post, y = _adapted_by_trainer(first.data, store, 4, recipe)
    _assert_adapted_as(engine.adapt(4), ref, post, y, 4)


@pytest.mark.parametrize('epochs', [1, 4, 5, 6])
def test_fit_runs_any_number_of_epochs_on_a_store_under_one_batch(epochs):
    # 5 one-batch epochs made torch's OneCycleLR divide by zero (a warm-up of one step).
    x = np.random.default_rng(0).random((6, 6, 60, 80), dtype=np.float32)
    y = np.array([0, 1, 0, 1, 0, 1])
    recipe = trainer.recipe_for('cnn')
    recipe.epochs = epochs
    model = trainer.build_model('cnn', 6)
    history = trainer.fit(model, x, y, recipe)
    assert len(history) == epochs and all(np.isfinite(history))
