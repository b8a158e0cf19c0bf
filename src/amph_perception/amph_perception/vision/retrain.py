"""The trainer's core: full retraining and fast adaptation from a dataset store (no rclpy).

The engine owns the current model; a failed training leaves it untouched and raises
RetrainError with a one-line reason.
"""

from dataclasses import dataclass
import hashlib
import threading
import time

from amph_common import GRASPS
import numpy as np

from amph_perception.vision.classifier import embed_views, posteriors_from_embeddings
from amph_perception.vision.dataset import load_examples
from amph_perception.vision.model_io import (ModelInfo, model_from_bytes, model_to_bytes,
                                             preprocessing_of)
from amph_perception.vision.preprocess import (channels_of, check_preprocessing, preprocess,
                                               PREPROCESSING)
from amph_perception.vision.pretrain import INITS
from amph_perception.vision.trainer import (adapt, adapt_recipe_for, metrics_of, recipe_for,
                                            train_default, train_paper)


class RetrainError(Exception):
    """Training failed; the current model is kept."""


@dataclass
class Outcome:
    """A newly trained model."""

    version: str
    architecture: str
    data: bytes
    per_class_accuracy: list
    num_examples: int
    metrics: dict
    duration_s: float


def features_key(model):
    """Return a digest of everything but the output layer of `model`, and its preprocessing.

    Models with the same key see every image the same way up to the output layer: fast
    adaptation's models share their base model's key, so the features of stored examples
    computed for one serve the next.
    """
    head = {id(p) for p in model.head.parameters()}
    digest = hashlib.sha1(str(preprocessing_of(model)).encode())
    digest.update(str(bool(getattr(model, 'flip_average', False))).encode())
    for name, tensor in model.state_dict(keep_vars=True).items():
        if id(tensor) in head:
            continue
        digest.update(name.encode())
        digest.update(tensor.detach().contiguous().numpy().tobytes())
    return digest.hexdigest()


class RetrainEngine:
    """Train from the examples of a DatasetStore; keep versions in a ModelVersions folder."""

    def __init__(self, store, versions, architecture='cnn', epochs=0, holdout=0.25,
                 adapt_newest=20, adapt_recipe=None, seed=0, preprocessing=None, init=None):
        """Configure; `epochs` 0 keeps the recipe's default.

        A full retrain preprocesses with `preprocessing` (default: the current one); fast
        adaptation keeps the current model's own. `init`: where a full retrain's CNN
        features start ('shapes' or 'scratch', pretrain.INITS; None: the recipe's).
        """
        recipe_for(architecture)  # validates the name via build_model at training time
        if init is not None and init not in INITS:
            raise ValueError(f'unknown init {init!r} (known: {", ".join(INITS)})')
        self.init = init
        self.store = store
        self.versions = versions
        self.architecture = architecture
        self.epochs = int(epochs)
        self.holdout = float(holdout)
        self.adapt_newest = int(adapt_newest)
        self.adapt_recipe = adapt_recipe  # None: the standard recipe of the model's architecture
        self.seed = int(seed)
        self.preprocessing = check_preprocessing(preprocessing or PREPROCESSING)
        self.current = None  # (model, ModelInfo)
        self._cache = {}
        self._features = {}  # example PNG -> embed_views row, for the model of _features_of
        self._features_of = None
        self._busy = threading.Lock()  # held by a training
        self._data = threading.Lock()  # held while the caches above are filled

    def load_current(self, data):
        """Make serialised model bytes the current model (ValueError if invalid)."""
        self.current = model_from_bytes(data)
        return self.current[1]

    def _inputs(self, examples, method):
        """Network inputs of `examples`, preprocessed by `method` (the model's own)."""
        todo = [e for e in examples if (e.png, method) not in self._cache]
        images, _labels, _objs, skipped = load_examples(todo)
        bad = {s[0] for s in skipped}
        ok = [e for e in todo if e.id not in bad]
        for ex, img in zip(ok, images):
            self._cache[ex.png, method] = preprocess(img, method)
        kept = [e for e in examples if (e.png, method) in self._cache]
        if kept:
            x = np.stack([self._cache[e.png, method] for e in kept])
        else:
            x = np.zeros((0, channels_of(method), 60, 80), np.float32)
        y = np.array([GRASPS.index(e.grasp) for e in kept], np.int64)
        return kept, x, y, len(skipped)

    def _embeddings(self, model, examples, x):
        """embed_views of the examples' inputs `x` under `model`, computed once per image.

        Only the features of the latest model's layers are kept (a full retrain changes
        them): about 2.7 kB per example for the CNN.
        """
        key = features_key(model)
        if key != self._features_of:
            self._features, self._features_of = {}, key
        todo = [i for i, e in enumerate(examples) if e.png not in self._features]
        if todo:
            for i, row in zip(todo, embed_views(model, x[todo])):
                self._features[examples[i].png] = row
        if not examples:
            return embed_views(model, x[:0])
        return np.stack([self._features[e.png] for e in examples])

    def prepare(self):
        """Load, preprocess and embed every stored example for the current model; return how many.

        Run it in the background after a model is loaded or trained, so that the next fast
        adaptation does not spend its first seconds on this (a request meanwhile waits for
        it, then uses what it made). It also imports what torch's first optimiser of a
        process imports (torch._dynamo, 2.3 s here).
        """
        import torch
        torch.optim.Adam([torch.zeros(1, requires_grad=True)])
        with self._data:
            if self.current is None:
                return 0
            model = self.current[0]
            examples, x, _y, _skipped = self._inputs(self.store.examples(),
                                                     preprocessing_of(model))
            self._embeddings(model, examples, x)
        return len(examples)

    def full(self, progress=None):
        """Retrain from scratch on every stored example; return an Outcome."""
        return self._guarded(self._full, progress)

    def adapt(self, newest=0):
        """Adapt the current model from the `newest` examples; return an Outcome."""
        return self._guarded(self._adapt, newest)

    def _guarded(self, fn, arg):
        if not self._busy.acquire(blocking=False):
            raise RetrainError('a training is already running')
        try:
            return fn(arg)
        except RetrainError:
            raise
        except (ValueError, RuntimeError, OSError, MemoryError) as exc:
            raise RetrainError(f'{type(exc).__name__}: {exc}') from None
        finally:
            self._busy.release()

    def _full(self, progress):
        start = time.perf_counter()
        with self._data:
            examples, x, y, skipped = self._inputs(self.store.examples(), self.preprocessing)
        if len(y) == 0:
            raise RetrainError('no stored examples to train from')
        recipe = recipe_for(self.architecture)
        recipe.seed = self.seed
        if self.epochs > 0:
            recipe.epochs = self.epochs
        if self.init is not None and self.architecture == 'cnn':
            recipe.init = self.init
        if self.architecture == 'paper_mlp':
            result = train_paper(x, y, recipe, progress=progress)
        else:
            result = train_default(x, y, recipe, holdout=self.holdout, progress=progress)
        metrics = dict(result.metrics, skipped=skipped, mode='full')
        result.model.preprocessing = self.preprocessing
        return self._finish('full', result.model, metrics, len(y), start)

    def _adapt(self, newest):
        start = time.perf_counter()
        if self.current is None:
            raise RetrainError('no current model to adapt: run a FULL retrain first')
        newest = int(newest) or self.adapt_newest
        model, info = self.current
        # An older model keeps the preprocessing it was trained with (its file says which).
        with self._data:
            examples, x, y, skipped = self._inputs(self.store.examples(),
                                                   preprocessing_of(model))
            if len(y) == 0:
                raise RetrainError('no stored examples to adapt from')
            # The feature layers stay fixed, so one embedding of each stored example (kept
            # from earlier adaptations of the same features) serves the figures before, the
            # refit and the figures after: three forward passes over every example were two
            # thirds of the call.
            feats = self._embeddings(model, examples, x)
        n_new = min(newest, len(y))
        x_new, y_new, x_old, y_old = x[-n_new:], y[-n_new:], x[:-n_new], y[:-n_new]
        n_old = len(y) - n_new
        before = (metrics_of(posteriors_from_embeddings(model, feats[:n_old]), y_old)
                  if len(y_old) else None)
        recipe = self.adapt_recipe or adapt_recipe_for(info.architecture, self.seed)
        adapted = adapt(model, x_new, y_new, x_old, y_old, recipe,
                        features=(feats[n_old:, 0], feats[:n_old, 0]))
        post = posteriors_from_embeddings(adapted, feats)
        after = metrics_of(post[:n_old], y_old) if len(y_old) else None
        on_new = metrics_of(post[n_old:], y_new)
        overall = metrics_of(post, y)
        if recipe.recalibrate == 'off':
            temperature_source = f'kept from {info.version}'
        else:
            temperature_source = (f'refitted on {recipe.recalibrate} views of the adaptation '
                                  f'examples')
        metrics = dict(overall, mode='adapt', base_version=info.version, n_new=int(n_new),
                       new_accuracy=on_new['accuracy'], skipped=skipped,
                       old_accuracy_before=before['accuracy'] if before else None,
                       old_accuracy_after=after['accuracy'] if after else None,
                       evaluated_on='stored examples (seen in training, not held out)',
                       temperature=float(getattr(adapted, 'temperature', 1.0)),
                       temperature_source=temperature_source)
        return self._finish('adapt', adapted, metrics, len(y), start, info.architecture)

    def _finish(self, kind, model, metrics, n, start, architecture=None):
        arch = architecture or self.architecture
        version = self.versions.next_version(kind)
        duration = time.perf_counter() - start
        metrics['duration_s'] = duration
        info = ModelInfo(arch, version, tuple(GRASPS), metrics,
                         preprocessing=preprocessing_of(model))
        data = model_to_bytes(model, info)
        self.versions.save(version, data)
        self.current = (model, info)
        return Outcome(version, arch, data, list(metrics['per_class_accuracy']), n, metrics,
                       duration)
