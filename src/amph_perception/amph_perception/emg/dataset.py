"""Recordings laid out as R_<rep>_C_<class>_EMG.csv (libemg's Myo set: 8 int columns, 200 Hz)."""

import os
import re

import numpy as np

#: Class index of the libemg OneSubjectMyo recordings -> gesture name of this workspace.
CLASS_GESTURES = {0: 'fist', 1: 'spread', 2: 'rest', 3: 'wave_in', 4: 'wave_out'}

SAMPLE_RATE_HZ = 200.0

_NAME = re.compile(r'^R_(\d+)_C_(\d+)_EMG\.csv$')


def libemg_dir():
    """Return $AMPH_DATA/libemg, else the data/libemg of the repository holding this file."""
    root = os.environ.get('AMPH_DATA')
    if root:
        return os.path.join(root, 'libemg')
    here = os.path.dirname(os.path.realpath(__file__))
    while True:
        candidate = os.path.join(here, 'data', 'libemg')
        if os.path.isdir(candidate):
            return candidate
        parent = os.path.dirname(here)
        if parent == here:
            return os.path.join(os.getcwd(), 'data', 'libemg')
        here = parent


def default_data_dir():
    """Return the folder of the libemg Myo recordings (see libemg_dir)."""
    return os.path.join(libemg_dir(), 'myo_dataset')


def resolve_dir(path):
    """Accept either the folder of the csv files or a parent holding myo_dataset/."""
    if not os.path.isdir(path):
        raise ValueError(f'no such data directory: {path}')
    if not any(_NAME.match(f) for f in os.listdir(path)):
        sub = os.path.join(path, 'myo_dataset')
        if os.path.isdir(sub) and any(_NAME.match(f) for f in os.listdir(sub)):
            return sub
        raise ValueError(f'no R_<rep>_C_<class>_EMG.csv recordings in {path}')
    return path


def load_recordings(path, channels=8):
    """Return {(rep, gesture): (n, channels) float array} from a recordings folder."""
    path = resolve_dir(path)
    out = {}
    for name in sorted(os.listdir(path)):
        match = _NAME.match(name)
        if not match:
            continue
        rep, cls = int(match.group(1)), int(match.group(2))
        if cls not in CLASS_GESTURES:
            raise ValueError(f'{name}: unknown class {cls} (known: 0-4)')
        try:
            data = np.loadtxt(os.path.join(path, name), delimiter=',', ndmin=2)
        except ValueError as exc:
            raise ValueError(f'{name}: not a numeric csv ({exc})') from None
        if data.shape[1] != channels:
            raise ValueError(f'{name}: {data.shape[1]} columns, expected {channels}')
        if not np.all(np.isfinite(data)):
            raise ValueError(f'{name}: contains NaN or infinite values')
        out[(rep, CLASS_GESTURES[cls])] = data
    return out


def repetitions(recordings):
    """Sorted repetition indices present in `recordings`."""
    return sorted({rep for rep, _ in recordings})


def split_quarter(data):
    """Split a recording into its first quarter (calibration) and the rest (scoring)."""
    n = len(data) // 4
    return data[:n], data[n:]
