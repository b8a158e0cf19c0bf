"""The trainer's core: full retraining and fast adaptation from a dataset store (no rclpy).

The engine owns the current model; a failed training leaves it untouched and raises
RetrainError with a one-line reason.
"""

from dataclasses import dataclass
import threading
import time

from amph_common import GRASPS
import numpy as np

from amph_perception.vision.classifier import posteriors_of
from amph_perception.vision.dataset import load_examples
from amph_perception.vision.model_io import (ModelInfo, model_from_bytes, model_to_bytes,
                                             preprocessing_of)
from amph_perception.vision.preprocess import (channels_of, check_preprocessing, preprocess,
                                               PREPROCESSING)
from amph_perception.vision.pretrain import INITS
from amph_perception.vision.trainer import (adapt, adapt_recipe_for, evaluate, metrics_of,
                                            recipe_for, train_default, train_paper)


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
        self._busy = threading.Lock()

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
        examples, x, y, skipped = self._inputs(self.store.examples(), preprocessing_of(model))
        if len(y) == 0:
            raise RetrainError('no stored examples to adapt from')
        n_new = min(newest, len(y))
        x_new, y_new, x_old, y_old = x[-n_new:], y[-n_new:], x[:-n_new], y[:-n_new]
        before = evaluate(model, x_old, y_old) if len(y_old) else None
        recipe = self.adapt_recipe or adapt_recipe_for(info.architecture, self.seed)
        adapted = adapt(model, x_new, y_new, x_old, y_old, recipe)
        # One pass of the adapted model over every example gives all three figures (three
        # passes took 60 % of the node's adaptation time).
        post = posteriors_of(adapted, x)
        n_old = len(y) - n_new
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
