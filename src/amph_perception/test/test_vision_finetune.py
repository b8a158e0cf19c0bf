"""trainer.finetune: a warm-started training of every layer on everything so far."""

import copy

import numpy as np
import pytest
import torch

from amph_perception.vision import synthetic, trainer
from amph_perception.vision.trainer import evaluate, finetune, fit, Recipe, train_default

torch.set_num_threads(1)


def _data(objects, per_object, seed):
    return synthetic.make_inputs(per_object, seed, objects)[:2]


@pytest.fixture(scope='module')
def setup():
    """Return a small CNN trained on three objects, its examples and ten new bananas."""
    x_old, y_old = _data(('013_apple', '031_spoon', '062_dice'), 10, seed=6)
    recipe = Recipe('cnn', epochs=2, batch_size=16)
    base = train_default(x_old, y_old, recipe, holdout=0).model
    x_new, y_new = _data(('011_banana',), 10, seed=7)
    return base, recipe, np.concatenate([x_old, x_new]), np.concatenate([y_old, y_new]), \
        x_new, y_new


def _params(module):
    return torch.cat([p.detach().flatten() for p in module.parameters()])


def test_it_trains_the_feature_layers_of_a_copy_with_fit_at_a_scaled_rate(setup):
    base, recipe, x, y, _x_new, _y_new = setup
    before = copy.deepcopy(base.state_dict())
    tuned = finetune(base, x, y, recipe, epochs=2, lr_scale=0.5)
    # The model given is not touched; the copy's feature layers moved.
    assert all(torch.equal(v, base.state_dict()[k]) for k, v in before.items())
    assert not torch.allclose(_params(tuned.model.features), _params(base.features), atol=1e-6)
    # It is fit() from the model's weights: `epochs` epochs at lr * lr_scale.
    expected = copy.deepcopy(base)
    fit(expected, x, y, Recipe('cnn', epochs=2, batch_size=16, lr=recipe.lr * 0.5))
    assert torch.allclose(_params(tuned.model), _params(expected), atol=1e-6)
    assert tuned.metrics['protocol'] == 'finetune'
    assert tuned.metrics['recipe']['epochs'] == 2 and tuned.metrics['n_train'] == len(y)
    # A different scale trains differently (the rate is used, not only checked).
    other = finetune(base, x, y, recipe, epochs=2, lr_scale=0.1)
    assert not torch.allclose(_params(other.model), _params(tuned.model), atol=1e-6)


def test_it_keeps_the_architecture_and_preprocessing_and_refits_the_temperature(setup):
    base, recipe, x, y, _x_new, _y_new = setup
    model = copy.deepcopy(base)
    model.preprocessing = 'exposure-1-centre'
    model.temperature = 123.0  # not a fitted one: finetune must refit it
    tuned = finetune(model, x, y, recipe, epochs=1, lr_scale=0.3).model
    assert type(tuned) is type(model) and tuned is not model
    assert tuned.preprocessing == 'exposure-1-centre'
    assert tuned.flip_average == model.flip_average
    assert [(k, v.shape) for k, v in tuned.state_dict().items()] == \
        [(k, v.shape) for k, v in model.state_dict().items()]
    assert tuned.temperature != 123.0 and 0 < tuned.temperature < 100
    assert not tuned.training


def test_it_learns_the_new_object(setup):
    base, recipe, x, y, _x_new, _y_new = setup
    x_test, y_test = _data(('011_banana',), 8, seed=8)
    tuned = finetune(base, x, y, recipe, epochs=4, lr_scale=0.5).model
    tuned.temperature = base.temperature = 1.0  # raw posteriors: the fit, not the calibration
    before = evaluate(base, x_test, y_test)['mean_true_posterior']
    after = evaluate(tuned, x_test, y_test)['mean_true_posterior']
    assert after > before + 0.1, (before, after)


@pytest.mark.parametrize('epochs, lr_scale, words', [
    (0, 0.3, 'epochs must be a whole number >= 1'),
    (2.5, 0.3, 'epochs must be a whole number >= 1'),
    (True, 0.3, 'epochs must be a whole number >= 1'),
    (float('nan'), 0.3, 'epochs must be a whole number >= 1'),
    ('8', 0.3, 'epochs must be a whole number >= 1'),
    (4, '0.3', 'learning-rate scale must be a finite number > 0'),
    (4, 0.0, 'learning-rate scale must be a finite number > 0'),
    (4, -0.1, 'learning-rate scale must be a finite number > 0'),
    (4, float('nan'), 'learning-rate scale must be a finite number > 0'),
    (4, float('inf'), 'learning-rate scale must be a finite number > 0'),
])
def test_it_refuses_bad_epochs_or_scale_in_one_line_before_any_work(epochs, lr_scale, words):
    with pytest.raises(ValueError, match=words) as err:
        finetune(None, np.zeros((2, 6, 60, 80), np.float32), [0, 1], Recipe('cnn'), epochs,
                 lr_scale)
    assert '\n' not in str(err.value)
    with pytest.raises(ValueError, match=words):
        trainer.check_finetune(epochs, lr_scale)
