"""Grasp classifier: one RGB image in, the grasp and its six posteriors out."""

from dataclasses import dataclass
import time

from amph_common import GRASPS
import numpy as np
import torch

from amph_perception.vision.model_io import (model_from_bytes, preprocessing_note,
                                             preprocessing_of)
from amph_perception.vision.preprocess import preprocess, preprocess_batch


@dataclass
class Prediction:
    """One decision: grasp index and name, posteriors (cylindrical..tripod), timing."""

    index: int
    grasp: str
    posteriors: np.ndarray
    inference_ms: float


class GraspClassifier:
    """Wrap a trained network; immutable once built, so it can be swapped atomically."""

    def __init__(self, model, architecture, version='', calibrated=True):
        """Use `model` (a torch module of `architecture`) in eval mode.

        The posteriors are calibrated by the model's `temperature` (1.0 when it has none);
        `calibrated` says whether the model file carried one. Images are preprocessed the
        way the model was trained (`model.preprocessing`, set when its file is loaded).
        """
        self.model = model.eval()
        self.preprocessing = preprocessing_of(model)
        self.architecture = architecture
        self.version = version
        self.calibrated = bool(calibrated)

    @property
    def temperature(self):
        """Return the calibration temperature applied to the logits."""
        return temperature_of(self.model)

    def describe(self):
        """Return a one-line description for logs: version, architecture, calibration."""
        cal = (f'temperature {self.temperature:.3g}' if self.calibrated else
               'uncalibrated: the file predates calibration, posteriors are raw softmax')
        note = preprocessing_note(self.preprocessing)
        if note:
            cal += f'; WARNING: {note}'
        return f'{self.version} ({self.architecture}, {cal})'

    @classmethod
    def from_bytes(cls, data, version=None):
        """Build from safetensors model bytes (ValueError if invalid)."""
        model, info = model_from_bytes(data)
        return cls(model, info.architecture, version if version is not None else info.version,
                   info.calibrated)

    def predict(self, image):
        """Classify one RGB uint8 image (any accepted size); return a Prediction."""
        start = time.perf_counter()
        x = torch.from_numpy(preprocess(image, self.preprocessing)).unsqueeze(0)
        with torch.inference_mode():
            post = _softmax(self.model, x)[0].numpy().astype(np.float64)
        idx = int(np.argmax(post))
        return Prediction(idx, GRASPS[idx], post, (time.perf_counter() - start) * 1e3)

    def posteriors(self, images, batch_size=256):
        """Classify a sequence of RGB images; return an (N, 6) array of probabilities."""
        return posteriors_of(self.model, preprocess_batch(images, self.preprocessing), batch_size)


def _view_batch(model, x):
    """Return (the published views of a batch stacked as one batch, how many views).

    The views are the image and, if the model averages them (`flip_average`), its mirror.
    """
    if not getattr(model, 'flip_average', False):
        return x, 1
    return torch.cat([x, torch.flip(x, dims=(3,))]), 2


def _split_views(out, count):
    """Split what a view batch gave back into a list of `count` per-view tensors."""
    n = out.shape[0] // count
    return [out[i * n:(i + 1) * n] for i in range(count)]


def _views(model, x):
    """Return the logits of each view of a batch: the image, and its mirror if the model asks."""
    batch, count = _view_batch(model, x)
    return _split_views(model(batch), count)


def temperature_of(model):
    """Return the calibration temperature of a model (1.0 when it has none)."""
    return float(getattr(model, 'temperature', 1.0))


def _softmax(model, x):
    """Calibrated posteriors of a batch: softmax(logits / T), averaged over the views."""
    return _calibrated_mean(model, _views(model, x))


def _calibrated_mean(model, views):
    """Return softmax(logits / T) averaged over the views, from each view's logits."""
    t = temperature_of(model)
    post = torch.softmax(views[0] / t, dim=1)
    for v in views[1:]:
        post = post + torch.softmax(v / t, dim=1)
    return post / len(views) if len(views) > 1 else post


def logits_of(model, inputs, batch_size=256):
    """Return the raw logits of every view: a list of (N, 6) arrays (see `_views`)."""
    model.eval()
    out = []
    with torch.inference_mode():
        for i in range(0, len(inputs), batch_size):
            x = torch.as_tensor(np.asarray(inputs[i:i + batch_size], np.float32))
            out.append([v.numpy().astype(np.float64) for v in _views(model, x)])
    if not out:
        k = 2 if getattr(model, 'flip_average', False) else 1
        return [np.zeros((0, len(GRASPS))) for _ in range(k)]
    return [np.concatenate([o[j] for o in out]) for j in range(len(out[0]))]


def posteriors_of(model, inputs, batch_size=256):
    """Return softmax posteriors (N, 6) of preprocessed inputs (N, 3, 60, 80)."""
    model.eval()
    out = []
    with torch.inference_mode():
        for i in range(0, len(inputs), batch_size):
            x = torch.as_tensor(inputs[i:i + batch_size])
            out.append(_softmax(model, x).numpy())
    if not out:
        return np.zeros((0, len(GRASPS)))
    return np.concatenate(out).astype(np.float64)


def embed_views(model, inputs, batch_size=256):
    """Return what the output layer sees of each published view: (N, views, D) float32.

    The network's features do not change when fast adaptation refits the output layer, so
    these can be computed once and given to `posteriors_from_embeddings` for any model that
    shares them (the same image and mirror views as `posteriors_of`).
    """
    model.eval()
    out = []
    with torch.inference_mode():
        for i in range(0, len(inputs), batch_size):
            batch, count = _view_batch(model, torch.as_tensor(
                np.asarray(inputs[i:i + batch_size], np.float32)))
            out.append(torch.stack(_split_views(model.embed(batch), count), dim=1).numpy())
    if not out:
        count = 2 if getattr(model, 'flip_average', False) else 1
        width = model.head.in_features
        return np.zeros((0, count, width), np.float32)
    return np.concatenate(out)


def posteriors_from_embeddings(model, embeddings):
    """Return the posteriors (N, 6) of `posteriors_of` from `embed_views`' (N, views, D)."""
    e = torch.as_tensor(np.asarray(embeddings, np.float32))
    if e.ndim != 3 or e.shape[2] != model.head.in_features:
        raise ValueError(f'embeddings must be (N, views, {model.head.in_features}), not '
                         f'{tuple(e.shape)}')
    if len(e) == 0:
        return np.zeros((0, len(GRASPS)))
    with torch.inference_mode():
        post = _calibrated_mean(model, [model.head(e[:, v]) for v in range(e.shape[1])])
    return post.numpy().astype(np.float64)
