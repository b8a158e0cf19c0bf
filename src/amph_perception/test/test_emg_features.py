"""Features against the MATLAB reference values shipped in libemg's tests/data."""

import os

import numpy as np
import pytest

from amph_perception.emg import features as F
from amph_perception.emg.dataset import libemg_dir

# libemg's test_feature_verification: window 200, increment 25 on emg_data_myo.csv;
# rows of matlab_<F>.csv are windows, columns are channels.
REFERENCED = ['MAV', 'RMS', 'WL', 'ZC', 'SSC', 'IAV', 'VAR', 'DASDV', 'WAMP', 'LD', 'MFL',
              'MAVFD', 'MPK']


@pytest.fixture(scope='module')
def windows():
    data = np.loadtxt(os.path.join(libemg_dir(), 'emg_data_myo.csv'), delimiter=',')
    return F.windows(data, 200, 25)


@pytest.mark.parametrize('name', REFERENCED)
def test_feature_matches_matlab(windows, name):
    ref = np.loadtxt(os.path.join(libemg_dir(), f'matlab_{name}.csv'), delimiter=',')
    got = F.FEATURES[name](windows)
    assert got.shape == ref.shape == (13, 8)
    rel = np.abs(got - ref) / np.maximum(np.abs(ref), 1e-9)
    assert np.max(rel) < 1e-3, f'{name}: max relative difference {np.max(rel):.2e}'


def test_windows_layout():
    data = np.arange(30, dtype=float).reshape(10, 3)
    w = F.windows(data, 4, 3)
    assert w.shape == (3, 3, 4)
    assert list(w[1, 0]) == [9.0, 12.0, 15.0, 18.0]     # channel 0, samples 3..6
    assert F.windows(data, 20, 1).shape == (0, 3, 20)


def test_thresholds_suppress_noise_crossings():
    w = np.array([[[1.0, -1.0, 1.0, -1.0, 20.0, -20.0, 20.0]]])
    assert F.zc(w)[0, 0] == 6
    assert F.zc(w, threshold=10.0)[0, 0] == 3           # only the large swings
    assert F.ssc(w)[0, 0] == 5
    assert F.ssc(w, threshold=100.0)[0, 0] == 2


def test_extract_concatenates_and_rejects_unknown():
    w = np.random.default_rng(0).normal(size=(5, 8, 40))
    x = F.extract(w, F.HUDGINS, thresholds={'ZC': 0.5})
    assert x.shape == (5, 32)
    assert np.allclose(x[:, :8], F.mav(w))
    assert np.allclose(x[:, 8:16], F.zc(w, 0.5))
    with pytest.raises(ValueError, match='unknown feature'):
        F.extract(w, ('MAV', 'NOPE'))
    with pytest.raises(ValueError):
        F.extract(np.zeros((3, 4)), F.HUDGINS)
