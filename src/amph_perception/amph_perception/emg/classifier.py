"""Gesture classifier: windowed time-domain features, LDA, confidence rejection, re-alignment.

A GestureModel keeps its training features so that calibration can refit it with the
wearer's data pooled in, and keeps each gesture's mean log-MAV channel pattern so that a
rotated donning can be re-aligned from one gesture (see align.py). Raw samples of the
current donning pass through the channel-mixing matrix `mixing` before features.
"""

import io
import json

import numpy as np
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

from amph_perception.emg import align
from amph_perception.emg import features as F

#: Hudgins' set with the amplitude on a log scale: measured best on the Myo recordings
#: (LDA is then insensitive to contraction strength and to a re-aligned channel's gain).
DEFAULT_FEATURES = ('LMAV', 'ZC', 'SSC', 'WL')


class GestureModel:
    """LDA over windowed sEMG features; windows of `window` samples every `increment`."""

    def __init__(self, window=40, increment=10, features=DEFAULT_FEATURES, thresholds=None,
                 reject_threshold=0.0, channels=8, sample_rate_hz=200.0):
        """Configure windowing (samples), feature names, rejection threshold (0..1)."""
        if int(window) < 3 or int(increment) < 1:
            raise ValueError('window must be >= 3 samples and increment >= 1')
        for name in features:
            if name not in F.FEATURES:
                raise ValueError(f'unknown feature {name!r}; known: {", ".join(F.FEATURES)}')
        if not 0.0 <= float(reject_threshold) < 1.0:
            raise ValueError('reject_threshold must be in [0, 1)')
        self.window = int(window)
        self.increment = int(increment)
        self.features = tuple(features)
        self.thresholds = dict(thresholds or {})
        self.reject_threshold = float(reject_threshold)
        self.channels = int(channels)
        self.sample_rate_hz = float(sample_rate_hz)
        self.mixing = np.eye(self.channels)
        self.alignment = {'shift': 0.0, 'flip': False}
        self.classes = ()
        self.patterns = {}
        self._x = None
        self._y = None
        self._pattern_sums = {}
        self._lda = None
        self._coef = self._intercept = None

    # ------------------------------------------------------------------ training
    @property
    def fitted(self):
        """Tell whether the model can classify."""
        return self._lda is not None

    def window_features(self, data, mixed=True):
        """Features of every window of a (samples, channels) recording."""
        data = np.asarray(data, dtype=float)
        if data.ndim != 2 or data.shape[1] != self.channels:
            raise ValueError(f'expected (samples, {self.channels}) data, got {data.shape}')
        if mixed:
            data = data @ self.mixing
        return F.extract(F.windows(data, self.window, self.increment), self.features,
                         self.thresholds)

    def fit(self, recordings):
        """Fit from {gesture: [recording, ...]} (recordings in the model's channel frame)."""
        xs, ys = [], []
        sums = {}
        for gesture, recs in recordings.items():
            for rec in _as_list(recs):
                feats = self.window_features(rec, mixed=False)
                xs.append(feats)
                ys.extend([gesture] * len(feats))
                pat = align.log_pattern(rec)
                total, count = sums.get(gesture, (0.0, 0))
                sums[gesture] = (total + pat, count + 1)
        self._set_data(np.vstack(xs) if xs else np.zeros((0, 0)), np.array(ys), sums)
        return self

    def _set_data(self, x, y, sums):
        classes = sorted(set(y.tolist()))
        if len(classes) < 2:
            raise ValueError('need windows of at least two gestures to fit')
        lda = LinearDiscriminantAnalysis()
        lda.fit(x, y)
        self._x, self._y, self._pattern_sums, self._lda = x, y, sums, lda
        # multi-class LDA posteriors are the softmax of the linear decision function:
        # computing it with numpy is ~10x faster per window than predict_proba
        self._coef = lda.coef_.T.copy() if len(classes) > 2 else None
        self._intercept = lda.intercept_.copy() if len(classes) > 2 else None
        self.classes = tuple(lda.classes_)
        self.patterns = {g: t / c for g, (t, c) in sums.items()}

    # ------------------------------------------------------------------ inference
    def predict_proba_features(self, feats):
        """Posteriors (n, classes) of feature rows."""
        if self._lda is None:
            raise RuntimeError('the gesture model is not fitted')
        if self._coef is None:
            return self._lda.predict_proba(feats)
        scores = np.asarray(feats, dtype=float) @ self._coef + self._intercept
        scores -= scores.max(axis=1, keepdims=True)
        np.exp(scores, out=scores)
        scores /= scores.sum(axis=1, keepdims=True)
        return scores

    def decide(self, proba):
        """(gesture, confidence) from one posterior row, with rejection to rest."""
        idx = int(np.argmax(proba))
        conf = float(proba[idx])
        gesture = self.classes[idx]
        if conf < self.reject_threshold:
            return 'rest', conf
        return gesture, conf

    def classify_window(self, window):
        """Classify one raw (window, channels) window of the current donning."""
        window = np.asarray(window, dtype=float)
        if window.shape != (self.window, self.channels):
            raise ValueError(f'window must be ({self.window}, {self.channels}), '
                             f'got {window.shape}')
        w = (window @ self.mixing).T[None, :, :]
        feats = F.extract(w, self.features, self.thresholds)
        return self.decide(self.predict_proba_features(feats)[0])

    def predict(self, data):
        """Gesture name of every window of a raw recording of the current donning."""
        feats = self.window_features(data)
        if len(feats) == 0:
            return []
        proba = self.predict_proba_features(feats)
        return [self.decide(p)[0] for p in proba]

    def accuracy(self, recordings):
        """Window accuracy over {gesture: [recording, ...]} of the current donning."""
        hits = total = 0
        for gesture, recs in recordings.items():
            for rec in _as_list(recs):
                pred = self.predict(rec)
                hits += sum(p == gesture for p in pred)
                total += len(pred)
        return hits / total if total else float('nan')

    # ------------------------------------------------------------------ adaptation
    def realign(self, calibration, step=1.0, allow_flip=True):
        """Re-align to a new donning from {gesture: raw data} of one (or more) gestures.

        Only the channel-mixing matrix changes; the LDA stays as trained. A calibration
        no stronger than twice the model's rest level is refused (nothing to align on).
        """
        for gesture, data in calibration.items():
            if gesture != 'rest' and not self._strong(data):
                raise ValueError(f'the {gesture} of the calibration is too weak (no '
                                 f'electrode above twice the rest level): hold it firmly')
        mixing, info = align.fit_alignment(self.patterns, calibration, step, allow_flip)
        self.mixing = mixing
        self.alignment = info
        return info

    def _strong(self, data):
        """Tell whether some electrode of `data` is above twice the model's rest level."""
        if 'rest' not in self.patterns:
            return True
        floor = float(np.max(self.patterns['rest'])) + np.log(2.0)
        return float(np.max(align.log_pattern(data))) >= floor

    def recalibrate(self, calibration, realign_first=True, weight=1):
        """Refit with the wearer's {gesture: raw data} pooled into the training data.

        The calibration data is first re-aligned into the model's frame (all its active
        gestures together), then its windows join the stored training windows `weight`
        times. Gestures the model did not know yet are learnt from the calibration alone.
        """
        if not calibration:
            raise ValueError('no calibration data')
        info = dict(self.alignment)
        known = {g: d for g, d in calibration.items()
                 if g in self.patterns and g != 'rest' and self._strong(d)}
        if realign_first and known and self.fitted:
            info = self.realign(known)
        xs = [] if self._x is None else [self._x]
        ys = [] if self._y is None else [self._y]
        sums = dict(self._pattern_sums)
        for gesture, recs in calibration.items():
            for rec in _as_list(recs):
                feats = self.window_features(rec)
                if len(feats) == 0:
                    raise ValueError(f'calibration of {gesture} is shorter than one window')
                for _ in range(max(1, int(weight))):
                    xs.append(feats)
                    ys.append(np.array([gesture] * len(feats)))
                pat = align.log_pattern(np.asarray(rec, dtype=float) @ self.mixing)
                total, count = sums.get(gesture, (0.0, 0))
                sums[gesture] = (total + pat, count + 1)
        self._set_data(np.vstack(xs), np.concatenate(ys), sums)
        return info

    # ------------------------------------------------------------------ persistence
    def copy(self):
        """Return an independent duplicate (same configuration, data, mixing)."""
        if not self.fitted:
            return GestureModel(self.window, self.increment, self.features, self.thresholds,
                                self.reject_threshold, self.channels, self.sample_rate_hz)
        return GestureModel.from_bytes(self.to_bytes())

    def to_bytes(self):
        """Serialise (config, training windows, mixing) as npz bytes; no pickle."""
        meta = {'window': self.window, 'increment': self.increment,
                'features': list(self.features), 'thresholds': self.thresholds,
                'reject_threshold': self.reject_threshold, 'channels': self.channels,
                'sample_rate_hz': self.sample_rate_hz,
                'alignment': {k: v for k, v in self.alignment.items()
                              if isinstance(v, (int, float, bool, str, list))},
                'patterns': {g: [list(map(float, t)), c]
                             for g, (t, c) in self._pattern_sums.items()}}
        buf = io.BytesIO()
        np.savez(buf, meta=np.array(json.dumps(meta)), x=self._x,
                 y=np.array(self._y, dtype=str), mixing=self.mixing)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, blob):
        """Inverse of to_bytes()."""
        try:
            with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
                meta = json.loads(str(npz['meta']))
                x, y, mixing = npz['x'], npz['y'], npz['mixing']
        except Exception as exc:  # noqa: BLE001 - any corrupt file is one error
            raise ValueError(f'not a gesture model: {exc}') from None
        model = cls(meta['window'], meta['increment'], meta['features'], meta['thresholds'],
                    meta['reject_threshold'], meta['channels'], meta['sample_rate_hz'])
        sums = {g: (np.array(t), c) for g, (t, c) in meta['patterns'].items()}
        model._set_data(x, y, sums)
        model.mixing = mixing
        model.alignment = meta.get('alignment', {})
        return model

    def save(self, path):
        """Write the model to `path`."""
        with open(path, 'wb') as fh:
            fh.write(self.to_bytes())

    @classmethod
    def load(cls, path):
        """Read a model written by save()."""
        try:
            with open(path, 'rb') as fh:
                return cls.from_bytes(fh.read())
        except OSError as exc:
            raise ValueError(f'cannot read gesture model {path}: {exc.strerror}') from None


def _as_list(recs):
    if isinstance(recs, np.ndarray):
        return [recs]
    return list(recs)
