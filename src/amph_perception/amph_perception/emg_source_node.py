"""EMG source node: raw 8-channel sEMG on /emg/raw from a replay, a synthetic band or a Myo.

    ros2 run amph_perception emg_source --ros-args -p source:=replay
        -p script:="rest:2,fist:1.5,rest:2,spread:1.5"   (one line)

Publishes amph_msgs/EmgSamples in chunks of `chunk_size` samples, paced in real time at the
source's rate (200 Hz); the header stamp is the first sample's time and `sequence` the
first sample's index since the start.
"""

import time

from amph_common.node_main import run_node
from amph_msgs.msg import EmgSamples
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.time import Time

from amph_perception.emg.dataset import default_data_dir
from amph_perception.emg.sources import MyoSource, ReplaySource, SyntheticSource

DEFAULT_SCRIPT = 'rest:2,fist:1.5,rest:2,spread:1.5'


def make_source(kind, data_dir, script, repetition, loop, seed, rotation, address,
                report=None):
    """Build the source named `kind` (replay|synthetic|myo); ValueError/RuntimeError if bad."""
    kind = str(kind).strip().lower()
    if kind == 'replay':
        rep = None if int(repetition) < 0 else int(repetition)
        return ReplaySource(data_dir or default_data_dir(), script, repetition=rep, loop=loop)
    if kind == 'synthetic':
        return SyntheticSource(script, seed=seed, rotation=rotation, loop=loop)
    if kind == 'myo':
        return MyoSource(address, report=report)
    raise ValueError(f'unknown source {kind!r}: use replay, synthetic or myo')


class EmgSourceNode(Node):
    """Pace a source in real time and publish its samples in chunks."""

    def __init__(self, **kwargs):
        """Declare parameters, open the source and start the publishing timer."""
        super().__init__('emg_source', **kwargs)

        def param(name, default, text):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text)).value
        kind = param('source', 'replay', 'replay | synthetic | myo')
        data_dir = param('data_dir', '', 'replay: folder of R_<rep>_C_<class>_EMG.csv '
                         '(default $AMPH_DATA/libemg/myo_dataset)')
        script = param('script', DEFAULT_SCRIPT, 'replay/synthetic: gestures and seconds, '
                       'e.g. "rest:2,fist:1.5,rest:2,spread:1.5"')
        repetition = param('repetition', -1, 'replay: repetition to play (-1 = cycle all)')
        loop = param('loop', True, 'replay/synthetic: start the script again at its end')
        seed = param('seed', 0, 'synthetic: random seed')
        rotation = param('rotation', 0, 'synthetic: armband rotation in electrodes')
        address = param('myo_address', '', 'myo: BLE address or empty for the first Myo')
        self.chunk = int(param('chunk_size', 5, 'samples per message (5 = 25 ms at 200 Hz)'))
        self.frame_id = param('frame_id', 'emg_armband', 'frame_id of the messages')
        topic = param('topic', '/emg/raw', 'output topic')
        if self.chunk < 1:
            self.get_logger().error(f'chunk_size must be >= 1 (got {self.chunk}); using 5')
            self.chunk = 5
        self.pub = self.create_publisher(EmgSamples, topic, qos_profile_sensor_data)
        self.source = None
        try:
            self.source = make_source(kind, data_dir, script, repetition, loop, seed,
                                      rotation, address, report=self._report)
        except (ValueError, RuntimeError) as exc:
            self.get_logger().error(f'emg source: {exc}')
            return
        self.rate = self.source.sample_rate_hz
        self.sent = 0
        self._t0 = None
        self._t0_stamp = None
        self.timer = self.create_timer(1.0 / self.rate, self._tick)   # chunks go out on time
        self.get_logger().info(f'{kind} EMG source on {topic}: {self.rate:g} Hz, '
                               f'{self.chunk} samples per message')

    def _report(self, kind, text):
        self.get_logger().warning(f'{kind}: {text}', throttle_duration_sec=5.0)

    def _tick(self):
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = now
            self._t0_stamp = self.get_clock().now().nanoseconds
        if isinstance(self.source, MyoSource):
            rows = self.source.read(1 << 16)
            for i in range(0, len(rows), self.chunk):
                self._publish(rows[i:i + self.chunk])
            return
        due = int((now - self._t0) * self.rate) - self.sent
        while due >= self.chunk:
            rows = self.source.read(self.chunk)
            if len(rows) == 0:
                if self.source.finished:
                    self.get_logger().info('script finished', once=True)
                return
            self._publish(rows)
            due -= len(rows)

    def _publish(self, rows):
        rows = np.asarray(rows, dtype=np.float32)
        msg = EmgSamples()
        ns = self._t0_stamp + int(round(self.sent * 1e9 / self.rate))
        msg.header.stamp = Time(nanoseconds=ns).to_msg()
        msg.header.frame_id = self.frame_id
        msg.sequence = self.sent
        msg.sample_rate_hz = float(self.rate)
        msg.channel_count = rows.shape[1]
        msg.data = rows.ravel().tolist()
        self.pub.publish(msg)
        self.sent += len(rows)

    def destroy_node(self):
        """Release the source."""
        if self.source is not None:
            self.source.close()
        super().destroy_node()


def main(args=None):
    """Run the node until shut down."""
    return run_node(EmgSourceNode, 'emg_source', args=args)
