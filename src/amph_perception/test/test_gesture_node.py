"""Real rclpy nodes: replayed EMG -> gesture node -> /emg/gesture and /hand/command."""

import time

from amph_common.spinning import ExecutorThread
from amph_common.testing import wait_until
from amph_msgs.msg import EmgSamples, Gesture, HandCommand
from amph_msgs.srv import Calibrate
import pytest
import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile

from amph_perception import gesture_node as gesture_module
from amph_perception.emg.dataset import default_data_dir
from amph_perception.emg_source_node import EmgSourceNode
from amph_perception.gesture_node import GestureNode


def wait_for(cond, timeout):
    return wait_until(cond, timeout, period=0.02)


class Harness:
    """One context, an executor thread, and a listener node recording the outputs."""

    def __init__(self):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.ctx)
        self.listener = Node('listener', context=self.ctx)
        self.gestures, self.commands = [], []
        self.listener.create_subscription(Gesture, '/emg/gesture', self.gestures.append,
                                          QoSProfile(depth=10))
        self.listener.create_subscription(HandCommand, '/hand/command', self.commands.append,
                                          QoSProfile(depth=10))
        self.raw = self.listener.create_publisher(EmgSamples, '/emg/raw',
                                                  qos_profile_sensor_data)
        self.nodes = [self.listener]
        self.executor.add_node(self.listener)
        self.thread = ExecutorThread(self.executor).start()

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def close(self):
        self.thread.stop()
        for node in self.nodes:
            node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture
def harness():
    h = Harness()
    yield h
    h.close()


def gesture_node(h, **params):
    base = {'train_data': default_data_dir(), 'train_repetitions': '1,2'}
    base.update(params)
    return h.add(GestureNode(context=h.ctx, parameter_overrides=[
        Parameter(k, value=v) for k, v in base.items()]))


def matched(h, node):
    """Wait until the listener hears the gesture node (no first decision is lost)."""
    assert wait_for(lambda: node.gesture_pub.get_subscription_count() >= 1
                    and node.command_pub.get_subscription_count() >= 1, 10.0)


def source_node(h, **params):
    return h.add(EmgSourceNode(context=h.ctx, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()]))


def test_replayed_fist_closes_and_spread_opens(harness):
    matched(harness, gesture_node(harness))
    source_node(harness, source='replay', repetition=0, loop=False,
                script='rest:0.8,fist:1.0,rest:0.8,spread:1.0,rest:0.5')
    assert wait_for(lambda: len(harness.commands) >= 2, 12.0), harness.gestures
    names = [g.name for g in harness.gestures]
    assert names[:2] == ['rest', 'fist']
    assert 'spread' in names
    assert all(a != b for a, b in zip(names, names[1:]))        # on change only
    assert all(0.0 <= g.confidence <= 1.0 for g in harness.gestures)
    assert all(g.gesture == ['rest', 'fist', 'spread', 'wave_in', 'wave_out',
                             'tap'].index(g.name) for g in harness.gestures)
    actions = [c.action for c in harness.commands]
    assert actions[:2] == [HandCommand.CLOSE, HandCommand.OPEN]
    assert all(c.source == 'emg' for c in harness.commands)
    # the replay ended: the silent stream times out to rest
    assert wait_for(lambda: harness.gestures[-1].name == 'rest', 3.0)


def test_a_late_source_sends_what_is_due_in_one_message(harness, monkeypatch):
    """The pacing thread stalls 0.4 s: the samples due by then leave in one message."""
    from amph_perception.emg.ros_convert import stream_qos
    got = []
    harness.listener.create_subscription(EmgSamples, '/emg/raw', got.append, stream_qos())
    publish = EmgSourceNode._publish

    stalled_at = []

    def stalling_publish(self, rows):
        publish(self, rows)
        if self.sent >= 100 and not stalled_at:     # (a late wake may step over 100)
            stalled_at.append(self.sent)
            time.sleep(0.4)                   # the thread's process stalled
    monkeypatch.setattr(EmgSourceNode, '_publish', stalling_publish)
    node = source_node(harness, source='synthetic', loop=False, script='rest:1.5')
    assert wait_for(lambda: got and got[-1].sequence + len(got[-1].data) // 8 == 300, 10.0)
    sizes = [len(m.data) // 8 for m in got]
    # none lost or repeated from the first message heard on, stamped at their first sample
    assert all(a.sequence + n == b.sequence for a, n, b in zip(got, sizes, got[1:]))
    ns = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got]
    assert all(abs(t - ns[0] - (m.sequence - got[0].sequence) * 5_000_000) <= 1
               for t, m in zip(ns, got))
    # after the stall the 80 samples due by then leave in one message (at most a second)
    stall = [m.sequence for m in got].index(stalled_at[0])
    after = sizes[stall]
    assert 80 <= after <= 200 and after % 2 == 0
    # 2-sample chunks on time; a busy machine wakes the pacing thread late now and then, and
    # a late wake sends what is due by then (88 of 100 chunks were 2 samples with two other
    # processes spinning), but no other wake is anywhere near the stall's
    assert sorted(sizes)[len(sizes) // 2] == 2
    assert max(sizes[:stall] + sizes[stall + 1:]) < 80
    assert node.source.finished


def test_bad_messages_are_skipped_and_silence_never_closes(harness):
    node = gesture_node(harness, command_map='spread:close')
    assert wait_for(lambda: harness.raw.get_subscription_count() >= 1, 5.0)
    bad = [EmgSamples(sample_rate_hz=200.0, channel_count=7, data=[0.0] * 35),
           EmgSamples(sample_rate_hz=200.0, channel_count=8, data=[1.0] * 13),
           EmgSamples(sample_rate_hz=0.0, channel_count=8, data=[1.0] * 40),
           EmgSamples(sample_rate_hz=200.0, channel_count=8, data=[float('nan')] * 40)]

    def published_and_counted():
        for msg in bad:
            harness.raw.publish(msg)
        return node.decoder.counts['nan'] >= 1
    assert wait_for(published_and_counted, 5.0)
    assert harness.gestures == [] and harness.commands == []
    # the mapping parameter: spread now closes, fist does nothing
    matched(harness, node)
    source_node(harness, source='replay', repetition=2, loop=False,
                script='rest:0.8,fist:0.8,rest:0.8,spread:0.8')
    assert wait_for(lambda: len(harness.commands) >= 1, 10.0)
    assert wait_for(lambda: harness.gestures[-1].name == 'rest', 5.0)
    assert [c.action for c in harness.commands] == [HandCommand.CLOSE]
    assert 'fist' in [g.name for g in harness.gestures]


def test_a_packet_with_a_nan_sample_rate_is_skipped_with_a_reason(harness):
    node = gesture_node(harness)
    reports = []
    node._report = lambda kind, text: reports.append((kind, text))
    node._on_samples(EmgSamples(sample_rate_hz=float('nan'), channel_count=8, sequence=0,
                                data=[1.0] * 16))
    assert [kind for kind, _ in reports] == ['rate'] and 'nan Hz' in reports[0][1]
    assert node.decoder._next_seq is None          # the decoder never saw the packet


def test_a_refused_calibration_prompts_no_gesture(harness, monkeypatch):
    node = gesture_node(harness)
    prompts = []
    real = gesture_module.CalibrationRoutine
    monkeypatch.setattr(gesture_module, 'CalibrationRoutine',
                        lambda *a, **k: real(*a, **{**k, 'prompt': prompts.append}))
    refused = node._on_calibrate(Calibrate.Request(gestures=['fist', 'Banana']),
                                 Calibrate.Response())
    assert not refused.success and "unknown gestures ['banana']" in refused.message
    node._routine = real(('fist',))                 # another calibration is running
    busy = node._on_calibrate(Calibrate.Request(gestures=['rest']), Calibrate.Response())
    assert (busy.success, busy.message) == (False, 'a calibration is running')
    assert prompts == []      # was "FIST now, hold it ..." and "REST now, hold it ..."
    node._routine = None


def test_non_finite_window_and_gap_times_are_one_line_not_a_traceback(harness):
    node = gesture_node(harness, window_ms=float('inf'))   # was OverflowError at start
    assert not node.model.fitted                        # as for any window too short
    node = gesture_node(harness, gap_timeout_s=float('nan'))   # was kept: never timed out
    assert node.gap == 0.25 and node.decoder.gap_timeout_s == 0.25


def test_calibrate_service_realigns_a_reversed_band(harness):
    node = gesture_node(harness, calibration_settle_s=0.3)
    matched(harness, node)
    # a replay longer than discovery + the routine keeps its loop point out of the routine
    source_node(harness, source='replay', repetition=3, script='fist:10.0')
    client = harness.listener.create_client(Calibrate, '/emg/calibrate')
    assert client.wait_for_service(timeout_sec=5.0)
    # the stream reaches the gesture node (its first decision is out) before the routine
    # starts counting samples
    assert wait_for(lambda: harness.gestures, 10.0)
    future = client.call_async(Calibrate.Request(gestures=['fist'], seconds_per_gesture=1.0,
                                                 realign_only=True))
    assert wait_for(future.done, 10.0)
    res = future.result()
    assert res.success, res.message
    assert 'reversed' in res.message and res.accuracy >= 0.9
    assert node.model.alignment['flip'] is True
    assert harness.commands == []          # no command while calibrating or held after
    bad = client.call_async(Calibrate.Request(gestures=['rest'], realign_only=True))
    assert wait_for(bad.done, 5.0)
    assert not bad.result().success and 'active gesture' in bad.result().message


def test_config_file_matches_the_declared_parameters(harness):
    import os
    import yaml
    path = os.path.join(os.path.dirname(__file__), '..', 'config', 'emg.yaml')
    with open(path) as fh:
        config = yaml.safe_load(fh)
    params = dict(config['gesture']['ros__parameters'])
    node = gesture_node(harness, **params)
    for key, value in params.items():
        assert node.get_parameter(key).value == value
    src = dict(config['emg_source']['ros__parameters'])
    snode = source_node(harness, **src)
    for key, value in src.items():
        assert snode.get_parameter(key).value == value
    assert node.model.fitted and snode.source is not None


def test_without_a_model_a_full_calibration_makes_one(harness, tmp_path):
    from amph_perception.emg.sources import SyntheticSource
    saved = tmp_path / 'wearer.npz'
    node = gesture_node(harness, train_data=str(tmp_path / 'none'), save_model=str(saved),
                        calibration_settle_s=0.3)
    assert not node.model.fitted
    client = harness.listener.create_client(Calibrate, '/emg/calibrate')
    assert client.wait_for_service(timeout_sec=5.0)
    bad = client.call_async(Calibrate.Request(realign_only=True))
    assert wait_for(bad.done, 5.0) and not bad.result().success
    future = client.call_async(Calibrate.Request(gestures=['rest', 'fist', 'spread'],
                                                 seconds_per_gesture=1.0))
    assert wait_for(lambda: node._routine is not None, 5.0)
    assert wait_for(lambda: harness.raw.get_subscription_count() >= 1, 5.0)
    # Each gesture's data starts half a settle time (0.15 s) before the routine's segment
    # for it (0.3 s settle + 1.0 s hold), so up to 0.15 s of best-effort packets lost before
    # the node matched the publisher leave every hold window on its own gesture.
    src = SyntheticSource('rest:1.45,fist:1.3,spread:1.3,rest:1.0', seed=9, loop=False)
    seq = 0
    while not future.done() and not src.finished:
        rows = src.read(5)
        harness.raw.publish(EmgSamples(sample_rate_hz=200.0, channel_count=8, sequence=seq,
                                       data=rows.ravel().astype(float).tolist()))
        seq += len(rows)
        time.sleep(0.01)
    assert wait_for(future.done, 5.0)
    res = future.result()
    assert res.success, res.message
    assert res.accuracy >= 0.9 and node.model.fitted
    assert set(node.model.classes) == {'rest', 'fist', 'spread'}
    assert saved.exists()
    assert harness.commands == []
