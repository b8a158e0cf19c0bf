"""The CNN's features pretrained on procedural shapes, and starting a CNN from them (no rclpy).

ImageNet pretraining's analogue with nothing downloaded and no YCB object seen: GraspCNN
(the same layers and 6-channel input) learns to tell procedural pybullet shapes apart
(amph_sim.dataset.shape_scene_for: cubes, boxes, plates, spheres, ellipsoids, cylinders,
discs, rods, capsules and blobs on rods, small or large, in scene version 2's camera,
surroundings, stands and lighting), with a head of its own for the shape classes. Only the
feature layers (`model.features`: convolutions and batch norms, running statistics
included) are kept, as a safetensors file with its metadata in the header and a JSON
sidecar (bench/pretrain_shapes.py makes both). `Recipe(init='shapes')` starts a CNN's
features from the file (its output layer new); a missing or corrupt file is one warning
line and the CNN starts from scratch.
"""

import hashlib
import json
import os
import warnings

#: How a CNN's features start: 'scratch' (random) or 'shapes' (the shipped backbone).
INITS = ('scratch', 'shapes')
#: The shipped backbone's file name (in the package's data folder).
BACKBONE_FILE = 'shapes_backbone.safetensors'
#: The header key of the backbone's metadata.
META_KEY = 'amph_backbone'
#: The input channels of the shipped backbone (the 6-channel exposure-1-centre input): a
#: CNN on another preprocessing (3 channels) starts from scratch (init_for).
BACKBONE_CHANNELS = 6


class BackboneWarning(UserWarning):
    """The pretrained backbone could not be used; training starts from scratch."""


def default_backbone_path():
    """Return the shipped backbone's path: the source tree's data folder, else share/."""
    here = os.path.dirname(os.path.realpath(__file__))
    source = os.path.normpath(os.path.join(here, '..', '..', 'data', BACKBONE_FILE))
    if os.path.exists(source):
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory('amph_perception'), 'data',
                            BACKBONE_FILE)
    except Exception:  # not installed through colcon: the source tree's (missing) path
        return source


def backbone_tensors(model):
    """Return the feature layers' tensors of a GraspCNN ({'features.<name>': tensor})."""
    return {f'features.{k}': v.detach().clone().contiguous()
            for k, v in model.features.state_dict().items()}


def backbone_bytes(model, meta):
    """Return safetensors bytes of `model`'s feature layers; `meta` goes in the header."""
    from safetensors.torch import save
    meta = dict(meta, in_channels=int(model.in_channels),
                width=int(model.features[0].out_channels))
    return save(backbone_tensors(model), metadata={META_KEY: json.dumps(meta, sort_keys=True)})


def sha256_of(data):
    """Return the hex sha256 of bytes."""
    return hashlib.sha256(data).hexdigest()


def read_backbone(path):
    """Return (tensors, metadata) of a backbone file; ValueError with a one-line reason."""
    from safetensors.torch import load

    from amph_perception.vision.model_io import read_header
    try:
        with open(path, 'rb') as stream:
            data = stream.read()
    except OSError as exc:
        raise ValueError(f'cannot read backbone {path}: {exc.strerror or exc}') from None
    try:
        header = read_header(data)
    except ValueError as exc:
        raise ValueError(f'{path}: {exc}') from None
    try:
        meta = json.loads(header.get('__metadata__', {}).get(META_KEY, ''))
    except (ValueError, AttributeError):
        raise ValueError(f'{path}: not a backbone file (no {META_KEY} metadata)') from None
    try:
        tensors = load(data)
    except Exception as exc:  # safetensors raises its own error types
        raise ValueError(f'{path}: corrupt safetensors data: {exc}') from None
    return tensors, meta


def load_features(model, path=None):
    """Load a backbone file into `model.features` (a GraspCNN); return its metadata.

    ValueError (one line) when the file is missing, corrupt or of another layout (input
    channels, width); the model is then left as it was.
    """
    import torch
    path = default_backbone_path() if path is None else path
    tensors, meta = read_backbone(path)
    own = model.features.state_dict()
    names = {f'features.{k}' for k in own}
    if set(tensors) != names:
        raise ValueError(f'{path}: backbone layers do not match this network '
                         f'({len(tensors)} tensors, the network has {len(names)})')
    for key, value in own.items():
        theirs = tensors[f'features.{key}']
        if theirs.shape != value.shape or theirs.dtype != value.dtype:
            raise ValueError(f'{path}: backbone tensor features.{key} is '
                             f'{tuple(theirs.shape)} {theirs.dtype}, the network has '
                             f'{tuple(value.shape)} {value.dtype}')
        if theirs.is_floating_point() and not torch.isfinite(theirs).all():
            raise ValueError(f'{path}: backbone tensor features.{key} is not finite')
    model.features.load_state_dict({k: tensors[f'features.{k}'] for k in own})
    return meta


def init_for(init, in_channels):
    """Return the init a CNN with `in_channels` inputs gets: 'shapes' only for 6 channels."""
    return 'scratch' if init == 'shapes' and in_channels != BACKBONE_CHANNELS else init


def start_features(model, init, path=None):
    """Start `model`'s features as `init` says; return True if the backbone was loaded.

    'scratch' leaves the model as built. 'shapes' loads the backbone (load_features); if
    that fails, one BackboneWarning line says why and the model trains from scratch.
    """
    if init not in INITS:
        raise ValueError(f'unknown init {init!r} (known: {", ".join(INITS)})')
    if init == 'scratch':
        return False
    if not hasattr(model, 'features'):
        raise ValueError(f"init 'shapes' needs a CNN, not {type(model).__name__}")
    try:
        load_features(model, path)
    except ValueError as exc:
        warnings.warn(f'{exc}; training from scratch', BackboneWarning, stacklevel=2)
        return False
    return True


def pretrain(inputs, labels, num_classes, epochs=8, seed=0, progress=None):
    """Train a GraspCNN to tell the shape classes apart; return (model, loss history).

    `inputs` are preprocessed images (N, C, 60, 80) and `labels` shape-class indices. The
    recipe is the grasp CNN's default (augmentation, label smoothing 0.1, AdamW, one-cycle)
    for `epochs` epochs, every example weighed the same.
    """
    import torch

    from amph_perception.vision.models import GraspCNN
    from amph_perception.vision.trainer import fit, recipe_for
    recipe = recipe_for('cnn')
    recipe.epochs, recipe.seed, recipe.class_weights = int(epochs), int(seed), False
    torch.manual_seed(recipe.seed)
    model = GraspCNN(num_classes=int(num_classes), in_channels=int(inputs.shape[1]))
    history = fit(model, inputs, labels, recipe, progress)
    return model, history
