"""Training, evaluation and fast adaptation of grasp networks (no rclpy).

Two recipes: the paper's protocol for the MLP baseline (50/25/25 stratified split, five
folds, the fold with the best validation accuracy kept) and the default recipe for the CNN
(75/25 stratified split, augmentation of placement and lighting, label smoothing, AdamW,
one-cycle schedule, convolutions on channels-last tensors). After training, each recipe
fits a calibration temperature on examples it did not train on (the held-out split, the best
fold's validation split, or new augmented views when nothing is held out), so the published
confidence matches how often the grasp is right. Fast adaptation refits the output layer
of a copy of the current model on the newest examples mixed with a class-balanced replay of
older ones, so new examples of one object do not make the network forget the others.
A fine-tune (finetune, measured for consolidation in the background, not used by the
trainer node) trains every layer of a copy of the current model further on all examples.
"""

import copy
from dataclasses import asdict, dataclass, field
import math
import numbers
import time

from amph_common import GRASPS
import numpy as np
import torch
from torch import nn

from amph_perception.vision.calibration import (expected_calibration_error, fit_temperature,
                                                posteriors_from_logits)
from amph_perception.vision.classifier import embed_views, logits_of, posteriors_of
from amph_perception.vision.models import build_model
from amph_perception.vision.pretrain import init_for, start_features


@dataclass
class Recipe:
    """How to train a network from scratch."""

    architecture: str = 'cnn'
    epochs: int = 30
    batch_size: int = 32
    lr: float = 3e-3
    weight_decay: float = 1e-4
    augment: bool = True
    label_smoothing: float = 0.0
    seed: int = 0
    #: Weigh each grasp's examples so that every grasp counts the same in the loss (True),
    #: or every example the same (False). With two objects sharing a grasp (spoon and banana,
    #: tripod) balancing grasps halves each spoon view's weight against a dice view's.
    class_weights: bool = True
    #: How a CNN's features start: 'scratch' (random) or 'shapes' (pretrained on procedural
    #: shapes, pretrain.py; a missing or corrupt file warns and starts from scratch; a
    #: 3-channel preprocessing has no backbone and starts from scratch).
    init: str = 'scratch'
    #: The feature layers' learning rate as a fraction of lr (1: one rate for all; below 1
    #: keeps more of a pretrained start, init='shapes'). An option, measured worse: 0.3 from
    #: the shapes backbone got 59 / 30 of 840 wrong at the end / after a full retrain (4
    #: validation folds, seed 0, load 3.5) against 37 / 22 with 1.
    feature_lr: float = 1.0


#: Where adapt() refits the temperature after the output layer (AdaptRecipe.recalibrate).
RECALIBRATE = ('off', 'augmented')
#: What adapt() refits (AdaptRecipe.refit): the output layer alone ('head'); then, for
#: block_steps more steps, the CNN's last convolutional block with it ('last_block': its
#: convolution and batch-norm scale and shift), or only that block's batch-norm scale and
#: shift ('last_block_bn'). Measured: the comment below CNN_ADAPT_RECALIBRATE.
REFIT = ('head', 'last_block', 'last_block_bn')


@dataclass
class AdaptRecipe:
    """How to adapt a trained network to new examples (output layer only).

    The defaults are the paper MLP's recipe and the CNN's before 22 Dec; adapt_recipe_for
    gives each architecture its own.
    """

    steps: int = 200
    lr: float = 0.01
    new_weight: float = 1.0
    anchor: float = 0.05
    max_replay: int = 2000
    distill: float = 0.8
    seed: int = 0
    #: Randomly augmented copies (augment_batch: placement and lighting) of each new example
    #: that the output layer is refitted on beside the example itself, so it sees the new
    #: object's variety rather than a few points. An example and its copies weigh as much as
    #: the example alone did (variety, not weight: new_weight and new_group set the weight).
    new_copies: int = 0
    #: Weigh the new examples (and their copies) as a class of their own (True) instead of
    #: inside their grasp's class weight, which an old object of the same grasp shares
    #: (banana and spoon, tripod).
    new_group: bool = False
    #: After the output layer is refitted, refit the calibration temperature (see
    #: CNN_ADAPT_RECALIBRATE): 'off' keeps the model's (fitted at training time), 'augmented'
    #: fits it on one new placement and lighting (augment_batch) of each adaptation example,
    #: image and mirror as published.
    recalibrate: str = 'off'
    #: At most this many examples for recalibrate 'augmented': every new one, and old ones
    #: spread evenly over the grasps (balanced_replay) for the rest.
    recalibrate_max: int = 250
    #: What is refitted (REFIT): 'head', or after the output layer's `steps` also the CNN's
    #: last convolutional block together with it ('last_block', 'last_block_bn': its
    #: batch-norm scale and shift only) for `block_steps` Adam steps at `block_lr`, each on
    #: every new example and old ones drawn at random up to `block_batch` examples, with the
    #: same targets (distillation towards the previous model on the old examples). The
    #: frozen blocks run once per call; the batch-norm statistics stay. It needs the inputs
    #: of every old example (adapt's features cannot be used: the block changes them).
    refit: str = 'head'
    block_steps: int = 25
    block_lr: float = 1e-3
    block_batch: int = 128
    #: Post-hoc logit adjustment (tau): after the refit the output layer's bias of each grasp
    #: drops by tau * log(p / q), p the grasp's share of the refit's examples (a new example
    #: and its copies count once), q its share in a balanced set of the same grasps (the
    #: six-object set: one object per grasp, as many views each). 0: off.
    logit_adjust: float = 0.0

    def check(self):
        """Raise ValueError naming the first field whose value cannot be used."""
        if int(self.steps) != self.steps or self.steps < 1:
            raise ValueError(f'AdaptRecipe.steps must be a whole number >= 1, not {self.steps!r}')
        if int(self.new_copies) != self.new_copies or self.new_copies < 0:
            raise ValueError(f'AdaptRecipe.new_copies must be a whole number >= 0, not '
                             f'{self.new_copies!r}')
        if int(self.recalibrate_max) != self.recalibrate_max or self.recalibrate_max < 1:
            raise ValueError(f'AdaptRecipe.recalibrate_max must be a whole number >= 1, not '
                             f'{self.recalibrate_max!r}')
        if int(self.max_replay) != self.max_replay or self.max_replay < 0:
            raise ValueError(f'AdaptRecipe.max_replay must be a whole number >= 0, not '
                             f'{self.max_replay!r}')
        for name in ('lr', 'new_weight'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'AdaptRecipe.{name} must be a finite number > 0, not '
                                 f'{value!r}')
        if not (math.isfinite(self.anchor) and self.anchor >= 0):
            raise ValueError(f'AdaptRecipe.anchor must be a finite number >= 0, not '
                             f'{self.anchor!r}')
        if not 0 <= self.distill <= 1:
            raise ValueError(f'AdaptRecipe.distill must be between 0 and 1, not '
                             f'{self.distill!r}')
        if self.recalibrate not in RECALIBRATE:
            raise ValueError(f'AdaptRecipe.recalibrate must be one of {", ".join(RECALIBRATE)}, '
                             f'not {self.recalibrate!r}')
        if not isinstance(self.new_group, bool):
            raise ValueError(f'AdaptRecipe.new_group must be True or False, not '
                             f'{self.new_group!r}')
        if self.refit not in REFIT:
            raise ValueError(f'AdaptRecipe.refit must be one of {", ".join(REFIT)}, '
                             f'not {self.refit!r}')
        for name in ('block_steps', 'block_batch'):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f'AdaptRecipe.{name} must be a whole number >= 1, not '
                                 f'{value!r}')
        if not (math.isfinite(self.block_lr) and self.block_lr > 0):
            raise ValueError(f'AdaptRecipe.block_lr must be a finite number > 0, not '
                             f'{self.block_lr!r}')
        if not (math.isfinite(self.logit_adjust) and self.logit_adjust >= 0):
            raise ValueError(f'AdaptRecipe.logit_adjust must be a finite number >= 0, not '
                             f'{self.logit_adjust!r}')


#: The CNN weighs every example the same (class_weights False). On 4 validation folds of the
#: scene-version-2 training pool (bench_vision --validate 4) a full retrain on all seven
#: objects got 30 of 840 wrong (spoon 11, dice 15) against 46 (spoon 31, dice 12) with the
#: grasps balanced; the six-object model and adaptation are unchanged (six grasps of one
#: object each weigh the same either way; adapt() keeps its own class weights).
#: The CNN's features start from the backbone pretrained on procedural shapes (init
#: 'shapes', pretrain.py; no YCB object in it; Recipe(init='scratch') is the old start). On
#: 4 validation folds of the scene-version-2 pool, wrong of 840 at the end of adaptation /
#: after a full retrain, seeds 0 and 1: 37 / 22 and 44 / 26 against 46 / 30 and 50 / 31
#: from scratch (dice + spoon 22 / 19 and 21 / 20 against 33 / 26 and 34 / 27; the
#: six-object model's 21 and 21 against 35 and 37), load 4-7. A backbone pretrained 12
#: epochs instead of 30 (15 % of its shape classes right against 24 %) gained less (34 / 31,
#: seed 0), and 30 epochs of grasp training from it lost the gain (47 / 32): the recipe
#: keeps 40 epochs, so a full retrain costs what it did. The cost: the new object is learnt
#: slower by adaptation (banana wrong after 20 examples 25 / 24 of 120 against 11 / 16).
#: Held out (100 / 40 views per object, once): at the end dice 87 / 85, spoon 93 / 95 %
#: (from scratch 79 / 75, 85 / 87.5), after a full retrain dice 89 / 90, spoon 88 / 92.5 %
#: (84 / 75, 86 / 90), but banana after 20 examples 87 / 90 % (93 / 92.5).
DEFAULT_RECIPE = Recipe('cnn', epochs=40, batch_size=64, lr=4e-3, weight_decay=1e-4,
                        augment=True, label_smoothing=0.1, class_weights=False,
                        init='shapes')
PAPER_RECIPE = Recipe('paper_mlp', epochs=40, batch_size=32, lr=1e-3, weight_decay=0.0,
                      augment=False)


#: The CNN's output layer is refitted without the pull towards the old one (anchor 0) for
#: 800 steps; replay of every old example with distillation keeps what it knew. On 4
#: validation folds of the scene-version-2 pool (bench_vision --validate 4, shapes backbone),
#: wrong of 840 at the end of adaptation, seeds 0 / 1: 25 / 31 against 38 / 49 with anchor
#: 0.05 and 200 steps (the old recipe, AdaptRecipe()'s defaults); banana after 20 examples
#: 5 / 8 of 120 against 25 / 26 (from-scratch features: 11 / 16); the dice, 9 / 8 wrong
#: before the banana, at worst 12 / 11 against 15 / 16, at the end 10 / 8 against 15 / 16.
#: The anchor had held the layer near the six-object one, which neither learnt the banana
#: nor kept the dice (the banana's tripod took dice views). Measured on the same folds, not
#: adopted (wrong at the end, seed 0 / seed 1): anchor 0 with 200 steps 31 / 30, banana
#: 8 / 12; 400 steps 27 / 29, banana 8 / 10; 1600 steps 24 / 33 (and twice the time); anchor
#: 0.01 34 / 40, banana 12 / 17; 4 or 8 augmented copies of each new example (new_copies,
#: seed 0) 38 and 38, banana 25 (no change; with anchor 0 and 400 steps 27 / 36); the new
#: examples as a class of their own (new_group, seed 0) banana 9 but dice 28 wrong at the end
#: (with anchor 0: 35 / 36, dice 16 / 13); with anchor 0 and 200 steps, distill 0.95 29 / 31
#: and 0.5 30 / 36 against 31 / 30 with 0.8. The paper's MLP keeps the recipe it was
#: benchmarked with (new examples 4x, anchor 0.05, 200 steps), without whose weight it
#: learns the new object far slower; not measured with anchor 0.
CNN_ADAPT_ANCHOR = 0.0
CNN_ADAPT_STEPS = 800
# With the backbone pretrained on 20 000 shape renders (pretrain_shapes.py --images 20000,
# 30 epochs; full retrain 12 / 18 wrong of 840 against 22 / 26 with the shipped one) no
# recipe measured on the 4 validation folds (22 Dec, seeds 0 / 1, load 1-7; out/h/grid.py:
# bench_vision --validate's folds and seeds, each six-object model trained once) learnt the
# banana as fast without forgetting: wrong of 840 at the end / banana wrong after 20 of
# 120, against 24 / 31 and 6 / 8 for the shipped backbone and recipe in the same session:
# this recipe 34 / 21 and 17 / 14; new_weight 2, 3, 4, 8: 32 / 22 and 15 / 11, 32 / 21 and
# 14 / 10, 32 / 21 and 13 / 10, 38 / 25 and 11 / 9; 4 augmented copies 42 / 20 and 13 / 7
# (with new_weight 3: 47 / 28 and 8 / 6); the first call only with new_weight 3 or 4
# 35 / 20 and 14-13 / 10, or 1600 steps 34 / 23 and 16 / 11, or distill 0.5 34 / 21 and
# 17 / 14; 1600 or 400 steps 31 / 21 and 16 / 11, 36 / 21 and 20 / 14; lr 0.03 39 / 19 and
# 16 / 14; distill 0.5 on the old examples of the new grasp only 37 / 28 and 16 / 13; the
# mirrored view of each new example as a second point 34 / 22 and 14 / 11; an L2 pull
# towards zero 1e-4 35 / 23 and 20 / 12; the layer refitted on standardised features 36 /
# 26 and 19 / 10. Whatever made the banana faster took dice views (banana views were taken
# for pinch and lateral). The 20 000 renders for 15 epochs (shape classes 24.4 %): 22 / 37
# and 6 / 10, full retrain 21 / 22. The shipped backbone and this recipe stay.

#: The freely refitted layer's logits grow while the temperature fitted at training time
#: stays, so the CNN refits it after adapting, on augmented views of up to 250 of the
#: adaptation examples (the 20 new, the rest replayed old ones). On the 4 validation folds
#: (out/h37/cal_search.py; ECE of the pooled 840 views, seeds 0 / 1) the published ECE at
#: the end of adaptation 0.009 / 0.014 against 0.018 / 0.019 with the temperature kept (raw
#: 0.049 / 0.042), after 20 banana examples 0.014 / 0.016 against 0.019 / 0.026 (raw 0.086 /
#: 0.079); the temperature rises from 0.32-0.43 to 0.44-0.76; accuracy identical (97.02 /
#: 96.31 % at the end). 500 examples: 0.012 / 0.013 at the end, 0.012 / 0.020 after 20,
#: for twice the cost. Fitted on the adaptation examples' own logits (the features and the
#: layer were trained on them) the temperature falls to its floor 0.05 (published ECE 0.027,
#: seed 0). Thread CPU per adaptation, interleaved: 20 new and 540 old 1.15 s against
#: 1.04 s (500 examples 1.55 s; load 2.3), 20 new and 820 old 1.22 s against 0.97 s (load
#: 3.0). Held out, run once (100 views/object, seed 0): published ECE at the end 0.013
#: against 0.027 kept (raw 0.019), after 20 examples 0.021 either way (T 0.383 refitted to
#: 0.383), the same accuracy at every step.
CNN_ADAPT_RECALIBRATE = 'augmented'
# Two options measured and left off (22 Dec; AdaptRecipe.refit, logit_adjust). On the 4
# validation folds, seeds 0 / 1 (out/h5/explore.py: bench_vision --validate's folds, seeds
# and six-object models, its shipped-recipe figures equal to bench_vision's image for
# image), wrong of 840 at the end / banana wrong after 20 of 120 / the largest drop of an
# old object (its wrong at the worst step minus before, images of 120 summed over the
# folds), against 25 / 31, 5 / 8 and 3 / 3 (dice) for the shipped recipe in bench_vision in
# the same session. Thread CPU of one adaptation (20 new + 820 old, warm, load 0.7): 1.37 s
# shipped. The last block refitted with the output layer after its 800 steps: every
# example each step, 5 steps at 1e-3 26 / 32, 5 / 8, 2 / 2 but 2.33 s; 3 at 2e-3 26 / 33,
# 5 / 8, 5 / 4 (1.91 s); 2 at 3e-3 115 / 228 (Adam's first steps move every weight by the
# rate); 25 steps on batches of 128 (every new example, old ones at random) at 1e-3 25 /
# 32, 5 / 8, 2 / 4 (2.17 s), 3e-3 29 / 36, 4 / 10, 4 / 5, 1e-2 38 / 44, 6 / 9, 9 / 12; 50 on
# batches of 64 at 1e-3 28, 4, 4 (seed 0); its batch-norm scale and shift only, 100 steps at
# 1e-2 27 / 31, 5 / 8, 4 / 3 (1.86 s), 30 at 3e-2 40 / 45. The more the block moved, the
# more dice views the banana's tripod took. The logit adjustment (no cost): tau 0.1 24 / 31,
# 5 / 8, 2 / 3 (bench_vision: the same), 0.15 26 / 31, 5 / 8, 2 / 3, 0.2 29 / 30, 5 / 8,
# 2 / 2, 0.3 29 / 30, 6 / 8, 2 / 2, 0.5 30 / 32, 6 / 8, 4 / 5, 1 43 (seed 0); with the block
# (5 steps) and tau 0.1 26 / 31, 6 / 9, 3 / 3. It moves the tripod-pinch boundary as a
# whole, so dice views come back as spoon views go (tau 0.3, at the end: dice 8 / 5, spoon
# 11 / 14 against 10 / 8 and 6 / 11). Seed 2 (bench_vision): tau 0.1 27, 5, 1 against 26, 5,
# 1: over three seeds 82 wrong at the end either way.


def adapt_recipe_for(architecture, seed=0):
    """Return the adaptation recipe of an architecture (see CNN_ADAPT_ANCHOR)."""
    if architecture == 'paper_mlp':
        return AdaptRecipe(new_weight=4.0, seed=seed)
    return AdaptRecipe(anchor=CNN_ADAPT_ANCHOR, steps=CNN_ADAPT_STEPS,
                       recalibrate=CNN_ADAPT_RECALIBRATE, seed=seed)


def recipe_for(architecture):
    """Return a copy of the standard recipe of an architecture."""
    base = PAPER_RECIPE if architecture == 'paper_mlp' else DEFAULT_RECIPE
    out = copy.copy(base)
    out.architecture = architecture
    return out


@dataclass
class TrainResult:
    """A trained model and its held-out metrics."""

    model: nn.Module
    architecture: str
    metrics: dict = field(default_factory=dict)


def stratified_split(labels, fractions, seed=0):
    """Split indices into len(fractions) parts, each class divided in those proportions."""
    labels = np.asarray(labels)
    rng = np.random.default_rng(seed)
    fractions = np.asarray(fractions, np.float64) / np.sum(fractions)
    parts = [[] for _ in fractions]
    for cls in np.unique(labels):
        idx = rng.permutation(np.flatnonzero(labels == cls))
        bounds = np.round(np.cumsum(fractions) * len(idx)).astype(int)
        start = 0
        for k, end in enumerate(bounds):
            parts[k].extend(idx[start:end].tolist())
            start = end
    return [np.array(sorted(p), dtype=np.int64) for p in parts]


def _affine_grid(theta, shape):
    """Return `affine_grid(theta, shape, align_corners=False)`, computed separably.

    The same sampling grid (within 1e-6) at about a quarter of the cost: the x and y terms
    are worked out once per column and per row and added by broadcasting (64 images at
    80x60: 0.9 ms instead of 3.6 ms of thread CPU).
    """
    _n, _c, h, w = shape
    xs = (torch.arange(w, dtype=theta.dtype) * 2 + 1) / w - 1
    ys = (torch.arange(h, dtype=theta.dtype) * 2 + 1) / h - 1
    cols = xs[None, :, None] * theta[:, None, :, 0]                          # (N, W, 2)
    rows = ys[None, :, None] * theta[:, None, :, 1] + theta[:, None, :, 2]  # (N, H, 2)
    return cols[:, None] + rows[:, :, None]


#: Half-range of the per-colour-channel gain and bias of the lighting augmentation (the
#: balance of the colours; the brightness and contrast jitter are separate). An option for
#: measurement: the dice (cream) and the spoon (neutral grey) differ by a tint of about this
#: size. On 4 validation folds of the scene-version-2 pool, wrong of 840 at the end of
#: adaptation / after a full retrain: 0.1 46 / 30 and 50 / 31 (seeds 0, 1), 0.03 44 / 31
#: and 43 / 33, 0 41 / 34 (seed 0): the end a little better, the full retrain a little
#: worse (dice 16 / 16 against 15 / 15), each within the seeds' spread, so 0.1 stays.
COLOUR_JITTER = 0.1


def augment_batch(x, gen):
    """Random placement and lighting: the views a palm camera sees of one object.

    Each image is shifted (up to 15 % of its size), scaled (+-10 %), rotated (+-0.1 rad) and
    mirrored at random (one affine resampling, edges reflected), then its brightness,
    contrast and the balance of its colour channels are jittered. A 6-channel input (full
    view, then the centre view at twice the resolution) moves as one picture: the centre
    view gets the same rotation, scale and mirror about the middle and twice the shift, and
    the same lighting per colour.
    """
    n = x.shape[0]

    def rand(*shape):
        return torch.rand(*shape, generator=gen)
    scale = 1.0 + 0.1 * (2 * rand(n) - 1)
    angle = 0.1 * (2 * rand(n) - 1)
    mirror = torch.where(rand(n) < 0.5, -1.0, 1.0)
    cos, sin = torch.cos(angle) / scale, torch.sin(angle) / scale
    theta = torch.zeros(n, 2, 3)
    theta[:, 0, 0] = cos * mirror
    theta[:, 0, 1] = -sin
    theta[:, 1, 0] = sin * mirror
    theta[:, 1, 1] = cos
    theta[:, :, 2] = 0.3 * (2 * rand(n, 2) - 1)
    views = 2 if x.shape[1] == 6 else 1
    parts = []
    for v in range(views):
        part = x if views == 1 else x[:, 3 * v:3 * v + 3]
        th = theta
        if v == 1:  # the centre view: one full-view pixel is two of its own
            th = theta.clone()
            th[:, :, 2] *= 2
        grid = _affine_grid(th, part.shape)
        parts.append(nn.functional.grid_sample(part, grid, padding_mode='reflection',
                                               align_corners=False))
    out = parts[0] if views == 1 else torch.cat(parts, dim=1)
    tint = COLOUR_JITTER
    gain = 1.0 + 0.2 * (rand(n, 1, 1, 1) - 0.5) + tint * (2 * rand(n, 3, 1, 1) - 1)
    bias = 0.4 * (rand(n, 1, 1, 1) - 0.5) + tint * (2 * rand(n, 3, 1, 1) - 1)
    if views == 2:
        gain, bias = gain.repeat(1, 2, 1, 1), bias.repeat(1, 2, 1, 1)
    return out * gain + bias


def _as_tensor(x):
    return torch.as_tensor(np.asarray(x, np.float32))


def fit(model, inputs, labels, recipe, progress=None, rows=None):
    """Train `model` in place on preprocessed inputs (N, C, 60, 80); return loss history.

    rows: the indices of the examples to train on (None: all of them), read from `inputs`
    a batch at a time, so a caller's training split costs no copy of its inputs; the
    batches, and so the model, are those of fit(inputs[rows], labels[rows]).
    """
    x = _as_tensor(inputs)
    y = torch.as_tensor(np.asarray(labels, np.int64))
    if rows is None:
        rows = torch.arange(len(y))
    else:
        rows = torch.as_tensor(np.asarray(rows, np.int64))
        y = y[rows]
    if len(y) == 0:
        raise ValueError('no training examples')
    torch.manual_seed(recipe.seed)
    gen = torch.Generator().manual_seed(recipe.seed)
    params, max_lr = model.parameters(), recipe.lr
    if recipe.feature_lr != 1.0 and hasattr(model, 'features'):
        feats = list(model.features.parameters())
        own = {id(p) for p in feats}
        params = [{'params': feats, 'lr': recipe.lr * recipe.feature_lr},
                  {'params': [p for p in model.parameters() if id(p) not in own]}]
        max_lr = [recipe.lr * recipe.feature_lr, recipe.lr]
    opt = torch.optim.AdamW(params, lr=recipe.lr, weight_decay=recipe.weight_decay)
    steps_per_epoch = max(1, math.ceil(len(y) / recipe.batch_size))
    total_steps = recipe.epochs * steps_per_epoch
    # Torch's OneCycleLR divides by zero when its warm-up is exactly one step (5 steps in
    # all at 0.2: 5 epochs of a store under one batch); any other share is fine.
    pct_start = 0.3 if math.isclose(0.2 * total_steps, 1.0) else 0.2
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=max_lr, total_steps=total_steps, pct_start=pct_start)
    # Class weights (recipe.class_weights) balance the loss over the grasps present.
    weights = None
    if recipe.class_weights:
        counts = torch.bincount(y, minlength=len(GRASPS)).float()
        weights = torch.where(counts > 0,
                              counts.sum() / (counts.clamp(min=1) * (counts > 0).sum()),
                              torch.zeros_like(counts))
    loss_fn = nn.CrossEntropyLoss(weight=weights, label_smoothing=recipe.label_smoothing)
    # Convolutions run faster on channels-last tensors on CPU (~15 % here).
    fmt = torch.channels_last if _has_conv(model) else torch.contiguous_format
    model.to(memory_format=fmt)
    history = []
    model.train()
    for epoch in range(recipe.epochs):
        perm = torch.randperm(len(y), generator=gen)
        total = 0.0
        for b in range(steps_per_epoch):
            idx = perm[b * recipe.batch_size:(b + 1) * recipe.batch_size]
            if len(idx) < 2 and len(y) >= 2:
                continue
            xb = x[rows[idx]]
            if recipe.augment:
                xb = augment_batch(xb, gen)
            loss = loss_fn(model(xb.contiguous(memory_format=fmt)), y[idx])
            if not torch.isfinite(loss):
                raise RuntimeError(f'training diverged (loss {float(loss)}) in epoch {epoch + 1}')
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item() * len(idx)
        history.append(total / len(y))
        if progress is not None:
            progress(epoch + 1, recipe.epochs, history[-1])
    model.to(memory_format=torch.contiguous_format)
    model.eval()
    return history


def _has_conv(model):
    return any(isinstance(m, nn.Conv2d) for m in model.modules())


#: Examples that evaluate() and calibrate() run through the network at once (with the mirror
#: view, twice as many images). At 256 the activations of one batch took about 150 MB, more
#: than the training batches; 64 gives the same logits to the bit, for about 40 MB.
EVAL_BATCH = 64


class _Rows:
    """Some rows of an array, read a slice at a time (len() and slices only).

    What posteriors_of and logits_of read a batch from, so the held-out split of a training
    run is predicted without a copy of its inputs.
    """

    def __init__(self, array, rows):
        self.array, self.rows = array, np.asarray(rows, np.int64)

    def __len__(self):
        return len(self.rows)

    def __getitem__(self, part):
        return np.asarray(self.array[self.rows[part]], np.float32)


def _batches(inputs):
    """Return inputs as posteriors_of and logits_of read them (an array, or _Rows)."""
    return inputs if isinstance(inputs, _Rows) else np.asarray(inputs, np.float32)


def evaluate(model, inputs, labels):
    """Return held-out metrics: accuracy, per-class accuracy, confusion matrix, mean p(true)."""
    labels = np.asarray(labels, np.int64)
    if len(labels) == 0:
        return metrics_of(np.zeros((0, len(GRASPS))), labels)
    return metrics_of(posteriors_of(model, _batches(inputs), EVAL_BATCH), labels)


def metrics_of(post, labels):
    """Return evaluate()'s metrics from posteriors (N, 6) already computed for `labels`."""
    labels = np.asarray(labels, np.int64)
    k = len(GRASPS)
    if len(labels) == 0:
        return {'n': 0, 'accuracy': float('nan'), 'per_class_accuracy': [float('nan')] * k,
                'confusion': [[0] * k for _ in range(k)], 'mean_true_posterior': float('nan'),
                'mean_confidence': float('nan'), 'ece': float('nan')}
    post = np.asarray(post)
    pred = post.argmax(axis=1)
    conf = np.zeros((k, k), np.int64)
    for t, p in zip(labels, pred):
        conf[t, p] += 1
    per_class = [float(conf[c, c] / conf[c].sum()) if conf[c].sum() else float('nan')
                 for c in range(k)]
    return {'n': int(len(labels)), 'accuracy': float((pred == labels).mean()),
            'per_class_accuracy': per_class, 'confusion': conf.tolist(),
            'mean_true_posterior': float(post[np.arange(len(labels)), labels].mean()),
            'mean_confidence': float(post.max(axis=1).mean()),
            'ece': expected_calibration_error(post, labels)}


def calibrate(model, inputs, labels, source):
    """Fit the model's temperature on (inputs, labels); set it; return what changed.

    The posteriors the classifier publishes become softmax(logits / T) (averaged over the
    views), with T minimising the negative log-likelihood of these examples. Returns
    {'temperature', 'source', 'n', 'ece_before', 'ece_after'} (ECE on these examples).
    """
    labels = np.asarray(labels, np.int64)
    views = logits_of(model, _batches(inputs), EVAL_BATCH)
    old = float(getattr(model, 'temperature', 1.0))
    t = fit_temperature(views, labels) if len(labels) else old
    model.temperature = t
    return {'temperature': t, 'source': source, 'n': int(len(labels)),
            'ece_before': expected_calibration_error(posteriors_from_logits(views, old), labels),
            'ece_after': expected_calibration_error(posteriors_from_logits(views, t), labels)}


def augmented_views(inputs, copies, seed):
    """Return `copies` augmented versions of each input (new placements and lighting)."""
    gen = torch.Generator().manual_seed(seed)
    x = _as_tensor(inputs)
    with torch.no_grad():
        out = [augment_batch(x[i:i + 256], gen).numpy()
               for _ in range(copies) for i in range(0, len(x), 256)]
    return np.concatenate(out) if out else np.zeros((0,) + tuple(x.shape[1:]), np.float32)


def _check_labels(labels, minimum_per_class=1):
    labels = np.asarray(labels)
    if labels.size == 0:
        raise ValueError('no training examples')
    present = np.unique(labels)
    if len(present) < 2:
        raise ValueError(f'need examples of at least two grasps, have only '
                         f'{", ".join(GRASPS[int(c)] for c in present)}')
    small = [GRASPS[int(c)] for c in present if (labels == c).sum() < minimum_per_class]
    if small:
        raise ValueError(f'fewer than {minimum_per_class} examples of {", ".join(small)}')


def train_default(inputs, labels, recipe=None, holdout=0.25, progress=None):
    """Train with the default recipe on a stratified split; metrics on the held-out part."""
    recipe = recipe or recipe_for('cnn')
    _check_labels(labels, 2 if holdout > 0 else 1)
    inputs = np.asarray(inputs, np.float32)
    labels = np.asarray(labels, np.int64)
    start = time.perf_counter()
    if holdout > 0:
        train_idx, test_idx = stratified_split(labels, [1 - holdout, holdout], recipe.seed)
    else:
        train_idx, test_idx = np.arange(len(labels)), np.zeros(0, np.int64)
    torch.manual_seed(recipe.seed)
    model = build_model(recipe.architecture, inputs.shape[1])
    initialised = start_features(model, init_for(recipe.init, inputs.shape[1]))
    history = fit(model, inputs, labels, recipe, progress, rows=train_idx)
    held = _Rows(inputs, test_idx)  # the held-out split, read a batch at a time
    if len(test_idx):
        cal = calibrate(model, held, labels[test_idx], 'held-out split')
    else:  # nothing held out: new placements and lighting of the training images
        cal = calibrate(model, augmented_views(inputs, 2, recipe.seed + 1),
                        np.tile(labels, 2), 'augmented training views')
    metrics = evaluate(model, held, labels[test_idx])
    metrics['calibration'] = cal
    metrics.update({'protocol': 'default', 'recipe': asdict(recipe),
                    'n_train': int(len(train_idx)), 'n_test': int(len(test_idx)),
                    'features_from': 'shapes' if initialised else 'scratch',
                    'final_loss': history[-1], 'train_s': time.perf_counter() - start})
    return TrainResult(model, recipe.architecture, metrics)


def check_finetune(epochs, lr_scale):
    """Raise ValueError (one line) if finetune() cannot use these epochs or this scale."""
    def number(value):
        return isinstance(value, numbers.Real) and not isinstance(value, bool)
    if not (number(epochs) and math.isfinite(epochs) and int(epochs) == epochs and epochs >= 1):
        raise ValueError(f'fine-tune epochs must be a whole number >= 1, not {epochs!r}')
    if not (number(lr_scale) and math.isfinite(lr_scale) and lr_scale > 0):
        raise ValueError(f'fine-tune learning-rate scale must be a finite number > 0, not '
                         f'{lr_scale!r}')


def finetune(model, inputs, labels, recipe=None, epochs=8, lr_scale=0.3, progress=None):
    """Return a copy of `model` trained further, every layer, on (inputs, labels).

    A consolidation step (measured, not used by the trainer node): a warm start from the
    current model instead of the backbone, so what it decides about the old objects is
    where training starts. The recipe's training (fit: its augmentation, loss, batches and
    one-cycle schedule) runs `epochs` epochs with the learning rate scaled by `lr_scale`
    on every example given (the caller passes old and new ones: replay of all of them),
    then the calibration temperature is refitted on new augmented views of them, as
    train_default does with nothing held out. The copy keeps the model's architecture and
    attributes (preprocessing, mirror view); `recipe.init` is not used.
    """
    recipe = recipe or recipe_for('cnn')
    check_finetune(epochs, lr_scale)
    _check_labels(labels)
    inputs = np.asarray(inputs, np.float32)
    labels = np.asarray(labels, np.int64)
    start = time.perf_counter()
    tuned = copy.copy(recipe)
    tuned.epochs, tuned.lr = int(epochs), recipe.lr * lr_scale
    out = copy.deepcopy(model)
    history = fit(out, inputs, labels, tuned, progress)
    cal = calibrate(out, augmented_views(inputs, 2, recipe.seed + 1), np.tile(labels, 2),
                    'augmented training views')
    metrics = {'protocol': 'finetune', 'recipe': asdict(tuned), 'lr_scale': float(lr_scale),
               'n_train': int(len(labels)), 'calibration': cal, 'final_loss': history[-1],
               'train_s': time.perf_counter() - start}
    return TrainResult(out, recipe.architecture, metrics)


def train_paper(inputs, labels, recipe=None, folds=5, progress=None):
    """Train by the paper's protocol: `folds` stratified 50/25/25 splits, best kept."""
    recipe = recipe or recipe_for('paper_mlp')
    _check_labels(labels, 4)
    inputs = np.asarray(inputs, np.float32)
    labels = np.asarray(labels, np.int64)
    start = time.perf_counter()
    best = None
    fold_scores = []
    for fold in range(folds):
        tr, va, te = stratified_split(labels, [0.5, 0.25, 0.25], recipe.seed + fold)
        fold_recipe = copy.copy(recipe)
        fold_recipe.seed = recipe.seed + fold

        def fold_progress(epoch, epochs, loss, fold=fold):
            if progress is not None:
                progress(fold * epochs + epoch, folds * epochs, loss)
        torch.manual_seed(fold_recipe.seed)
        model = build_model(recipe.architecture, inputs.shape[1])
        start_features(model, init_for(recipe.init, inputs.shape[1]))
        fit(model, inputs, labels, fold_recipe, fold_progress, rows=tr)
        val = evaluate(model, inputs[va], labels[va])['accuracy']
        fold_scores.append(val)
        if best is None or val > best[0]:
            best = (val, fold, model, te, va, len(tr))
    val, fold, model, te, va, n_train = best
    cal = calibrate(model, inputs[va], labels[va], 'validation split of the best fold')
    metrics = evaluate(model, inputs[te], labels[te])
    metrics['calibration'] = cal
    metrics.update({'protocol': 'paper', 'recipe': asdict(recipe), 'folds': folds,
                    'best_fold': fold, 'fold_val_accuracy': fold_scores,
                    'n_train': int(n_train), 'n_test': int(len(te)),
                    'train_s': time.perf_counter() - start})
    return TrainResult(model, recipe.architecture, metrics)


def balanced_replay(labels, count, rng):
    """Pick `count` indices of `labels`, spread as evenly over the classes as possible."""
    labels = np.asarray(labels)
    if count <= 0 or labels.size == 0:
        return np.zeros(0, np.int64)
    classes = np.unique(labels)
    per = int(math.ceil(count / len(classes)))
    picks = []
    for cls in classes:
        idx = np.flatnonzero(labels == cls)
        picks.extend(rng.choice(idx, size=min(per, len(idx)), replace=False).tolist())
    picks = rng.permutation(np.array(picks, np.int64))
    return picks[:count]


def embed_inputs(model, inputs, batch_size=256):
    """Return the features (N, D) that the output layer of `model` sees."""
    model.eval()
    out = []
    with torch.inference_mode():
        for i in range(0, len(inputs), batch_size):
            out.append(model.embed(torch.as_tensor(inputs[i:i + batch_size])))
    return torch.cat(out) if out else torch.zeros(0)


def _block_start(model, refit):
    """Return the index in model.features where the refitted part of refit starts.

    'last_block': the last convolution; 'last_block_bn': the batch norm after it. ValueError
    if the model has no convolutional blocks (the paper's MLP).
    """
    layers = getattr(model, 'features', None)
    convs = ([i for i, m in enumerate(layers) if isinstance(m, nn.Conv2d)]
             if isinstance(layers, nn.Sequential) and hasattr(model, '_taps') else [])
    if not convs:
        raise ValueError(f'AdaptRecipe.refit {refit!r} needs a CNN with convolutional blocks')
    start = convs[-1] + (1 if refit == 'last_block_bn' else 0)
    if refit == 'last_block_bn' and not isinstance(layers[start], nn.BatchNorm2d):
        raise ValueError('AdaptRecipe.refit last_block_bn needs a batch norm after the last '
                         'convolution')
    return start


def _frozen_embed(model, x, start):
    """Return (what the output layer sees from before `start`, the activation at `start`).

    GraspCNN.embed split at model.features[start] (GraspCNN.embed_until); _tail_embed gives
    the rest.
    """
    outs, f = model.embed_until(x, start)
    return torch.cat(outs, dim=1), f


def _tail_embed(model, f, start):
    """Return the output layer's inputs from model.features[start:] run on `f`."""
    return torch.cat(model.embed_from(f, start), dim=1)


def logit_adjustment(labels, mass, tau):
    """Return the change of the output layer's bias (K,) of AdaptRecipe.logit_adjust.

    -tau * log(p / q) for each grasp with examples: p its share of `labels` (each example
    weighing `mass`), q its share in a balanced set of the same grasps; 0 for the others.
    """
    freq = torch.bincount(torch.as_tensor(labels), weights=torch.as_tensor(mass).double(),
                          minlength=len(GRASPS))
    present = freq > 0
    shift = torch.zeros(len(GRASPS), dtype=torch.float64)
    p = freq[present] / freq.sum()
    shift[present] = -tau * torch.log(p * int(present.sum()))
    return shift.float()


def _refit_block(model, start, recipe, frozen, cached, target, n_new, rng):
    """Refit model.features[start:] (AdaptRecipe.refit) with the output layer, in place.

    `frozen`, `cached`: _frozen_embed of the refit's examples (the new ones first, n_new);
    `target`: their weighted soft targets (rows sum to the examples' weights). Each step
    takes every new example and up to block_batch - n_new old ones at random, the old
    ones' weights scaled by how many they stand for. Batch-norm statistics stay (eval).
    """
    block = model.features[start:]
    if recipe.refit == 'last_block_bn':
        params = [p for m in block if isinstance(m, nn.BatchNorm2d) for p in m.parameters()]
    else:
        params = list(block.parameters())
    for p in model.parameters():
        p.requires_grad_(False)
    for p in params + list(model.head.parameters()):
        p.requires_grad_(True)
    model.eval()
    n_old = len(target) - n_new
    take = max(0, min(n_old, int(recipe.block_batch) - n_new))
    opt = torch.optim.Adam(params + list(model.head.parameters()), lr=recipe.block_lr)
    for _ in range(int(recipe.block_steps)):
        if take < n_old:
            rows = torch.as_tensor(np.concatenate([
                np.arange(n_new), n_new + rng.choice(n_old, take, replace=False)]))
            t = target[rows].clone()
            t[n_new:] *= n_old / take
        else:
            rows, t = None, target
        f_in = cached if rows is None else cached[rows]
        fz = frozen if rows is None else frozen[rows]
        logits = model.head(torch.cat([fz, _tail_embed(model, f_in, start)], dim=1))
        loss = -(t * torch.log_softmax(logits, dim=1)).sum()
        if not torch.isfinite(loss):
            raise RuntimeError(f'adaptation diverged (loss {float(loss)})')
        opt.zero_grad()
        loss.backward()
        opt.step()
    for p in model.parameters():
        p.requires_grad_(True)


def adapt(model, new_inputs, new_labels, old_inputs, old_labels, recipe=None, features=None):
    """Return a copy of `model` whose output layer is refitted to new and old examples.

    The feature layers stay fixed, so what the network has learnt about other objects is
    kept; the output layer is refitted on the new examples (weighted by new_weight, with
    new_copies augmented copies of each) together with the old ones (all of them up to
    max_replay, class-balanced beyond), with class weights, distillation towards the
    previous layer's outputs on the old examples and a pull (anchor) towards its weights.
    Cost: one forward pass per example plus a few hundred steps on small feature vectors.
    Options (off by default, AdaptRecipe.refit and logit_adjust): the CNN's last block
    refitted with the output layer afterwards, and the output layer's bias corrected for
    the grasps' shares of the refit's examples.
    features: (new, old), the feature layers' output for new_inputs and old_inputs (as
    embed_inputs gives them, e.g. the first view of classifier.embed_views) to spare that
    pass; None computes them.
    old_inputs: the old examples' inputs, or a callable that loads those of some of them
    (an int64 array of indices into old_labels -> their inputs, in that order), called only
    for the rows adapt reads, never for none: the replayed ones, to embed them, if features
    is None, and those of the recalibration (recalibrate 'augmented').
    """
    recipe = recipe or AdaptRecipe()
    recipe.check()
    start = None if recipe.refit == 'head' else _block_start(model, recipe.refit)
    if start is not None and features is not None:
        raise ValueError(f'AdaptRecipe.refit {recipe.refit!r} changes the features: give the '
                         f'inputs, not features')
    new_inputs = np.asarray(new_inputs, np.float32)
    new_labels = np.asarray(new_labels, np.int64)
    old_labels = np.asarray(old_labels, np.int64)
    if len(new_labels) == 0:
        raise ValueError('no new examples to adapt from')
    shape, n_old = new_inputs.shape[1:], len(old_labels)
    old_array = (None if callable(old_inputs)
                 else np.asarray(old_inputs, np.float32).reshape((-1,) + shape))

    def old_rows(rows):
        """Return the inputs of old examples `rows` (indices into old_labels; None: all)."""
        if old_array is not None:
            return old_array if rows is None else old_array[rows]
        rows = np.arange(n_old) if rows is None else np.asarray(rows, np.int64)
        if len(rows) == 0:
            return np.zeros((0,) + shape, np.float32)
        x = np.asarray(old_inputs(rows), np.float32)
        if x.shape != (len(rows),) + shape:
            raise ValueError(f'old inputs of {len(rows)} examples must have the shape '
                             f'{(len(rows),) + shape}, not {x.shape}')
        return x
    if features is not None:
        new_feats, old_feats = (torch.as_tensor(np.asarray(f, np.float32)) for f in features)
        if len(new_feats) != len(new_labels) or len(old_feats) != len(old_labels):
            raise ValueError(f'features for {len(new_feats)} new and {len(old_feats)} old '
                             f'examples, but {len(new_labels)} and {len(old_labels)} given')
    rng = np.random.default_rng(recipe.seed)
    torch.manual_seed(recipe.seed)
    replayed = None  # the old examples refitted on (indices into old_labels; None: all)
    if len(old_labels) > recipe.max_replay:
        replayed = balanced_replay(old_labels, recipe.max_replay, rng)
        old_labels = old_labels[replayed]
        if features is not None:
            old_feats = old_feats[torch.as_tensor(replayed)]
    out = copy.deepcopy(model).eval()
    copies = int(recipe.new_copies)
    if copies:  # the new examples first, then their augmented copies, then the old ones
        new_inputs = np.concatenate([new_inputs, augmented_views(new_inputs, copies,
                                                                 recipe.seed)])
        new_labels = np.tile(new_labels, copies + 1)
    n_new = len(new_labels)
    if start is not None:  # the frozen blocks run once: their taps and the block's input
        both = np.concatenate([new_inputs, old_rows(replayed)])
        with torch.no_grad():
            parts = [_frozen_embed(out, torch.as_tensor(both[i:i + 256]), start)
                     for i in range(0, len(both), 256)]
            frozen = torch.cat([p[0] for p in parts])
            cached = torch.cat([p[1] for p in parts])
            feats = torch.cat([frozen, _tail_embed(out, cached, start)], dim=1)
    elif features is None:
        feats = embed_inputs(out, np.concatenate([new_inputs, old_rows(replayed)]))
    else:  # only the augmented copies, if any, still go through the feature layers
        copied = [embed_inputs(out, new_inputs[len(new_feats):])] if copies else []
        feats = torch.cat([new_feats] + copied + [old_feats.reshape(-1, new_feats.shape[1])])
    y = torch.as_tensor(np.concatenate([new_labels, old_labels]))
    # Class weights over groups: each grasp's examples, and the new ones as a group of their
    # own if new_group (index len(GRASPS)). A new example and its copies count as one.
    group = y.clone()
    if recipe.new_group:
        group[:n_new] = len(GRASPS)
    mass = torch.ones(len(y))
    mass[:n_new] = 1.0 / (copies + 1)
    counts = torch.bincount(group, weights=mass, minlength=len(GRASPS) + 1).float()
    class_w = torch.where(counts > 0, counts.sum() / counts.clamp(min=1e-9),
                          torch.zeros_like(counts))
    sample_w = class_w[group] * mass
    sample_w[:n_new] *= recipe.new_weight
    sample_w = sample_w / sample_w.sum()
    head = out.head
    anchor = [p.detach().clone() for p in head.parameters()]
    with torch.no_grad():
        soft = torch.softmax(head(feats), dim=1)
        soft[:n_new] = nn.functional.one_hot(torch.as_tensor(new_labels), len(GRASPS)).float()
        # The loss as one weighted sum over (example, grasp): each example's weight times
        # (1 - distill) on its label plus distill on the old head's soft output (one-hot for
        # the new ones), computed once, so a step costs a few small operations.
        target = nn.functional.one_hot(y, len(GRASPS)).float()
        if recipe.distill > 0:
            target = (1 - recipe.distill) * target + recipe.distill * soft
        target = target * sample_w[:, None]
    opt = torch.optim.Adam(head.parameters(), lr=recipe.lr)
    for _ in range(recipe.steps):
        loss = -(target * torch.log_softmax(head(feats), dim=1)).sum()
        if recipe.anchor > 0:
            loss = loss + recipe.anchor * sum(((p - a) ** 2).sum()
                                              for p, a in zip(head.parameters(), anchor))
        if not torch.isfinite(loss):
            raise RuntimeError(f'adaptation diverged (loss {float(loss)})')
        opt.zero_grad()
        loss.backward()
        opt.step()
    if start is not None:
        _refit_block(out, start, recipe, frozen, cached, target, n_new, rng)
    if recipe.logit_adjust > 0:
        with torch.no_grad():
            head.bias += logit_adjustment(y, mass, recipe.logit_adjust)
    out.eval()
    if recipe.recalibrate == 'augmented':
        n = len(new_labels) // (copies + 1)
        pick = balanced_replay(old_labels, max(0, recipe.recalibrate_max - n), rng)
        both = np.concatenate([new_inputs[:n],
                               old_rows(pick if replayed is None else replayed[pick])])
        labels = np.concatenate([new_labels[:n], old_labels[pick]])
        views = augmented_views(both, 1, recipe.seed + 1)
        # The published views (the image and, if the model averages them, its mirror)
        # through the fixed features, then the refitted layer.
        seen = torch.as_tensor(embed_views(out, views))
        with torch.no_grad():
            logits = [head(seen[:, v]).numpy().astype(np.float64)
                      for v in range(seen.shape[1])]
        out.temperature = fit_temperature(logits, labels)
    return out
