"""Gesture classifier on the real Myo recordings: held-out reps, calibration, re-alignment."""

import numpy as np
import pytest

from amph_perception.emg import align
from amph_perception.emg.classifier import GestureModel
from amph_perception.emg.dataset import default_data_dir, load_recordings, split_quarter
from amph_perception.emg.evaluate import evaluate


@pytest.fixture(scope='module')
def recordings():
    return load_recordings(default_data_dir())


@pytest.fixture(scope='module')
def report(recordings):
    return evaluate(recordings, calibration_gesture='fist', all_gestures=False)


def train(recordings, reps):
    data = {}
    for (rep, gesture), rec in recordings.items():
        if rep in reps:
            data.setdefault(gesture, []).append(rec)
    return GestureModel().fit(data)


def test_recordings_layout(recordings):
    assert len(recordings) == 20
    assert {g for _, g in recordings} == {'rest', 'fist', 'spread', 'wave_in', 'wave_out'}
    assert all(r.shape[1] == 8 and len(r) > 500 for r in recordings.values())


def test_per_repetition_goal(report):
    for rep in ('0', '1', '2'):
        assert report['per_repetition'][rep] >= 0.97
    # the rotated donning of repetition 3 defeats the plain model: that is the problem
    assert report['per_repetition']['3'] < 0.5


def test_recalibrated_goal(report):
    assert all(acc >= 0.97 for acc in report['recalibrated'].values())


def test_realigned_goal_from_one_gesture(report):
    assert report['calibration_gesture'] == 'fist'
    assert report['realigned']['3'] >= 0.85
    assert report['alignment']['3']['flip'] is True          # the band was reversed
    for rep in ('0', '1', '2'):                               # normal donnings stay put
        assert report['alignment'][rep] == {'shift': 0.0, 'flip': False}
        assert report['realigned'][rep] >= 0.97


@pytest.mark.parametrize('shift,flip', [(3.0, False), (5.0, True), (0.0, True)])
def test_realign_recovers_a_known_rotation(recordings, shift, flip):
    model = train(recordings, {0, 1})
    # put repetition 2 on "rotated": the model frame is x @ M, so the worn signal is x @ M^T
    m = align.mixing_matrix(shift, flip)
    worn = {g: recordings[(2, g)] @ m.T for g in ('fist', 'spread', 'rest', 'wave_in',
                                                  'wave_out')}
    assert model.accuracy(worn) < 0.8
    info = model.realign({'spread': split_quarter(worn['spread'])[0]})
    assert (info['shift'], info['flip']) == (shift, flip)
    assert np.allclose(model.mixing, m)
    assert model.accuracy(worn) >= 0.97


def test_realign_refuses_rest(recordings):
    model = train(recordings, {0})
    with pytest.raises(ValueError, match='active gesture'):
        model.realign({'rest': recordings[(1, 'rest')]})
    with pytest.raises(ValueError, match='too weak'):          # a "fist" that is rest
        model.realign({'fist': recordings[(1, 'rest')]})
    assert np.array_equal(model.mixing, np.eye(8))             # state left intact


def test_rejection_threshold_turns_doubt_into_rest(recordings):
    model = train(recordings, {0, 1})
    fist = model.classes.index('fist')
    doubtful = np.full(len(model.classes), 0.4 / (len(model.classes) - 1))
    doubtful[fist] = 0.6
    sure = np.zeros(len(model.classes))
    sure[fist] = 1.0
    assert model.decide(doubtful) == ('fist', pytest.approx(0.6))
    model.reject_threshold = 0.7
    assert model.decide(doubtful)[0] == 'rest'
    assert model.decide(sure) == ('fist', 1.0)
    # the real stream: a clear fist window stays a fist under the threshold
    assert model.classify_window(recordings[(2, 'fist')][200:240])[0] == 'fist'
    with pytest.raises(ValueError):
        GestureModel(reject_threshold=1.5)


def test_save_load_roundtrip(tmp_path, recordings):
    model = train(recordings, {0, 1, 2})
    model.realign({'fist': recordings[(3, 'fist')][:150]})
    path = tmp_path / 'gestures.npz'
    model.save(str(path))
    back = GestureModel.load(str(path))
    assert np.allclose(back.mixing, model.mixing)
    rec = recordings[(3, 'wave_in')]
    assert back.predict(rec) == model.predict(rec)
    with pytest.raises(ValueError, match='not a gesture model'):
        GestureModel.from_bytes(b'garbage')
    with pytest.raises(ValueError, match='cannot read'):
        GestureModel.load(str(tmp_path / 'missing.npz'))


def test_bad_windows_are_rejected(recordings):
    model = train(recordings, {0})
    with pytest.raises(ValueError):
        model.classify_window(np.zeros((40, 7)))
    with pytest.raises(RuntimeError):
        GestureModel().classify_window(np.zeros((40, 8)))


def test_fast_posteriors_equal_sklearn(recordings):
    model = train(recordings, {0, 1})
    feats = model.window_features(recordings[(2, 'spread')])
    assert np.allclose(model.predict_proba_features(feats),
                       model._lda.predict_proba(feats), atol=1e-9)
    two = GestureModel().fit({'rest': recordings[(0, 'rest')], 'fist': recordings[(0, 'fist')]})
    assert two.predict(recordings[(1, 'fist')]).count('fist') > 0.9 * len(
        two.predict(recordings[(1, 'fist')]))
