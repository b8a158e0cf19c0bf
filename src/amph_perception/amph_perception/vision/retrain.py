"""The trainer's core: full retraining, fast adaptation and consolidation (no rclpy).

The engine owns the current model; a failed training leaves it untouched and raises
RetrainError with a one-line reason. Consolidation trains the base model (the last full
retrain or consolidation) further, every layer, on every stored example (trainer.finetune):
the slow step that follows fast adaptation in the background. A full retrain or a fast
adaptation never waits for a consolidation: it runs at once, and a consolidation that began
before it stops at its next epoch and publishes nothing.
"""

from dataclasses import dataclass
import hashlib
import threading
import time

from amph_common import GRASPS
import numpy as np
import torch

from amph_perception.vision.classifier import embed_views, posteriors_from_embeddings
from amph_perception.vision.model_io import (ModelInfo, model_from_bytes, model_to_bytes,
                                             preprocessing_of)
from amph_perception.vision.preprocess import (channels_of, check_preprocessing, HEIGHT,
                                               preprocess, PREPROCESSING, WIDTH)
from amph_perception.vision.pretrain import INITS
from amph_perception.vision.trainer import (adapt, adapt_recipe_for, check_finetune, evaluate,
                                            finetune, metrics_of, recipe_for, train_default,
                                            train_paper)

#: Stored examples loaded and embedded at a time (embed_views' batch): the inputs of one
#: such batch are in memory, never the whole store's.
EMBED_CHUNK = 256
#: Inputs kept from one fast adaptation for the next (at most; 115 kB each): the new examples
#: and those of the recalibration, which the next call mostly reads again (the same draws
#: over nearly the same labels; 218 of 250 in bench_adapt_service's calls).
KEEP_INPUTS = 300
#: Consolidation's epochs and learning-rate scale (trainer.finetune), chosen on validation
#: folds of the training pool and confirmed once on held-out views (README, Vision).
CONSOLIDATE_EPOCHS = 12
CONSOLIDATE_LR_SCALE = 0.3
#: How long a consolidation waits for one before it, which a newer request cancelled, to stop
#: (at its next epoch; its loading of the inputs and its temperature refit are not cut short).
CANCEL_WAIT_S = 60.0


class RetrainError(Exception):
    """Training failed; the current model is kept."""


class Cancelled(RetrainError):
    """A consolidation was cancelled by a newer request; the current model is kept."""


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


def load_inputs(examples, method, check=None):
    """Load and preprocess `examples` by `method`: (the readable ones, their inputs, skipped).

    The inputs are (N, C, 60, 80) float32 (115 kB each for 6 channels), filled one image at
    a time, so no decoded image is kept beside them; `skipped` counts the unreadable ones.
    `check`, if given, is called before each image (it may raise to stop the loading).
    """
    x = np.empty((len(examples), channels_of(method), HEIGHT, WIDTH), np.float32)
    kept, skipped = [], 0
    for ex in examples:
        if check is not None:
            check()
        try:
            image = ex.image()
        except ValueError:
            skipped += 1
            continue
        x[len(kept)] = preprocess(image, method)
        kept.append(ex)
    return kept, x[:len(kept)], skipped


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
                 adapt_newest=20, adapt_recipe=None, seed=0, preprocessing=None, init=None,
                 keep_inputs=KEEP_INPUTS, consolidate_epochs=CONSOLIDATE_EPOCHS,
                 consolidate_lr_scale=CONSOLIDATE_LR_SCALE):
        """Configure; `epochs` 0 keeps the recipe's default.

        A full retrain preprocesses with `preprocessing` (default: the current one); fast
        adaptation keeps the current model's own. `init`: where a full retrain's CNN
        features start ('shapes' or 'scratch', pretrain.INITS; None: the recipe's).
        `keep_inputs`: at most this many inputs of what the last fast adaptation read are
        kept for the next (KEEP_INPUTS). `consolidate_epochs`, `consolidate_lr_scale`:
        consolidation's trainer.finetune (ValueError if it cannot use them).
        """
        recipe_for(architecture)  # validates the name via build_model at training time
        check_finetune(consolidate_epochs, consolidate_lr_scale)
        self.consolidate_epochs = int(consolidate_epochs)
        self.consolidate_lr_scale = float(consolidate_lr_scale)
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
        # What consolidation trains further: the last model loaded, fully retrained or
        # consolidated (fast adaptation changes the current model, not the base).
        self.base = None  # (model, ModelInfo)
        # Example PNG -> its embed_views row (about 2.7 kB for the CNN) for the feature layers
        # of _features_of. The inputs (115 kB each) are loaded by what reads them; only
        # those the last adaptation read are kept (_kept, at most keep_inputs).
        self._features = {}
        self._features_of = None
        self.keep_inputs = int(keep_inputs)
        self._kept = {}  # (PNG, preprocessing) -> input, of what the last adaptation read
        self._busy = threading.Lock()  # held by a full retrain or fast adaptation
        self._consolidation = threading.Lock()  # held by a consolidation
        # Bumped (under _commit) by each full retrain or fast adaptation as it starts: a
        # consolidation that began at another generation is outdated and publishes nothing.
        self._generation = 0
        self._commit = threading.RLock()  # held while a model becomes the current one
        self._data = threading.Lock()  # held while the store is read or _features filled

    def load_current(self, data):
        """Make serialised model bytes the current model (ValueError if invalid)."""
        self.current = self.base = model_from_bytes(data)
        return self.current[1]

    def _inputs(self, examples, method, check=None):
        """Return the inputs of `examples` by `method`: (readable examples, x, y, skipped)."""
        kept, x, skipped = load_inputs(examples, method, check)
        y = np.array([GRASPS.index(e.grasp) for e in kept], np.int64)
        return kept, x, y, skipped

    def _embedded(self, model, examples, fresh=None):
        """Return (the readable `examples`, their embed_views (N, views, D), unreadable count).

        Each example is loaded, preprocessed and embedded once per feature layers (a full
        retrain changes them, features_key tells), EMBED_CHUNK at a time; only its
        embedding is kept, and its input in `fresh` (a dict) if its PNG is a key there.
        """
        key = features_key(model)
        if key != self._features_of:
            self._features, self._features_of = {}, key
        # An older model keeps the preprocessing it was trained with (its file says which).
        method = preprocessing_of(model)
        todo = [e for e in examples if e.png not in self._features]
        batch = np.empty((min(len(todo), EMBED_CHUNK), channels_of(method), HEIGHT, WIDTH),
                         np.float32)
        pending, skipped = [], 0
        for i, ex in enumerate(todo):
            try:
                image = ex.image()
            except ValueError:
                skipped += 1
            else:
                batch[len(pending)] = preprocess(image, method)
                pending.append(ex)
                if fresh is not None and ex.png in fresh:
                    fresh[ex.png] = batch[len(pending) - 1].copy()
            if pending and (len(pending) == EMBED_CHUNK or i == len(todo) - 1):
                for done, row in zip(pending, embed_views(model, batch[:len(pending)])):
                    self._features[done.png] = row
                pending = []
        kept = [e for e in examples if e.png in self._features]
        if not kept:
            return kept, embed_views(model, batch[:0]), skipped
        return kept, np.stack([self._features[e.png] for e in kept]), skipped

    def prepare(self):
        """Embed every stored example for the current model (once); return how many are ready.

        Run it in the background after a model is loaded or trained, so that the next fast
        adaptation does not spend its first seconds on this (a request meanwhile waits for
        it, then uses what it made). It keeps the embeddings, not the inputs (about 2.7 kB
        per example for the CNN, not 115 kB). It also imports what torch's first optimiser
        of a process imports (torch._dynamo, 2.3 s here).
        """
        torch.optim.Adam([torch.zeros(1, requires_grad=True)])
        with self._data:
            if self.current is None:
                return 0
            examples, _feats, _skipped = self._embedded(self.current[0],
                                                        self.store.examples())
        return len(examples)

    def full(self, progress=None):
        """Retrain from scratch on every stored example; return an Outcome."""
        return self._guarded(self._full, progress)

    def adapt(self, newest=0):
        """Adapt the current model from the `newest` examples; return an Outcome."""
        return self._guarded(self._adapt, newest)

    def consolidate(self):
        """Train the base model further on every stored example; return an Outcome.

        Raises Cancelled if a full retrain or fast adaptation started meanwhile (or cancel()
        was called), and RetrainError if a consolidation before it does not end within
        CANCEL_WAIT_S.
        """
        if not self._consolidation.acquire(timeout=CANCEL_WAIT_S):
            raise RetrainError('a consolidation is still running')
        try:
            return self._mapped(self._consolidate, self._generation)
        finally:
            self._consolidation.release()

    def cancel(self):
        """Make a running consolidation stop at its next image or epoch and publish nothing."""
        with self._commit:
            self._generation += 1

    def _guarded(self, fn, arg):
        if not self._busy.acquire(blocking=False):
            raise RetrainError('a training is already running')
        try:
            self.cancel()  # a consolidation that began before this is outdated
            return self._mapped(fn, arg)
        finally:
            self._busy.release()

    @staticmethod
    def _mapped(fn, arg):
        """Return fn(arg); a library's failure becomes a one-line RetrainError."""
        try:
            return fn(arg)
        except RetrainError:
            raise
        except (ValueError, RuntimeError, OSError, MemoryError) as exc:
            raise RetrainError(f'{type(exc).__name__}: {exc}') from None

    def _stored_inputs(self, method, check=None):
        """Return (readable stored examples, their inputs by `method`, labels, unreadable).

        Only the listing holds the data lock (a stored example's files never change), so a
        fast adaptation's embedding does not wait for the loading; `check` as load_inputs.
        """
        with self._data:
            stored = self.store.examples()
        examples, x, y, skipped = self._inputs(stored, method, check)
        if len(y) == 0:
            raise RetrainError('no stored examples to train from')
        return examples, x, y, skipped

    def _full(self, progress):
        start = time.perf_counter()
        _examples, x, y, skipped = self._stored_inputs(self.preprocessing)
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
        return self._finish('full', result.model, metrics, len(y), start, as_base=True)

    def _consolidate(self, generation):
        start = time.perf_counter()
        if self.base is None:
            raise RetrainError('no model to consolidate: run a FULL retrain first')
        model, info = self.base

        def check(when='while it loaded the examples'):
            if self._generation != generation:
                raise Cancelled(f'consolidation cancelled by a newer request {when}')
        _examples, x, y, skipped = self._stored_inputs(preprocessing_of(model), check)
        recipe = recipe_for(info.architecture)
        # A seed of its own for each store size.
        recipe.seed = self.seed + len(y)

        check('before its first epoch')
        result = finetune(model, x, y, recipe, self.consolidate_epochs,
                          self.consolidate_lr_scale,
                          lambda epoch, epochs, loss: check(f'after epoch {epoch} of {epochs}'))
        metrics = dict(evaluate(result.model, x, y), **result.metrics, mode='consolidate',
                       base_version=info.version, skipped=skipped,
                       evaluated_on='stored examples (seen in training, not held out)')
        with self._commit:
            check('after its last epoch')
            return self._finish('consolidate', result.model, metrics, len(y), start,
                                info.architecture, as_base=True)

    def _adapt(self, newest):
        start = time.perf_counter()
        if self.current is None:
            raise RetrainError('no current model to adapt: run a FULL retrain first')
        newest = int(newest) or self.adapt_newest
        model, info = self.current
        # The feature layers stay fixed, so one embedding of each stored example (kept
        # from earlier adaptations of the same features) serves the figures before, the
        # refit and the figures after: three forward passes over every example were two
        # thirds of the call.
        with self._data:
            stored = self.store.examples()
            # The newest examples' inputs, loaded here if they are not embedded yet, serve
            # the refit too.
            fresh = {e.png: None for e in stored[-newest:]} if newest > 0 else {}
            examples, feats, skipped = self._embedded(model, stored, fresh)
        if not examples:
            raise RetrainError('no stored examples to adapt from')
        y = np.array([GRASPS.index(e.grasp) for e in examples], np.int64)
        n_new = min(newest, len(y))
        n_old = len(y) - n_new
        y_new, y_old = y[n_old:], y[:n_old]
        before = (metrics_of(posteriors_from_embeddings(model, feats[:n_old]), y_old)
                  if len(y_old) else None)
        recipe = self.adapt_recipe or adapt_recipe_for(info.architecture, self.seed)
        adapted = self._refit(model, examples, y, feats, n_new, recipe, fresh)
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

    def _refit(self, model, examples, y, feats, n_new, recipe, fresh):
        """Return trainer.adapt's model for the newest `n_new` of `examples`, from `feats`.

        trainer.adapt is given the stored examples' embeddings and a loader of the old
        examples' inputs, so it loads only those it reads: the new examples' and those of
        its recalibration. `fresh`: inputs loaded by this call (PNG -> input or None).
        """
        method = preprocessing_of(model)
        n_old = len(y) - n_new
        read = {}
        x_new = self._reload(examples[n_old:], method, fresh, read)

        def old_inputs(rows):
            return self._reload([examples[int(i)] for i in rows], method, fresh, read)
        adapted = adapt(model, x_new, y[n_old:], old_inputs, y[:n_old], recipe,
                        features=(feats[n_old:, 0], feats[:n_old, 0]))
        # What this call read, the recalibration's old examples first: the next call reads
        # most of them again (the same draws), and this call's new examples less often.
        order = sorted(read, key=lambda k: k[0] in fresh)
        self._kept = {k: read[k].copy() for k in order[:max(self.keep_inputs, 0)]}
        return adapted

    def _reload(self, examples, method, fresh, read):
        """Return the inputs of examples readable when embedded (ValueError if one is not).

        Each comes from `fresh` (loaded by this call), the inputs kept from the last
        adaptation, or its PNG; all are noted in `read`.
        """
        x = np.empty((len(examples), channels_of(method), HEIGHT, WIDTH), np.float32)
        todo = []
        for i, ex in enumerate(examples):
            row = fresh.get(ex.png)
            if row is None:
                row = self._kept.get((ex.png, method))
            if row is None:
                todo.append(i)
            else:
                x[i] = read[ex.png, method] = row
        kept, loaded, _skipped = load_inputs([examples[i] for i in todo], method)
        if len(kept) < len(todo):
            missing = sorted({examples[i].id for i in todo} - {e.id for e in kept})
            raise ValueError(f'stored example {missing[0]} became unreadable')
        for i, row in zip(todo, loaded):
            x[i] = row
            read[examples[i].png, method] = row
        return x

    def _finish(self, kind, model, metrics, n, start, architecture=None, as_base=False):
        """Save `model` as the next version and make it current (and the base if `as_base`)."""
        with self._commit:  # one version number and one current model at a time
            arch = architecture or self.architecture
            version = self.versions.next_version(kind)
            duration = time.perf_counter() - start
            metrics['duration_s'] = duration
            info = ModelInfo(arch, version, tuple(GRASPS), metrics,
                             preprocessing=preprocessing_of(model))
            data = model_to_bytes(model, info)
            self.versions.save(version, data)
            self.current = (model, info)
            if as_base:
                self.base = self.current
            return Outcome(version, arch, data, list(metrics['per_class_accuracy']), n, metrics,
                           duration)
