"""The per-colour lighting jitter of the augmentation (trainer.COLOUR_JITTER)."""

import torch

from amph_perception.vision import trainer


def _augmented_grey(jitter):
    """Return an augmented batch of flat grey 6-channel inputs with COLOUR_JITTER `jitter`."""
    old = trainer.COLOUR_JITTER
    trainer.COLOUR_JITTER = jitter
    try:
        x = torch.full((16, 6, 60, 80), 0.2)
        return trainer.augment_batch(x, torch.Generator().manual_seed(0))
    finally:
        trainer.COLOUR_JITTER = old


def _tint_spread(out):
    """Return the largest difference between the colour channels of any pixel."""
    return float((out[:, :3].amax(dim=1) - out[:, :3].amin(dim=1)).max())


def test_without_colour_jitter_a_grey_image_stays_grey_but_its_brightness_varies():
    out = _augmented_grey(0.0)
    assert _tint_spread(out) < 1e-5
    assert float(out.mean(dim=(1, 2, 3)).std()) > 0.01


def test_the_tint_grows_with_the_jitter():
    assert 0.01 < _tint_spread(_augmented_grey(0.03)) < _tint_spread(_augmented_grey(0.1))
