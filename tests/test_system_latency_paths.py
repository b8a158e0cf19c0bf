"""The paths bench/bench_system.py times are wired: real nodes in one process, behaviour only.

A sentence on /nlu/text reaches the hand controller's setpoints; a fist replayed from the
real Myo recordings becomes a CLOSE from the gesture node and moves the setpoints; STOP
freezes them mid-grasp. The nodes (gesture_node trained on repetitions 1-3, nlu_node,
hand_controller, emg_source replaying repetition 0) are the bench's System in-process.
"""

import os
import sys
import time

from amph_msgs.msg import HandCommand
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                'bench'))

from bench_system import SENTENCES, System  # noqa: E402

OPEN = [0.0] * 6


@pytest.fixture(scope='module')
def system():
    sys_ = System('inprocess')
    try:
        assert sys_.ready(timeout=60.0), 'the nodes did not come up'
        yield sys_
    finally:
        sys_.close()


def test_sentence_reaches_the_setpoints(system):
    assert system.open_and_settle(via_text=True, timeout=10.0)
    reference = system.last_setpoints()
    start = system.send_text(SENTENCES[0])           # "perform a tripod grasp"
    assert system.wait(lambda: system.first_change(start, reference) is not None, 5.0)
    assert system.wait(lambda: system.state()[:2] in (('grasping', 'tripod'),
                                                      ('holding', 'tripod')), 5.0)
    # towards the tripod posture: thumb and index flex, ring and little stay open
    assert system.wait(lambda: system.last_setpoints()[1] > 1.0, 5.0)
    last = system.last_setpoints()
    assert last[0] > 0.0 and last[3] == 0.0 and last[4] == 0.0


def test_stop_freezes_the_setpoints(system):
    assert system.open_and_settle(timeout=10.0)
    system.send_command(HandCommand.GRASP, 'cylindrical')
    assert system.wait(lambda: any(v > 0.2 for v in system.last_setpoints()), 5.0)
    start = system.send_command(HandCommand.STOP)
    assert system.wait(lambda: system.state()[0] == 'stopped', 5.0)
    assert system.wait(lambda: system.first_frozen(start) is not None, 5.0)
    t, frozen = system.first_frozen(start)
    assert any(v > 0.2 for v in frozen) and frozen[1] < 7.0     # mid-grasp, not at the end
    time.sleep(0.3)                                               # ~15 setpoint ticks
    with system.lock:
        later = [p for tt, p in system.setpoints if tt > t]
    assert len(later) >= 5
    assert all(p == frozen for p in later)


def test_replayed_fist_closes_the_hand(system):
    assert system.open_and_settle(timeout=10.0)
    with system.lock:
        system.commands.clear()
    # A 3 s fist: the gesture node needs most of a second of fist windows to vote it in, and
    # a clean-clone CI run once saw the whole process stall for 0.56 s in a 1.5 s fist (the
    # node's '/emg/raw timeout' reset it to rest and no CLOSE came).
    src = system.start_emg('rest:1.5,fist:3.0,rest:1.0')
    assert [g for _, g in src.onsets] == ['rest', 'fist', 'rest']
    assert system.wait(lambda: system.stream_start() is not None, 10.0)
    fist_onset = system.stream_start() + src.onsets[1][0] / src.sample_rate_hz

    def closed():
        with system.lock:
            return any(a == HandCommand.CLOSE and s == 'emg' for _, a, s in system.commands)
    assert system.wait(closed, 10.0), 'no CLOSE from the gesture node'
    with system.lock:
        gestures = [name for t, name, stamp in system.gestures if stamp >= fist_onset]
        close_t = next(t for t, a, s in system.commands
                       if a == HandCommand.CLOSE and s == 'emg')
    assert 'fist' in gestures
    assert close_t > fist_onset                          # caused by the fist, not earlier
    assert system.wait(lambda: system.first_change(close_t - 0.05, OPEN) is not None, 5.0)
    assert system.wait(lambda: system.state()[0] in ('grasping', 'holding'), 5.0)
