"""A training run's split is read by index, not copied: the same model, less memory."""

import numpy as np
import torch

from amph_perception.vision import trainer
from amph_perception.vision.models import build_model
from amph_perception.vision.trainer import evaluate, fit, Recipe


def _data(n=40, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 1, (n, 6, 60, 80)).astype(np.float32)
    y = np.arange(n) % 6
    x[np.arange(n), y % 6, :4, :4] += 3.0   # a little signal per grasp
    return x, y


def _weights(model):
    return [p.detach().clone() for p in model.state_dict().values()]


def test_fit_on_rows_trains_the_model_of_the_copied_subset():
    x, y = _data()
    rows = np.array([3, 7, 0, 11, 25, 19, 30, 2, 38, 14, 21, 9, 33, 5, 27, 16])
    recipe = Recipe('cnn', epochs=2, batch_size=5, lr=3e-3, augment=True, init='scratch')
    models = []
    for by_rows in (False, True):
        torch.manual_seed(0)
        model = build_model('cnn', 6)
        if by_rows:
            history = fit(model, x, y, recipe, rows=rows)
        else:
            history = fit(model, x[rows], y[rows], recipe)
        models.append((_weights(model), history))
    (w_copy, h_copy), (w_rows, h_rows) = models
    assert h_copy == h_rows
    assert all(torch.equal(a, b) for a, b in zip(w_copy, w_rows))
    # The rows matter: training on all 40 gives another model.
    torch.manual_seed(0)
    other = build_model('cnn', 6)
    fit(other, x, y, recipe)
    assert not all(torch.equal(a, b) for a, b in zip(w_copy, _weights(other)))


def test_rows_read_slices_of_the_array_and_evaluate_the_same():
    x, y = _data(30, seed=1)
    rows = np.array([29, 4, 17, 8, 0, 23, 12])
    held = trainer._Rows(x, rows)
    assert len(held) == len(rows)
    assert np.array_equal(held[2:5], x[rows[2:5]]) and held[2:5].dtype == np.float32
    torch.manual_seed(0)
    model = build_model('cnn', 6).eval()
    by_rows = evaluate(model, held, y[rows])
    copied = evaluate(model, x[rows], y[rows])
    assert by_rows.keys() == copied.keys() and by_rows['n'] == len(rows)
    for key, value in copied.items():   # per-class accuracy is NaN for grasps not held out
        np.testing.assert_array_equal(np.asarray(by_rows[key], float),
                                      np.asarray(value, float), err_msg=key)


def test_held_out_batches_give_the_logits_of_one_big_batch():
    from amph_perception.vision.classifier import logits_of
    x, _ = _data(70, seed=2)
    torch.manual_seed(0)
    model = build_model('cnn', 6).eval()
    small = logits_of(model, x, trainer.EVAL_BATCH)
    large = logits_of(model, x, 256)
    assert all(np.allclose(a, b, atol=1e-6) for a, b in zip(small, large))
    assert trainer.EVAL_BATCH < len(x)   # the batches really are split here
