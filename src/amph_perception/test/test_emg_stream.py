"""Streaming decisions: windows, gaps, bad samples, on-change events and hand commands."""

import numpy as np
import pytest

from amph_perception.emg.classifier import GestureModel
from amph_perception.emg.sources import SyntheticSource
from amph_perception.emg.stream import (Decision, GestureTracker, parse_command_map,
                                        StreamDecoder)

GESTURES = ('rest', 'fist', 'spread', 'wave_in', 'wave_out')


@pytest.fixture(scope='module')
def model():
    src = SyntheticSource(','.join(f'{g}:4' for g in GESTURES), seed=1, loop=False)
    data = {}
    labels = np.array(src.labels)
    for g in GESTURES:
        data[g] = src.samples[labels == g]
    return GestureModel().fit(data)


def feed(decoder, samples, chunk=5, seq0=0, t0=0.0):
    out = []
    for i in range(0, len(samples), chunk):
        out += decoder.push(seq0 + i, t0 + (seq0 + i) / 200.0, samples[i:i + chunk],
                            arrival=t0 + (seq0 + i) / 200.0)
    return out


def test_decisions_every_increment_follow_the_gesture(model):
    src = SyntheticSource('rest:1,fist:1,spread:1', seed=7, loop=False)
    dec = StreamDecoder(model)
    out = feed(dec, src.samples)
    # first decision when the 40-sample window is full, then every 10 samples
    assert len(out) == (600 - 40) // 10 + 1
    assert out[0].stamp == pytest.approx(39 / 200.0)
    fist = [d.gesture for d in out if 1.3 < d.stamp < 2.0]
    spread = [d.gesture for d in out if 2.3 < d.stamp < 3.0]
    assert fist and all(g == 'fist' for g in fist)
    assert spread and all(g == 'spread' for g in spread)
    assert all(0.0 <= d.confidence <= 1.0 for d in out)


def test_gap_in_sequence_goes_to_rest_and_never_closes(model):
    fist = SyntheticSource('rest:1,fist:2', seed=3, loop=False).samples
    dec = StreamDecoder(model, gap_timeout_s=0.25)
    tracker = GestureTracker()
    cmds = []
    for d in feed(dec, fist[:400]):
        cmds.append(tracker.update(d)[1])
    assert cmds.count('close') == 1
    # 100 samples (0.5 s) lost, then the fist goes on
    after = feed(dec, fist[500:], seq0=500)
    assert after[0].gesture == 'rest' and after[0].reason == 'gap'
    assert dec.counts['missing'] == 1
    changed, cmd = tracker.update(after[0])
    assert changed and cmd is None
    # a fresh full window is needed before the next decision: none within 39 samples
    assert after[1].stamp >= (500 + 39) / 200.0 - 1e-9
    assert after[1].gesture == 'fist'
    # the fist seen again after the gap does not close the hand
    assert [tracker.update(d)[1] for d in after[1:]] == [None] * (len(after) - 1)


def test_silent_stream_times_out_to_rest(model):
    fist = SyntheticSource('fist:1', seed=4, loop=False).samples
    dec = StreamDecoder(model, gap_timeout_s=0.25)
    out = feed(dec, fist)
    assert out[-1].gesture == 'fist'
    last_arrival = (len(fist) - 5) / 200.0
    assert dec.check(last_arrival + 0.1) == []
    timeout = dec.check(last_arrival + 0.3)
    assert [d.gesture for d in timeout] == ['rest'] and timeout[0].reason == 'timeout'
    assert dec.check(last_arrival + 0.6) == []           # reported once
    tracker = GestureTracker()
    tracker.update(out[-1])
    assert tracker.update(timeout[0]) == (True, None)


def test_a_stall_of_the_decoder_is_not_a_silent_stream(model):
    """The check runs late after its own process stalled, before the queued chunks."""
    src = SyntheticSource('rest:1,fist:2', seed=3, loop=False).samples
    dec = StreamDecoder(model, gap_timeout_s=0.25, stall_s=0.1)
    tracker = GestureTracker()

    def feed_at(lo, hi, arrival_of):
        out = []
        for i in range(lo, hi, 2):
            out += dec.push(i, i / 200.0, src[i:i + 2], arrival=arrival_of(i))
        return out

    def track(decisions):
        return [tracker.update(d)[1] for d in decisions]

    assert set(track(feed_at(0, 200, lambda i: i / 200.0))) == {None}     # rest: armed
    for i in range(200, 300, 2):                          # the fist starts, checked on time
        cmds = track(dec.push(i, i / 200.0, src[i:i + 2], arrival=i / 200.0))
        assert dec.check(i / 200.0 + 0.001) == []
        if 'close' in cmds:
            break
    assert 'close' in cmds
    last = i / 200.0
    # the process stalls 0.8 s; the timer fires first: no timeout, it listens again
    resumed = last + 0.8
    assert dec.check(resumed) == []
    assert dec.counts['stall'] == 1 and dec.counts['timeout'] == 0
    # then the 0.8 s of chunks queued meanwhile arrive at once: unbroken, the fist goes on
    queued = feed_at(i + 2, i + 2 + 160, lambda _: resumed + 0.002)
    assert queued and all(d.reason == 'window' for d in queued)
    assert track(queued) == [None] * len(queued) and tracker.current == 'fist'
    assert dec.check(resumed + 0.05) == []
    # a stream that really went silent at the stall still times out, one gap after resuming
    dec2 = StreamDecoder(model, gap_timeout_s=0.25, stall_s=0.1)
    for k in range(0, 100, 2):
        dec2.push(k, k / 200.0, src[k:k + 2], arrival=k / 200.0)
    t = 98 / 200.0 + 0.8
    assert dec2.check(t) == []
    assert [dec2.check(t + k * 0.05) for k in range(1, 5)] == [[]] * 4
    assert [d.reason for d in dec2.check(t + 0.25)] == ['timeout']
    # a starved decoder (every check late) still times out: a second late check is judged
    dec3 = StreamDecoder(model, gap_timeout_s=0.25, stall_s=0.1)
    for k in range(0, 100, 2):
        dec3.push(k, k / 200.0, src[k:k + 2], arrival=k / 200.0)
    t = 98 / 200.0
    assert dec3.check(t + 0.15) == [] and dec3.check(t + 0.3) == []
    assert [d.reason for d in dec3.check(t + 0.45)] == ['timeout']


def test_bad_chunks_are_reported_and_skipped(model):
    problems = []
    dec = StreamDecoder(model, report=lambda kind, text: problems.append(kind))
    rest = SyntheticSource('rest:1', seed=5, loop=False).samples
    assert dec.push(0, 0.0, np.zeros((5, 7))) == []
    assert dec.push(0, 0.0, rest[:5], channel_count=6) == []
    assert dec.push(0, 0.0, np.zeros(13)) == []
    bad = rest[:40].copy()
    bad[3, 2] = np.nan
    bad[10, 0] = 127.0
    bad[11, 5] = -128.0
    assert dec.push(0, 0.0, bad) == []                   # 37 good samples: window not full
    assert dec.push(40, 0.2, rest[40:43]) != []          # 40 now
    assert problems.count('channels') == 3
    assert 'nan' in problems and 'saturated' in problems


def test_repeated_samples_are_dropped(model):
    rest = SyntheticSource('rest:1', seed=6, loop=False).samples
    dec = StreamDecoder(model)
    feed(dec, rest[:60])
    n_before = len(dec._buf)
    assert dec.push(50, 0.25, rest[50:60]) == []         # a repeated chunk
    assert dec.counts['repeated'] == 1
    assert len(dec._buf) == n_before
    out = dec.push(55, 0.275, rest[55:70])               # half overlap: only 60..69 used
    assert dec.counts['repeated'] == 2
    assert len(out) == 1


def test_majority_vote_smooths_single_outliers(model):
    dec = StreamDecoder(model, vote=3)
    dec._votes.extend([('fist', 0.9), ('fist', 0.9)])
    model_classify = model.classify_window
    try:
        model.classify_window = lambda w: ('spread', 0.8)
        dec._buf.extend(np.zeros((40, 8)))
        assert dec._decide(0.0).gesture == 'fist'
        assert dec._decide(0.0).gesture == 'spread'      # now 2 of 3
    finally:
        model.classify_window = model_classify


def test_tracker_commands_on_transition_only():
    tr = GestureTracker(parse_command_map('fist:close, spread:open'))
    seq = ['fist', 'rest', 'fist', 'fist', 'rest', 'spread', 'wave_in', 'fist']
    cmds = [tr.update(Decision(g, 0.9, 0.0))[1] for g in seq]
    # nothing before the first rest (start-up disarmed), then on every transition
    assert cmds == [None, None, 'close', None, None, 'open', None, 'close']
    tr.disarm()
    assert tr.update(Decision('spread', 1, 0))[1] is None
    swapped = GestureTracker(parse_command_map('wave_in:close,wave_out:open'))
    swapped.update(Decision('rest', 1, 0))
    assert swapped.update(Decision('fist', 1, 0))[1] is None
    assert swapped.update(Decision('wave_in', 1, 0))[1] == 'close'


@pytest.mark.parametrize('text', ['fist', 'fist:grab', 'rest:close', ':open'])
def test_bad_command_maps(text):
    with pytest.raises(ValueError):
        parse_command_map(text)


def test_windows_ending_inside_a_chunk_are_decided_at_its_end(model):
    """Myo packets of 2 samples, a 5-sample grid: decide on the newest sample, 1 per 5."""
    train = SyntheticSource('rest:3,fist:3', seed=1, loop=False)
    labels = np.array(train.labels)
    fine = GestureModel(increment=5).fit({g: train.samples[labels == g]
                                          for g in ('rest', 'fist')})
    src = SyntheticSource('rest:1,fist:2', seed=5, loop=False)
    one = feed(StreamDecoder(fine), src.samples, chunk=1)
    two = feed(StreamDecoder(fine), src.samples, chunk=2)
    assert any(round(d.stamp * 200) % 2 == 0 for d in one)   # the grid falls mid-packet
    ends = [round(d.stamp * 200) for d in two]
    assert all(e % 2 == 1 for e in ends)                 # always a packet's last sample
    assert abs(len(two) - len(one)) <= 1                 # same decision rate
    grid = [round(d.stamp * 200) for d in one]
    assert all(0 <= e - g <= 1 for e, g in zip(ends, grid))   # at most one sample later
