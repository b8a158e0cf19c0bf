"""bench/bench_vision.py --steps-by full: each step's model is a full retrain on the store so far.

On the bench's synthetic shapes with one epoch: a step's evaluation is that of train_default on
the six objects plus the new examples shown so far (the same recipe and seed), the last step is
the full retrain at the end, and the validation file records the option and its fold sums.
"""

import json
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                'bench'))

import bench_vision  # noqa: E402


def _data(per_object, seed):
    from amph_common import GRASPS
    from amph_perception.vision import PAPER_OBJECT_GRASPS, synthetic
    from amph_perception.vision.preprocess import preprocess_batch
    images, names = synthetic.make_set(per_object, seed, size=(80, 60))
    objs = np.array(names)
    y = np.array([GRASPS.index(PAPER_OBJECT_GRASPS[o]) for o in objs])
    return preprocess_batch(images), y, objs


def _evaluation(objects):
    return {o: (v['wrong'], round(v['p_desired'], 5)) for o, v in objects.items() if o != '_all'}


def test_each_full_step_is_a_retrain_on_everything_so_far():
    import torch
    from amph_perception.vision.trainer import recipe_for, train_default
    torch.set_num_threads(1)
    x, y, objs = _data(4, seed=3)
    xt, yt, objt = _data(3, seed=4)
    curve = bench_vision.experiment('cnn', x, y, objs, xt, yt, objt, 2, 0, epochs=1,
                                    steps_by='full')
    assert curve['steps_by'] == 'full'
    assert [s['new_examples'] for s in curve['steps']] == [0, 2, 4]
    assert len(curve['adapt_s']) == len(curve['step_cpu_s']) == 2
    old = objs != bench_vision.NEW_OBJECT
    new = np.flatnonzero(~old)
    recipe = recipe_for('cnn')
    recipe.epochs = 1
    for step, k in ((curve['steps'][1], 2), (curve['steps'][2], 4)):
        rows = np.concatenate([np.flatnonzero(old), new[:k]])
        model = train_default(x[rows], y[rows], recipe, holdout=0).model
        assert _evaluation(step['objects']) == _evaluation(
            bench_vision.per_object(model, xt, yt, objt))
    # The last step saw every image: it is the full retrain at the end, not a second one.
    end = curve['full_retrain_at_end']
    assert end['objects'] == curve['steps'][-1]['objects']
    assert end['train_s'] == curve['adapt_s'][-1]
    with pytest.raises(ValueError):
        bench_vision.experiment('cnn', x, y, objs, xt, yt, objt, 2, 0, epochs=1,
                                steps_by='retrain')


def test_validate_records_the_option_and_sums_the_folds(tmp_path):
    out = tmp_path / 'vision.json'
    assert bench_vision.main(['--validate', '2', '--per-object', '4', '--step', '2',
                              '--epochs', '1', '--arch', 'cnn', '--steps-by', 'full',
                              '--tag', 't', '--out', str(out)]) == 0
    result = json.loads((tmp_path / 'vision_validate_t.json').read_text())
    assert result['steps_by'] == 'full'
    run = result['validation']['cnn']
    assert run['steps_by'] == 'full'
    # With full retrains the last step is the full retrain: the same wrong images.
    assert run['end'] == run['full']
    by_step = {int(k): v for k, v in run['by_step'].items()}
    assert sorted(by_step) == [0, 2]
    assert run['summary']['end'] == sum(by_step[2].values()) == sum(run['end'].values())
    assert run['summary']['new_after_first'] == by_step[2][bench_vision.NEW_OBJECT]


def test_the_summary_of_the_fold_sums():
    banana = bench_vision.NEW_OBJECT
    by_step = {0: {banana: 30, 'a': 1, 'b': 2}, 20: {banana: 3, 'a': 4, 'b': 2},
               40: {banana: 1, 'a': 2, 'b': 5}}
    totals = {'full': {banana: 0, 'a': 1, 'b': 1}}
    s = bench_vision.validation_summary(by_step, totals)
    assert (s['end'], s['worst_step'], s['worst_step_at'], s['full']) == (8, 9, 20, 2)
    assert (s['first_step'], s['new_after_first']) == (20, 3)
    assert s['drops'] == {'a': {'images': 3, 'at': 20}, 'b': {'images': 3, 'at': 40}}
    assert s['largest_drop']['images'] == 3


def test_steps_by_rejects_an_unknown_value():
    with pytest.raises(SystemExit):
        bench_vision.main(['--validate', '2', '--steps-by', 'retrain'])


def test_each_finetune_step_trains_the_last_model_further_on_everything_so_far():
    import torch
    from amph_perception.vision.trainer import finetune, recipe_for, train_default
    torch.set_num_threads(1)
    x, y, objs = _data(4, seed=3)
    xt, yt, objt = _data(3, seed=4)
    curve = bench_vision.experiment('cnn', x, y, objs, xt, yt, objt, 2, 0, epochs=1,
                                    steps_by='finetune', finetune_epochs=1,
                                    finetune_lr_scale=0.5)
    assert curve['steps_by'] == 'finetune'
    assert curve['finetune'] == {'epochs': 1, 'lr_scale': 0.5}
    assert [s['new_examples'] for s in curve['steps']] == [0, 2, 4]
    old = objs != bench_vision.NEW_OBJECT
    new = np.flatnonzero(~old)
    recipe = recipe_for('cnn')
    recipe.epochs = 1
    model = train_default(x[old], y[old], recipe, holdout=0).model
    for step, k in ((curve['steps'][1], 2), (curve['steps'][2], 4)):
        rows = np.concatenate([np.flatnonzero(old), new[:k]])
        recipe.seed = k  # the six-object model's seed plus the new examples so far
        model = finetune(model, x[rows], y[rows], recipe, 1, 0.5).model
        assert _evaluation(step['objects']) == _evaluation(
            bench_vision.per_object(model, xt, yt, objt))
    # The full retrain at the end is a retrain, not the last fine-tune.
    recipe.seed = 0
    full = train_default(x, y, recipe, holdout=0).model
    assert _evaluation(curve['full_retrain_at_end']['objects']) == _evaluation(
        bench_vision.per_object(full, xt, yt, objt))
    with pytest.raises(ValueError, match='epochs must be a whole number'):
        bench_vision.experiment('cnn', x, y, objs, xt, yt, objt, 2, 0, epochs=1,
                                steps_by='finetune', finetune_epochs=0)


def test_validate_records_the_finetune_options(tmp_path):
    out = tmp_path / 'vision.json'
    assert bench_vision.main(['--validate', '2', '--per-object', '4', '--step', '2',
                              '--epochs', '1', '--arch', 'cnn', '--steps-by', 'finetune',
                              '--finetune-epochs', '1', '--finetune-lr-scale', '0.2',
                              '--tag', 't', '--out', str(out)]) == 0
    result = json.loads((tmp_path / 'vision_validate_t.json').read_text())
    assert (result['steps_by'], result['finetune_epochs'],
            result['finetune_lr_scale']) == ('finetune', 1, 0.2)
    run = result['validation']['cnn']
    assert run['steps_by'] == 'finetune'
    by_step = {int(k): v for k, v in run['by_step'].items()}
    assert sorted(by_step) == [0, 2]
    assert run['summary']['end'] == sum(by_step[2].values())


@pytest.mark.parametrize('flags, words', [
    (['--finetune-epochs', '0'], 'epochs must be a whole number >= 1'),
    (['--finetune-lr-scale', '-1'], 'scale must be a finite number > 0'),
    (['--finetune-lr-scale', 'nan'], 'scale must be a finite number > 0'),
])
def test_bad_finetune_flags_are_one_line(flags, words):
    with pytest.raises(SystemExit, match=words):
        bench_vision.main(['--validate', '2', '--steps-by', 'finetune'] + flags)
