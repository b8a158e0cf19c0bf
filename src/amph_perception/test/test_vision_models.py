"""The default CNN's features, mirror averaging and the training augmentation."""

import numpy as np
import torch

from amph_perception.vision.classifier import GraspClassifier, posteriors_of
from amph_perception.vision.models import build_model
from amph_perception.vision.trainer import _affine_grid, augment_batch, fit, Recipe

torch.set_num_threads(1)


def _batch(n, seed):
    return torch.as_tensor(np.random.default_rng(seed).normal(0, 1, (n, 3, 60, 80)),
                           dtype=torch.float32)


def test_cnn_head_sees_colour_statistics_and_three_scales():
    torch.manual_seed(0)
    model = build_model('cnn', 3).eval()
    x = _batch(2, 0)
    with torch.no_grad():
        feats = model.embed(x)
    assert feats.shape == (2, model.head.in_features)
    # The first six features are the input's per-channel mean and spread.
    assert torch.allclose(feats[:, :3], x.mean(dim=(2, 3)), atol=1e-5)
    assert torch.allclose(feats[:, 3:6], x.std(dim=(2, 3)), atol=1e-5)
    # A colour shift moves the colour statistics.
    with torch.no_grad():
        shifted = model.embed(x + torch.tensor([0.5, 0.0, -0.5])[None, :, None, None])
    assert torch.allclose(shifted[:, :3] - feats[:, :3],
                          torch.tensor([[0.5, 0.0, -0.5]] * 2), atol=1e-5)


def test_cnn_taps_are_the_mean_and_maximum_of_blocks_one_to_four():
    torch.manual_seed(3)
    x = _batch(2, 3)
    for tap_first, blocks in ((True, (0, 1, 2, 3)), (False, (1, 2, 3))):
        model = build_model('cnn', 3, tap_first=tap_first).eval()
        with torch.no_grad():
            feats = model.embed(x)
            expected, f, block = [], x, -1
            for layer in model.features:
                f = layer(f)
                if isinstance(layer, torch.nn.ReLU):
                    block += 1
                    if block in blocks:
                        expected += [f.mean(dim=(2, 3)), f.amax(dim=(2, 3))]
        assert feats.shape[1] == 6 + sum(e.shape[1] for e in expected)
        assert torch.allclose(feats[:, 6:], torch.cat(expected, dim=1), atol=1e-6)
    # Block 1 (16 channels) adds its mean and maximum: 32 more inputs to the output layer.
    assert (build_model('cnn', 6, tap_first=True).head.in_features
            == build_model('cnn', 6).head.in_features + 32)


def test_cnn_posteriors_average_the_mirror_and_mlp_does_not():
    torch.manual_seed(1)
    x = _batch(3, 1).numpy()
    mirrored = x[:, :, :, ::-1].copy()
    cnn = build_model('cnn', 3).eval()
    assert np.allclose(posteriors_of(cnn, x), posteriors_of(cnn, mirrored), atol=1e-5)
    with torch.no_grad():
        plain = torch.softmax(cnn(torch.as_tensor(x)), dim=1).numpy()
    assert not np.allclose(plain, posteriors_of(cnn, x), atol=1e-4)
    mlp = build_model('paper_mlp').eval()
    with torch.no_grad():
        expected = torch.softmax(mlp(torch.as_tensor(x)), dim=1).numpy()
    assert np.allclose(posteriors_of(mlp, x), expected, atol=1e-6)
    # The classifier's single-frame path gives the same posteriors as the batch path.
    image = np.random.default_rng(2).integers(0, 256, (60, 80, 3), dtype=np.uint8)
    clf = GraspClassifier(cnn, 'cnn')
    assert np.allclose(clf.predict(image).posteriors, clf.posteriors([image])[0], atol=1e-5)


def test_augmentation_is_seeded_varied_and_keeps_the_picture():
    x = torch.zeros(8, 3, 60, 80)
    x[:, :, 20:40, 30:50] = 1.0
    a = augment_batch(x, torch.Generator().manual_seed(0))
    b = augment_batch(x, torch.Generator().manual_seed(0))
    c = augment_batch(x, torch.Generator().manual_seed(1))
    assert a.shape == x.shape and torch.equal(a, b) and not torch.equal(a, c)
    # Images of one batch are placed differently, and the square (8 % of the picture) is
    # still there in each colour channel (reflected edges may show a part of it twice).
    assert not torch.allclose(a[0], a[1])
    bright = (a > a.mean(dim=(2, 3), keepdim=True)).float().mean(dim=(2, 3))
    assert ((bright > 0.04) & (bright < 0.2)).all()


def test_the_separable_sampling_grid_is_torchs_affine_grid():
    theta = torch.as_tensor(np.random.default_rng(4).normal(0, 1, (5, 2, 3)),
                            dtype=torch.float32)
    for shape in ((5, 3, 60, 80), (5, 3, 7, 4)):
        want = torch.nn.functional.affine_grid(theta, list(shape), align_corners=False)
        got = _affine_grid(theta, shape)
        assert got.shape == want.shape and torch.allclose(got, want, atol=1e-5)
    # Each image of the batch gets its own transform.
    assert not torch.allclose(got[0], got[1])


def test_label_smoothing_bounds_the_confidence_on_the_training_set():
    rng = np.random.default_rng(3)
    x = rng.normal(0, 0.3, (24, 3, 4, 4)).astype(np.float32)
    y = np.arange(24) % 6
    x.reshape(24, -1)[np.arange(24), y] += 5.0  # six separable grasps

    def confidence(smoothing):
        torch.manual_seed(0)
        model = torch.nn.Sequential(torch.nn.Flatten(), torch.nn.Linear(48, 6))
        fit(model, x, y, Recipe('paper_mlp', epochs=60, batch_size=8, lr=3e-2,
                                augment=False, label_smoothing=smoothing))
        with torch.no_grad():
            post = torch.softmax(model(torch.as_tensor(x)), dim=1).numpy()
        return post[np.arange(24), y].mean()
    sharp, smooth = confidence(0.0), confidence(0.3)
    assert sharp > 0.97
    assert smooth < 0.85  # smoothing 0.3 over six grasps: the optimum is 0.75


def test_class_weights_option_weighs_grasps_or_examples():
    # One full batch, learning rate 0: the logged loss is the loss of the initial network.
    from amph_perception.vision.models import build_model
    rng = np.random.default_rng(5)
    x = rng.normal(0, 1, (12, 3, 60, 80)).astype(np.float32)
    y = np.array([0] * 9 + [1] * 3)   # one grasp has three times the examples
    losses = {}
    for balanced in (True, False):
        torch.manual_seed(0)
        model = build_model('paper_mlp', 3)
        with torch.no_grad():
            logits = model(torch.as_tensor(x))
        per = torch.nn.functional.cross_entropy(logits, torch.as_tensor(y), reduction='none')
        w = torch.where(torch.as_tensor(y) == 0, 12 / (9 * 2), 12 / (3 * 2))
        want = float((per * w).sum() / w.sum()) if balanced else float(per.mean())
        history = fit(model, x, y, Recipe('paper_mlp', epochs=1, batch_size=12, lr=0.0,
                                          augment=False, class_weights=balanced))
        losses[balanced] = (history[0], want)
    for got, want in losses.values():
        assert abs(got - want) < 1e-4
    assert abs(losses[True][1] - losses[False][1]) > 1e-3
