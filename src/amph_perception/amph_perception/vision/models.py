"""Grasp networks in PyTorch: the paper's MLP (baseline) and the default small CNN."""

import torch
from torch import nn

from amph_perception.vision.preprocess import channels_of, HEIGHT, PREPROCESSING, WIDTH

NUM_CLASSES = 6


class PaperMLP(nn.Module):
    """Esponda & Howard (2018): 80x60 RGB vectorised -> 300 -> 50 -> 6 posteriors.

    It reads the first three input channels only: the 80x60 full view, whatever the
    preprocessing (a centre view, when there is one, follows as channels 3-5).
    """

    def __init__(self, num_classes=NUM_CLASSES, in_channels=3):
        """Build the three fully connected layers (tanh hidden units).

        `in_channels` is accepted for a uniform constructor; only three are read.
        """
        super().__init__()
        self.net = nn.Sequential(
            nn.Flatten(),
            nn.Linear(3 * HEIGHT * WIDTH, 300), nn.Tanh(),
            nn.Linear(300, 50), nn.Tanh(),
            nn.Linear(50, num_classes))

    def forward(self, x):
        """Return logits (N, 6) of a batch (N, C, 60, 80), C >= 3."""
        return self.net(x[:, :3])

    def embed(self, x):
        """Return the last hidden layer (N, 50): what the output layer sees."""
        return self.net[:-1](x[:, :3])

    @property
    def head(self):
        """Return the output layer (50 -> 6)."""
        return self.net[-1]


def _mean_std(x):
    """Return the mean and (unbiased) standard deviation of each channel of a batch.

    Computed from the mean of squares: the same values as `Tensor.std`, which is ~6x slower
    on CPU here (it was 9 % of a training step).
    """
    n = x.shape[2] * x.shape[3]
    mean = x.mean(dim=(2, 3))
    var = (x.square().mean(dim=(2, 3)) - mean.square()).clamp(min=0) * (n / max(n - 1, 1))
    return mean, var.sqrt()


def _block(cin, cout, stride):
    return [nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
            nn.BatchNorm2d(cout), nn.ReLU(inplace=True)]


class GraspCNN(nn.Module):
    """Small CNN: four 3x3 conv blocks (three strided) and one linear layer.

    The output layer sees multi-scale features: the average and the maximum of each channel
    of blocks 2, 3 and 4, and of block 1 too with `tap_first` (an option, TAP_FIRST: at
    30x40 a dice of 13x13 pixels in the centre view still spans several positions), so
    small parts stay visible beside the coarse shape, plus the mean and spread of each
    input colour channel. A file loads in its own layout (model_io finds it from the
    output layer's size).
    Posteriors are averaged over the image and its mirror (`flip_average`). With 6 input
    channels (the full view and the centre view, preprocess.CENTRE_PREPROCESSING) only the
    first convolution and the colour statistics grow.
    """

    #: Inference averages the posteriors of the image and its left-right mirror.
    flip_average = True

    def __init__(self, num_classes=NUM_CLASSES, width=16, in_channels=3, tap_first=False):
        """Build the network; `width` is the channel count of the first block.

        `tap_first`: block 1's average and maximum feed the output layer too (2 * width
        more features).
        """
        super().__init__()
        w = width
        self.in_channels = int(in_channels)
        self.features = nn.Sequential(
            *_block(self.in_channels, w, 2),  # 30x40
            *_block(w, 2 * w, 2),      # 15x20
            *_block(2 * w, 4 * w, 2),  # 8x10
            *_block(4 * w, 4 * w, 1))
        # Outputs (after ReLU) of blocks 2, 3 and 4 (and 1 with tap_first) feed the output.
        relus = [i for i, m in enumerate(self.features) if isinstance(m, nn.ReLU)]
        self.tap_first = bool(tap_first)
        self._taps = frozenset(relus if self.tap_first else relus[1:])
        taps = (1 if self.tap_first else 0) + 2 + 4 + 4
        self.head = nn.Linear(2 * taps * w + 2 * self.in_channels, num_classes)

    def embed(self, x):
        """Return what the output layer sees (N, 20 * width + 2 * in_channels, + 2 * width)."""
        outs, _ = self.embed_until(x, len(self.features))
        return torch.cat(outs, dim=1)

    def embed_until(self, x, start):
        """Run the layers before features[start]; return (their taps, the next input).

        The taps are what the output layer sees of those layers, a list of (N, k) tensors in
        embed's order. embed_until(x, s) then embed_from(f, s) gives embed(x)'s parts, so a
        caller can run the layers before s once and the rest many times (fast adaptation's
        block refit).
        """
        outs = list(_mean_std(x))
        f = x
        for i in range(start):
            f = self.features[i](f)
            outs += self._tap(i, f)
        return outs, f

    def embed_from(self, f, start):
        """Run features[start:] on `f`; return what the output layer sees of them (a list)."""
        outs = []
        for i in range(start, len(self.features)):
            f = self.features[i](f)
            outs += self._tap(i, f)
        return outs

    def _tap(self, i, f):
        """Return the statistics the output layer takes of features[i]'s output, if any."""
        if i not in self._taps:
            return []
        # The maximum by max pooling: the same values as amax, and its backward pass routes
        # each gradient to one position (6x faster than amax's here).
        return [f.mean(dim=(2, 3)), nn.functional.adaptive_max_pool2d(f, 1).flatten(1)]

    def forward(self, x):
        """Return logits (N, 6) of a batch (N, in_channels, 60, 80)."""
        return self.head(self.embed(x))


#: Architecture names as carried by amph_msgs/GraspModel.architecture.
ARCHITECTURES = {'paper_mlp': PaperMLP, 'cnn': GraspCNN}
DEFAULT_ARCHITECTURE = 'cnn'
#: Whether new CNNs feed block 1's average and maximum to the output layer too (GraspCNN
#: tap_first). Measured on 4 validation folds of the training pool, two seeds: wrong images
#: of 840 at the end of adaptation 23 / 32 against 28 / 30 without, after a full retrain
#: 23 / 24 against 23 / 25 (dice 7 / 14 against 11 / 14): noise, for ~4 % more retrain
#: time, so not the default. On the scene-version-2 pool (examples weighed equally): end
#: 34 against 46, full 32 against 30, but with 38 epochs (to pay for it) 39 / 37: no gain
#: that holds; retrain thread CPU in 4 interleaved pairs 32.3 s mean both (+-3 s).
TAP_FIRST = False


def cnn_tap_first(head_inputs, in_channels, width=16):
    """Return whether a CNN whose output layer has `head_inputs` inputs taps block 1.

    Files written before the block-1 tap have 20 * width + 2 * in_channels; None when the
    count fits neither layout.
    """
    for tap_first in (False, True):
        if head_inputs == 2 * ((1 if tap_first else 0) + 10) * width + 2 * in_channels:
            return tap_first
    return None


def build_model(architecture, in_channels=None, tap_first=None):
    """Return a freshly initialised network of the named architecture.

    `in_channels` is the input's channel count (preprocess.channels_of the preprocessing);
    None: that of the current preprocessing. `tap_first` (CNN only): None is TAP_FIRST;
    False builds the layout of older files.
    """
    if in_channels is None:
        in_channels = channels_of(PREPROCESSING)
    if architecture not in ARCHITECTURES:
        raise ValueError(f'unknown architecture {architecture!r} '
                         f'(known: {", ".join(ARCHITECTURES)})')
    if in_channels not in (3, 6):
        raise ValueError(f'unsupported input channel count {in_channels} (3 or 6)')
    if architecture == 'cnn':
        return GraspCNN(in_channels=in_channels,
                        tap_first=TAP_FIRST if tap_first is None else tap_first)
    return ARCHITECTURES[architecture](in_channels=in_channels)
