"""Time-domain sEMG features over windows (plain numpy, no rclpy).

Windows are arrays of shape (n_windows, n_channels, n_samples), as made by `windows()`.
Each feature returns (n_windows, n_channels). Definitions follow Hudgins et al. (1993) and
Phinyomark et al. (2012); with zero thresholds they reproduce the MATLAB reference values
shipped in libemg's tests/data (window 200, increment 25 on emg_data_myo.csv).
"""

import numpy as np


def windows(data, size, increment):
    """Cut a (n_samples, n_channels) stream into (n_windows, n_channels, size) windows."""
    data = np.asarray(data, dtype=float)
    if data.ndim != 2:
        raise ValueError(f'data must be (samples, channels), got shape {data.shape}')
    if size <= 0 or increment <= 0:
        raise ValueError('window size and increment must be positive')
    count = (data.shape[0] - size) // increment + 1
    if count <= 0:
        return np.zeros((0, data.shape[1], size))
    starts = np.arange(count) * increment
    idx = starts[:, None] + np.arange(size)[None, :]
    return data[idx].transpose(0, 2, 1)


def mav(w):
    """Mean absolute value."""
    return np.mean(np.abs(w), axis=2)


def rms(w):
    """Root mean square."""
    return np.sqrt(np.mean(np.square(w), axis=2))


def wl(w):
    """Waveform length: summed absolute first difference."""
    return np.sum(np.abs(np.diff(w, axis=2)), axis=2)


def zc(w, threshold=0.0):
    """Zero crossings: sign changes whose amplitude step is at least `threshold` (Hudgins)."""
    a = w[:, :, :-1]
    b = w[:, :, 1:]
    crossing = (np.sign(a) * np.sign(b)) < 0
    if threshold > 0:
        crossing &= np.abs(a - b) >= threshold
    return np.sum(crossing, axis=2).astype(float)


def ssc(w, threshold=0.0):
    """Slope sign changes: (x[i]-x[i-1])*(x[i]-x[i+1]) >= threshold (Hudgins)."""
    prev = w[:, :, :-2]
    mid = w[:, :, 1:-1]
    nxt = w[:, :, 2:]
    return np.sum((mid - prev) * (mid - nxt) >= threshold, axis=2).astype(float)


def iav(w):
    """Integrated absolute value."""
    return np.sum(np.abs(w), axis=2)


def var(w):
    """Variance of EMG: mean square, assuming a zero-mean signal (as the MATLAB reference)."""
    return np.mean(np.square(w), axis=2)


def dasdv(w):
    """Difference absolute standard deviation value."""
    return np.sqrt(np.mean(np.square(np.diff(w, axis=2)), axis=2))


def wamp(w, threshold=2e-3):
    """Willison amplitude: count of first differences above `threshold`."""
    return np.sum(np.abs(np.diff(w, axis=2)) > threshold, axis=2).astype(float)


def ld(w):
    """Log detector: exp(mean(log(|x| + 1)))."""
    return np.exp(np.mean(np.log(np.abs(w) + 1.0), axis=2))


def mfl(w):
    """Maximum fractal length: log10 of the waveform length."""
    return np.log10(np.maximum(wl(w), 1e-12))


def mavfd(w):
    """Mean absolute value of the first difference."""
    return np.mean(np.abs(np.diff(w, axis=2)), axis=2)


def mpk(w):
    """Maximum (peak) value."""
    return np.max(w, axis=2)


def lmav(w):
    """Log of the mean absolute value (a scale-invariant amplitude, good for LDA)."""
    return np.log(mav(w) + 1.0)


FEATURES = {
    'MAV': mav, 'RMS': rms, 'WL': wl, 'ZC': zc, 'SSC': ssc, 'IAV': iav, 'VAR': var,
    'DASDV': dasdv, 'WAMP': wamp, 'LD': ld, 'MFL': mfl, 'MAVFD': mavfd, 'MPK': mpk,
    'LMAV': lmav,
}

HUDGINS = ('MAV', 'ZC', 'SSC', 'WL')

#: Thresholded features: their threshold parameter name in FeatureSet.thresholds.
THRESHOLDED = ('ZC', 'SSC', 'WAMP')


def extract(w, names=HUDGINS, thresholds=None):
    """Return (n_windows, n_features * n_channels) features, feature-major per window."""
    w = np.asarray(w, dtype=float)
    if w.ndim != 3:
        raise ValueError(f'windows must be (windows, channels, samples), got {w.shape}')
    thresholds = thresholds or {}
    out = []
    for name in names:
        try:
            fn = FEATURES[name]
        except KeyError:
            raise ValueError(f'unknown feature {name!r}; known: {", ".join(FEATURES)}') from None
        if name in THRESHOLDED and name in thresholds:
            out.append(fn(w, float(thresholds[name])))
        else:
            out.append(fn(w))
    return np.concatenate(out, axis=1) if out else np.zeros((w.shape[0], 0))
