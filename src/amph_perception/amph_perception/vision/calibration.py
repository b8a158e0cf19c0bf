"""Calibration of the published posteriors: temperature scaling and its measure (no rclpy).

A network trained with label smoothing and augmentation is underconfident: a correct
prediction often has a posterior near 0.5 although such predictions are right far more often
than half the time. Temperature scaling divides the logits by one scalar T, fitted by
minimising the negative log-likelihood of held-out examples, so that the top posterior (the
confidence the hand controller compares with its threshold) matches the rate at which such
predictions are correct. It does not change which grasp has the largest posterior of one
view (the mirror average can, rarely, when the two views disagree). The expected
calibration error (ECE) measures what is left: the mean gap between confidence and accuracy
over confidence bins, weighted by the bins' counts.
"""

import math

import numpy as np

#: Temperatures searched (log-spaced bounds); anything outside means a broken model.
T_MIN = 0.05
T_MAX = 20.0


def softmax(logits, temperature=1.0):
    """Return row-wise softmax of logits / temperature (float64)."""
    z = np.asarray(logits, np.float64) / float(temperature)
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def posteriors_from_logits(logit_views, temperature=1.0):
    """Average the softmax of each view's logits (a list of (N, K) arrays) at `temperature`."""
    return np.mean([softmax(v, temperature) for v in logit_views], axis=0)


def nll(logit_views, labels, temperature):
    """Mean negative log-likelihood of `labels` under the averaged posteriors."""
    post = posteriors_from_logits(logit_views, temperature)
    p = post[np.arange(len(labels)), np.asarray(labels, np.int64)]
    return float(-np.mean(np.log(np.clip(p, 1e-12, 1.0))))


def fit_temperature(logit_views, labels, iterations=60):
    """Return the temperature minimising the NLL of `labels` (golden-section on log T).

    `logit_views` is a list of (N, K) logit arrays whose softmaxes are averaged (the image
    and its mirror for the CNN, the image alone for the MLP), exactly as at inference.
    Returns 1.0 when there are no examples.
    """
    labels = np.asarray(labels, np.int64)
    if labels.size == 0:
        return 1.0
    views = [np.asarray(v, np.float64) for v in logit_views]
    lo, hi = math.log(T_MIN), math.log(T_MAX)
    g = (math.sqrt(5) - 1) / 2
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = nll(views, labels, math.exp(a)), nll(views, labels, math.exp(b))
    for _ in range(iterations):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = nll(views, labels, math.exp(a))
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = nll(views, labels, math.exp(b))
    return float(math.exp(0.5 * (lo + hi)))


def expected_calibration_error(posteriors, labels, bins=10):
    """Return the ECE of the top posterior (equal-width bins over 0..1), in 0..1."""
    post = np.asarray(posteriors, np.float64)
    labels = np.asarray(labels, np.int64)
    if len(labels) == 0:
        return float('nan')
    conf = post.max(axis=1)
    correct = (post.argmax(axis=1) == labels).astype(np.float64)
    which = np.minimum((conf * bins).astype(int), bins - 1)
    total = 0.0
    for k in range(bins):
        m = which == k
        if m.any():
            total += m.sum() * abs(conf[m].mean() - correct[m].mean())
    return float(total / len(labels))


def reliability(posteriors, labels, threshold):
    """Return how predictions at or above a confidence `threshold` fare.

    {'accepted': fraction of predictions with confidence >= threshold,
    'accepted_correct': accuracy among them, 'correct_rejected': fraction of the correct
    predictions that fall below the threshold}.
    """
    post = np.asarray(posteriors, np.float64)
    labels = np.asarray(labels, np.int64)
    if len(labels) == 0:
        return {'accepted': float('nan'), 'accepted_correct': float('nan'),
                'correct_rejected': float('nan')}
    conf = post.max(axis=1)
    correct = post.argmax(axis=1) == labels
    acc = conf >= threshold
    return {'accepted': float(acc.mean()),
            'accepted_correct': float(correct[acc].mean()) if acc.any() else float('nan'),
            'correct_rejected': float((correct & ~acc).sum() / max(1, correct.sum()))}
