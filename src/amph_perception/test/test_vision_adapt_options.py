"""Adaptation options: the last block refitted with the output layer, the logit adjustment."""

import dataclasses
import math

from amph_common import GRASPS
import numpy as np
import pytest
import torch

from amph_perception.vision import PAPER_OBJECT_GRASPS, synthetic, trainer
from amph_perception.vision.models import build_model
from amph_perception.vision.trainer import (adapt, AdaptRecipe, evaluate, logit_adjustment,
                                            Recipe, train_default)

torch.set_num_threads(1)


def _data(objects, per_object, seed):
    return synthetic.make_inputs(per_object, seed, objects)[:2]


@pytest.fixture(scope='module')
def setup():
    """Return a small base CNN on apple, spoon and dice (10 each) and ten new bananas."""
    torch.manual_seed(0)
    x_old, y_old = _data(('013_apple', '031_spoon', '062_dice'), 10, seed=6)
    base = train_default(x_old, y_old, Recipe('cnn', epochs=2, batch_size=16), holdout=0).model
    x_new, y_new = _data(('011_banana',), 10, seed=7)
    return base, x_old, y_old, x_new, y_new


def _params(module):
    return {name: p.detach().clone() for name, p in module.state_dict().items()}


@pytest.mark.parametrize('tap_first', [False, True])
@pytest.mark.parametrize('refit', ['last_block', 'last_block_bn'])
def test_the_split_embedding_is_the_networks(refit, tap_first):
    model = build_model('cnn', 6, tap_first=tap_first).eval()
    x = torch.rand(5, 6, 60, 80)
    start = trainer._block_start(model, refit)
    assert isinstance(model.features[start], torch.nn.Conv2d if refit == 'last_block'
                      else torch.nn.BatchNorm2d)
    with torch.no_grad():
        frozen, cached = trainer._frozen_embed(model, x, start)
        both = torch.cat([frozen, trainer._tail_embed(model, cached, start)], dim=1)
        assert torch.allclose(both, model.embed(x), atol=1e-6)


@pytest.mark.parametrize('refit', ['last_block', 'last_block_bn'])
def test_refitting_the_last_block_moves_it_and_nothing_before(setup, refit):
    base, x_old, y_old, x_new, y_new = setup
    before = _params(base)
    recipe = AdaptRecipe(steps=20, refit=refit, block_steps=8, block_lr=1e-2, block_batch=16)
    out = adapt(base, x_new, y_new, x_old, y_old, recipe)
    after = _params(out)
    assert all(torch.equal(before[k], v) for k, v in _params(base).items())  # a copy
    start = trainer._block_start(base, 'last_block')  # the last convolution
    conv, bn = f'features.{start}.weight', f'features.{start + 1}'
    for name, value in after.items():
        index = int(name.split('.')[1]) if name.startswith('features.') else None
        moved = not torch.equal(before[name], value)
        if name.startswith('head.'):
            assert moved, name
        elif index < start or name.endswith(('running_mean', 'running_var',
                                             'num_batches_tracked')):
            assert not moved, name  # the frozen blocks and every batch-norm statistic
        elif name == conv:
            assert moved == (refit == 'last_block'), name
        elif name in (f'{bn}.weight', f'{bn}.bias'):
            assert moved, name
    assert all(p.requires_grad for p in out.parameters())


def test_refitting_the_last_block_fits_the_new_examples_closer(setup):
    base, x_old, y_old, x_new, y_new = setup

    def p_new(recipe):
        model = adapt(base, x_new, y_new, x_old, y_old, recipe)
        model.temperature = 1.0
        return evaluate(model, x_new, y_new)['mean_true_posterior']
    head = AdaptRecipe(steps=20, distill=0.0)
    block = dataclasses.replace(head, refit='last_block', block_steps=30, block_lr=1e-2)
    assert p_new(block) > p_new(head) + 0.01


def test_refitting_the_last_block_needs_inputs_and_a_cnn(setup):
    base, x_old, y_old, x_new, y_new = setup
    recipe = AdaptRecipe(steps=5, refit='last_block', block_steps=2)
    feats = (np.zeros((len(y_new), base.head.in_features), np.float32),
             np.zeros((len(y_old), base.head.in_features), np.float32))
    with pytest.raises(ValueError, match='changes the features'):
        adapt(base, x_new, y_new, x_old, y_old, recipe, features=feats)
    mlp = build_model('paper_mlp', 6).eval()
    with pytest.raises(ValueError, match='needs a CNN'):
        adapt(mlp, x_new, y_new, x_old, y_old, recipe)


def test_the_logit_adjustment_moves_the_bias_by_the_class_shares(setup):
    base, x_old, y_old, x_new, y_new = setup
    tau = 0.7
    tripod, pinch = GRASPS.index('tripod'), GRASPS.index(PAPER_OBJECT_GRASPS['062_dice'])
    apple = GRASPS.index(PAPER_OBJECT_GRASPS['013_apple'])
    # 10 apple, 10 spoon (tripod), 10 dice views and 10 bananas (tripod): shares 1/4, 1/2,
    # 1/4 against 1/3 each in a balanced set; the three other grasps have no example.
    expected = torch.zeros(len(GRASPS))
    expected[tripod] = -tau * math.log(0.5 * 3)
    expected[pinch] = expected[apple] = -tau * math.log(0.25 * 3)
    for copies in (0, 2):  # a new example and its augmented copies count once
        plain = AdaptRecipe(steps=20, new_copies=copies)
        off = adapt(base, x_new, y_new, x_old, y_old, plain)
        on = adapt(base, x_new, y_new, x_old, y_old, dataclasses.replace(plain,
                                                                         logit_adjust=tau))
        assert torch.equal(on.head.weight, off.head.weight)
        assert torch.allclose(on.head.bias - off.head.bias, expected, atol=1e-5)
    # The tripod's grown share lowers its posterior on the old examples of other grasps.
    off.temperature = on.temperature = 1.0
    others = y_old != tripod
    assert (evaluate(on, x_old[others], y_old[others])['mean_true_posterior']
            > evaluate(off, x_old[others], y_old[others])['mean_true_posterior'])


def test_logit_adjustment_of_a_balanced_set_is_zero():
    labels = np.repeat([0, 2, 5], 4)
    assert torch.allclose(logit_adjustment(labels, np.ones(12), 1.0), torch.zeros(6))
    shift = logit_adjustment(np.array([0, 0, 0, 1]), np.ones(4), 2.0)
    assert shift[0] == pytest.approx(-2 * math.log(1.5)) and shift[2] == 0


def test_the_options_are_off_by_default():
    for recipe in (AdaptRecipe(), trainer.adapt_recipe_for('cnn'),
                   trainer.adapt_recipe_for('paper_mlp')):
        assert recipe.refit == 'head' and recipe.logit_adjust == 0.0
