"""The guided calibration routine on a live-like stream."""

import math

import numpy as np
import pytest

from amph_perception.emg import align
from amph_perception.emg.calibration import CalibrationRoutine
from amph_perception.emg.classifier import GestureModel
from amph_perception.emg.dataset import default_data_dir, load_recordings
from amph_perception.emg.sources import ReplaySource, SyntheticSource


def test_routine_prompts_and_collects_after_settling():
    prompts = []
    rt = CalibrationRoutine(('rest', 'fist'), hold_s=1.0, settle_s=0.5, prompt=prompts.append)
    src = SyntheticSource('rest:1.5,fist:1.5', seed=2, loop=False)
    for i in range(0, 600, 7):
        rt.feed(src.read(7))
    assert rt.done and rt.progress == 1.0
    assert set(rt.data) == {'rest', 'fist'}
    assert all(len(d) == 200 for d in rt.data.values())
    assert np.array_equal(rt.data['fist'], src.samples[400:600])   # settle skipped
    assert len(prompts) == 3 and 'FIST' in prompts[1]


def test_lost_samples_count_as_time_and_repeats_are_dropped():
    # Packets of 5 samples numbered as a stream numbers them; one packet in the rest hold is
    # lost, one in the fist hold sent twice, one NaN row in the fist hold: the fist recording
    # still holds exactly the samples of the fist's hold time (none of the rest's).
    rt = CalibrationRoutine(('rest', 'fist'), hold_s=1.0, settle_s=0.5)
    src = SyntheticSource('rest:1.5,fist:1.5', seed=2, loop=False)
    samples = src.read(600).copy()
    samples[450, 3] = np.nan
    for start in range(0, 600, 5):
        if start == 200:
            continue                                   # lost
        rt.feed(samples[start:start + 5], sequence=1000 + start)
        if start == 420:
            rt.feed(samples[start:start + 5], sequence=1000 + start)   # repeated
    assert rt.done and rt.lost == 5
    rt.feed(np.zeros((0, 8)), sequence=1600)          # an empty packet: nothing happens
    assert len(rt.data['rest']) == 195
    want = np.delete(samples[400:600], 50, axis=0)    # the NaN row is time, not data
    assert np.array_equal(rt.data['fist'], want)
    # Without sequence numbers the loss shifts the fist recording by a packet.
    old = CalibrationRoutine(('rest', 'fist'), hold_s=1.0, settle_s=0.5)
    for start in range(0, 600, 5):
        if start != 200:
            old.feed(samples[start:start + 5])
    assert not old.done
    # A routine that recorded under half a hold of a gesture is refused, with a reason.
    gappy = CalibrationRoutine(('rest', 'fist'), hold_s=1.0, settle_s=0.5)
    gappy.feed(np.zeros((0, 8)), sequence=0)           # an empty packet first
    gappy.feed(samples[:5], sequence=0)
    gappy.feed(samples[595:600], sequence=595)
    assert gappy.done and gappy.lost == 590
    with pytest.raises(ValueError, match='too few samples'):
        gappy.apply(GestureModel())


def test_full_calibration_from_scratch_learns_the_wearer():
    script = 'rest:1.5,fist:1.5,spread:1.5,wave_in:1.5,wave_out:1.5'
    rt = CalibrationRoutine(hold_s=1.0, settle_s=0.5)
    rt.feed(ReplaySource(default_data_dir(), script, repetition=3).read(1500))
    model = GestureModel()
    acc, text = rt.apply(model)
    assert model.fitted and acc >= 0.9 and 'refit' in text
    recs = load_recordings(default_data_dir())
    held = {g: recs[(3, g)][300:] for g in ('rest', 'fist', 'spread', 'wave_in', 'wave_out')}
    assert model.accuracy(held) >= 0.95


def test_realign_only_uses_one_gesture_and_keeps_the_lda():
    recs = load_recordings(default_data_dir())
    model = GestureModel().fit({g: [recs[(r, g)] for r in (0, 1, 2)]
                                for g in ('rest', 'fist', 'spread', 'wave_in', 'wave_out')})
    before = model.accuracy({g: recs[(3, g)] for g in ('fist', 'spread', 'wave_in')})
    rt = CalibrationRoutine(('rest', 'fist', 'spread'), hold_s=1.0, settle_s=0.5,
                            realign_only=True)
    assert rt.gestures == ['fist']
    rt.feed(recs[(3, 'fist')][:300])
    acc, text = rt.apply(model)
    assert 'reversed' in text and acc >= 0.9
    after = model.accuracy({g: recs[(3, g)] for g in ('fist', 'spread', 'wave_in')})
    assert before < 0.5 < 0.95 <= after
    assert np.allclose(model.mixing, align.mixing_matrix(6, True))


def test_bad_routines():
    with pytest.raises(ValueError):
        CalibrationRoutine(())
    with pytest.raises(ValueError):
        CalibrationRoutine(('fist', 'fist'))
    with pytest.raises(ValueError):
        CalibrationRoutine(('rest',), realign_only=True)
    with pytest.raises(ValueError):
        CalibrationRoutine(('fist',), hold_s=0)
    for hold, settle in ((math.inf, 1.0), (math.nan, 1.0), (3.0, math.inf), (3.0, math.nan)):
        with pytest.raises(ValueError):   # inf was an OverflowError that killed the node
            CalibrationRoutine(('fist',), hold_s=hold, settle_s=settle)
    rt = CalibrationRoutine(('fist',))
    with pytest.raises(RuntimeError):
        rt.apply(GestureModel())
