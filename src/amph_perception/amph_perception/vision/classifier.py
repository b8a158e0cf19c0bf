"""Grasp classifier: one RGB image in, the grasp and its six posteriors out."""

from dataclasses import dataclass
import time

from amph_common import GRASPS
import numpy as np
import torch

from amph_perception.vision.model_io import model_from_bytes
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

    def __init__(self, model, architecture, version=''):
        """Use `model` (a torch module of `architecture`) in eval mode."""
        self.model = model.eval()
        self.architecture = architecture
        self.version = version

    @classmethod
    def from_bytes(cls, data, version=None):
        """Build from safetensors model bytes (ValueError if invalid)."""
        model, info = model_from_bytes(data)
        return cls(model, info.architecture, version if version is not None else info.version)

    def predict(self, image):
        """Classify one RGB uint8 image (any accepted size); return a Prediction."""
        start = time.perf_counter()
        x = torch.from_numpy(preprocess(image)).unsqueeze(0)
        with torch.inference_mode():
            post = _softmax(self.model, x)[0].numpy().astype(np.float64)
        idx = int(np.argmax(post))
        return Prediction(idx, GRASPS[idx], post, (time.perf_counter() - start) * 1e3)

    def posteriors(self, images, batch_size=256):
        """Classify a sequence of RGB images; return an (N, 6) array of probabilities."""
        return posteriors_of(self.model, preprocess_batch(images), batch_size)


def _softmax(model, x):
    """Posteriors of a batch; averaged with the mirrored images if the model asks for it."""
    if not getattr(model, 'flip_average', False):
        return torch.softmax(model(x), dim=1)
    n = x.shape[0]
    post = torch.softmax(model(torch.cat([x, torch.flip(x, dims=(3,))])), dim=1)
    return 0.5 * (post[:n] + post[n:])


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
