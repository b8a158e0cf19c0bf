"""Re-alignment of a rotated (or reversed) armband donning from one calibration gesture.

An armband of n electrodes around the forearm can be put on rotated by any angle and, for
a band like the Myo, also the other way round (which reverses the channel order). Both
are elements of the dihedral group of the ring; a fractional rotation interpolates between
neighbouring electrodes. Every such re-alignment is an (n, n) channel-mixing matrix M that
maps raw samples of the new donning into the frame of the trained model: x_model = x @ M.

The transform is chosen by matching the calibration gesture's mean log-MAV pattern across
channels to the trained model's pattern of the same gesture, up to a common gain (an
additive offset in log space, so a weaker or stronger contraction does not matter).

Measured on libemg's Myo recordings: repetition 3 is the band put on reversed (electrode
k of the model sits at 6 - k). Rotations alone re-align it to 26-71% window accuracy
depending on the calibration gesture; with reversal allowed, one fist, spread or wave_in
(first quarter of its recording) gives 99.5%; wave_out, weak in that repetition, 55%.
Fractional shifts (step < 1) are available but measured slightly worse on this data.
"""

import numpy as np


def mixing_matrix(shift, flip=False, n=8):
    """Return M with x_model[:, k] = x[:, (s(k) + shift) mod n], linearly interpolated.

    s(k) = -k when `flip` (armband reversed), else k. Non-integer shifts interpolate between
    the two neighbouring electrodes.
    """
    m = np.zeros((n, n))
    for k in range(n):
        src = (-k if flip else k) + float(shift)
        i = int(np.floor(src))
        frac = src - i
        m[i % n, k] += 1.0 - frac
        m[(i + 1) % n, k] += frac
    return m


def log_pattern(data):
    """Mean log-MAV per channel of a (samples, channels) recording."""
    data = np.asarray(data, dtype=float)
    return np.log(np.mean(np.abs(data), axis=0) + 1e-3)


def pattern_distance(pattern, reference):
    """Squared distance of two log patterns after removing their mean difference (gain)."""
    diff = np.asarray(pattern) - np.asarray(reference)
    diff = diff - diff.mean()
    return float(np.sum(diff * diff))


def candidates(n=8, step=1.0, allow_flip=True):
    """All (shift, flip) candidates: rotations by `step` electrodes, optionally reversed."""
    shifts = np.arange(0.0, float(n), float(step))
    flips = (False, True) if allow_flip else (False,)
    return [(float(s), f) for f in flips for s in shifts]


def fit_alignment(references, calibration, step=1.0, allow_flip=True):
    """Choose the channel transform that best maps `calibration` onto `references`.

    references: {gesture: log pattern of the trained model}; calibration: {gesture:
    (samples, channels) raw data of the new donning}, one or more active gestures.
    Returns (M, info) with info = {shift, flip, distance, identity_distance}.
    """
    if not calibration:
        raise ValueError('no calibration data')
    active = {g: d for g, d in calibration.items() if g != 'rest'}
    if not active:
        raise ValueError('rest has no channel pattern: calibrate with an active gesture '
                         '(fist, spread, wave_in, wave_out)')
    missing = [g for g in active if g not in references]
    if missing:
        raise ValueError(f'the model has no pattern for {", ".join(missing)}')
    n = next(iter(active.values())).shape[1]
    best = None
    identity = None
    for shift, flip in candidates(n, step, allow_flip):
        m = mixing_matrix(shift, flip, n)
        dist = sum(pattern_distance(log_pattern(np.asarray(d) @ m), references[g])
                   for g, d in active.items())
        if shift == 0.0 and not flip:
            identity = dist
        if best is None or dist < best[0] - 1e-12:
            best = (dist, shift, flip, m)
    dist, shift, flip, m = best
    return m, {'shift': shift, 'flip': bool(flip), 'distance': dist,
               'identity_distance': identity, 'gestures': sorted(active)}
