"""Kill and restart the dataset recorder: no labelled example is lost or stored twice.

The example collector and the dataset recorder run as processes (amph_control.bringup's
Supervisor, as in the bring-up); this test publishes camera frames and zero-stamp labels,
SIGKILLs the recorder, labels more frames while it is down, restarts it, and restarts it
once more with nothing new: the collector's transient-local history hands the missed
examples to the new recorder, which skips the ones already on disk.
"""

import io
import os
import re
import signal
import threading
import time

from amph_common.testing import wait_until
from amph_msgs.msg import GraspExample, GraspLabel
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import Image

from amph_control.bringup import Supervisor
from amph_control.system_plan import plan
from amph_perception.vision.dataset import example_key, list_examples
from amph_perception.vision.ros_convert import example_qos, rgb_to_msg, stamp_ns

GRASPS = ('cylindrical', 'spherical', 'hook', 'lateral', 'pinch', 'tripod')


class Log(io.TextIOBase):
    """Thread-safe text sink for the supervisor's prefixed output."""

    def __init__(self):
        self._lock = threading.Lock()
        self._parts = []

    def write(self, text):
        with self._lock:
            self._parts.append(text)
        return len(text)

    def text(self):
        with self._lock:
            return ''.join(self._parts)


@pytest.fixture()
def system(tmp_path):
    dataset = str(tmp_path / 'examples')
    entries = plan('sim', only=['example_collector', 'dataset_recorder'], overrides={
        'dataset_recorder': {'dataset_dir': dataset, 'history_depth': 100},
        'example_collector': {'history_depth': 100}})
    log = Log()
    sup = Supervisor(entries, out=log)
    ctx = Context()
    rclpy.init(context=ctx)
    probe = Node('recorder_restart_probe', context=ctx)
    got = []
    probe.create_subscription(GraspExample, '/grasp/example',
                              lambda m: got.append((stamp_ns(m.header.stamp),
                                                    stamp_ns(m.image.header.stamp))),
                              example_qos(100))   # as the recorder: late matches get it
    image_pub = probe.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    label_pub = probe.create_publisher(GraspLabel, '/grasp/label', QoSProfile(depth=10))
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(probe)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    sup.start_all()
    try:
        yield {'sup': sup, 'log': log, 'probe': probe, 'got': got, 'dataset': dataset,
               'image_pub': image_pub, 'label_pub': label_pub}
    finally:
        sup.stop_all()
        executor.shutdown()
        spinner.join(timeout=5)
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)


def stored(dataset):
    if not os.path.isdir(dataset):
        return []
    return [example_key(e.meta) for e in list_examples(dataset)]


def label_frames(s, start, count):
    """Publish a new frame, then a zero-stamp label for it; wait for each example."""
    rng = np.random.default_rng(start)
    for i in range(start, start + count):
        frame = rgb_to_msg(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
        frame.header.stamp = s['probe'].get_clock().now().to_msg()
        frame.header.frame_id = 'palm_camera'
        sent = len(s['got'])
        label = GraspLabel(grasp=GRASPS[i % 6], source='test')
        for _attempt in range(5):
            drops = no_frame_drops(s['log'])
            for _ in range(3):            # best effort: the newest frame labels the example
                s['image_pub'].publish(frame)
                time.sleep(0.03)
            s['label_pub'].publish(label)
            # The probe sees the collector's subscriptions before the collector has matched
            # the probe's camera publisher: a label the collector dropped for want of any
            # frame (it says so) made no example, so it is sent again with the frame.
            assert wait_until(lambda: len(s['got']) > sent
                              or no_frame_drops(s['log']) > drops, 10.0), (
                f'no example for label {i}: ' + s['log'].text()[-1500:])
            if len(s['got']) > sent:
                break
        assert len(s['got']) > sent, f'no example for label {i}: ' + s['log'].text()[-1500:]
        assert s['got'][-1][1] == stamp_ns(frame.header.stamp)


def no_frame_drops(log):
    return len(re.findall(r'\[example_collector\].*dropped: no camera frame received yet',
                          log.text()))


def recorder_up(s, timeout=60.0):
    """The recorder process runs and is subscribed to /grasp/example (besides the probe)."""
    return wait_until(lambda: s['probe'].count_subscribers('/grasp/example') >= 2
                      and s['sup'].procs['dataset_recorder'].poll() is None, timeout)


def skipped(log):
    return len(re.findall(r'\[dataset_recorder\].*already stored', log.text()))


def test_examples_survive_a_recorder_restart(system):
    s = system
    assert wait_until(lambda: s['label_pub'].get_subscription_count() >= 1
                      and s['image_pub'].get_subscription_count() >= 1, 60.0)
    assert recorder_up(s)
    label_frames(s, 0, 4)
    assert wait_until(lambda: len(stored(s['dataset'])) == 4, 20.0)

    # the recorder dies; examples labelled meanwhile only live in the collector
    os.killpg(s['sup'].procs['dataset_recorder'].pid, signal.SIGKILL)
    assert wait_until(lambda: s['sup'].procs['dataset_recorder'].poll() is not None, 10.0)
    assert wait_until(lambda: s['probe'].count_subscribers('/grasp/example') == 1, 20.0)
    label_frames(s, 4, 5)
    assert len(stored(s['dataset'])) == 4

    s['sup'].start('dataset_recorder')
    assert recorder_up(s)
    assert wait_until(lambda: len(stored(s['dataset'])) == 9, 30.0), stored(s['dataset'])
    assert wait_until(lambda: skipped(s['log']) == 4, 20.0)        # the 4 it had
    keys = stored(s['dataset'])
    assert None not in keys
    assert sorted(keys) == sorted(s['got'])           # every example, each once

    # a clean restart with nothing new: the whole history is re-sent, all of it skipped
    s['sup'].procs['dataset_recorder'].send_signal(signal.SIGINT)
    assert wait_until(lambda: s['sup'].procs['dataset_recorder'].poll() is not None, 15.0)
    s['sup'].start('dataset_recorder')
    assert recorder_up(s)
    assert wait_until(lambda: skipped(s['log']) == 4 + 9, 30.0), s['log'].text()[-2000:]
    assert sorted(stored(s['dataset'])) == sorted(s['got'])
    assert len(s['got']) == 9
