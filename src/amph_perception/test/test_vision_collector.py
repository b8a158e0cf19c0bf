"""The collector pairs a label with the frame of the last grasp decision."""

import pytest

from amph_perception.vision.collector import ExampleCollector

S = 1_000_000_000


def test_zero_stamp_label_uses_decision_frame_then_current():
    c = ExampleCollector(capacity=10, decision_window_s=5.0)
    with pytest.raises(LookupError, match='no camera frame'):
        c.resolve(0, 0)
    for i in range(5):
        c.add_frame(i * S, f'f{i}')
    c.add_prediction(3 * S, 'p3')
    c.mark_decision(now_ns=4 * S)          # decided on frame 3 (newest with a prediction)
    for i in range(5, 8):
        c.add_frame(i * S, f'f{i}')        # fingers closing: later frames
    r = c.resolve(0, now_ns=8 * S)
    assert (r.frame, r.prediction, r.reason) == ('f3', 'p3', 'decision')
    r = c.resolve(0, now_ns=10 * S)        # decision 6 s old: the current frame
    assert (r.frame, r.reason) == ('f7', 'current')


def test_decision_without_prediction_pins_latest_frame():
    c = ExampleCollector()
    c.add_frame(1, 'a')
    c.add_frame(2, 'b')
    assert c.mark_decision(10).frame == 'b'
    c.add_frame(3, 'c')
    assert c.resolve(0, 11).frame == 'b'


def test_stamped_label_finds_buffered_frame_or_refuses():
    c = ExampleCollector(capacity=3, stamp_tolerance_s=0.001)
    for i in range(6):
        c.add_frame(i * S, i)
    assert c.resolve(4 * S + 500_000, 0).frame == 4 and c.resolve(5 * S, 0).reason == 'stamp'
    with pytest.raises(LookupError, match='no buffered frame'):
        c.resolve(1 * S, 0)                # evicted from the ring buffer
    with pytest.raises(ValueError):
        ExampleCollector(capacity=0)
