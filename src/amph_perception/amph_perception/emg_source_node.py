"""EMG source node: raw 8-channel sEMG on /emg/raw from a replay, a synthetic band or a Myo.

    ros2 run amph_perception emg_source --ros-args -p source:=replay
        -p script:="rest:2,fist:1.5,rest:2,spread:1.5"   (one line)

Publishes amph_msgs/EmgSamples in chunks of `chunk_size` samples (default 2, what a Myo
armband sends per BLE notification: one message every 10 ms at 200 Hz), paced in real time
at the source's rate by a thread of its own: a chunk leaves as soon as its last sample's time
has come, never before. When the thread wakes late (its process stalled), the chunks due by
then leave together in one message (at most a second of samples each), so a stall never
becomes a burst of messages that overflows a subscriber's queue (100 messages, one second of
2-sample chunks) and loses samples. The header stamp is the first sample's time and
`sequence` the first sample's index since the start. A Myo's packets are published as they
arrive.
"""

import threading
import time

from amph_common.node_main import run_node
from amph_msgs.msg import EmgSamples
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.time import Time

from amph_perception.emg.dataset import default_data_dir
from amph_perception.emg.ros_convert import stream_qos
from amph_perception.emg.sources import (ChunkPacer, MYO_SAMPLES_PER_PACKET, MyoSource,
                                         ReplaySource, SyntheticSource)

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
        """Declare parameters, open the source and start the pacing thread."""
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
        self.chunk = int(param('chunk_size', MYO_SAMPLES_PER_PACKET,
                               'samples per message; 2 = a Myo BLE notification (10 ms at '
                               '200 Hz); a chunk leaves at its last sample\'s time'))
        self.frame_id = param('frame_id', 'emg_armband', 'frame_id of the messages')
        topic = param('topic', '/emg/raw', 'output topic')
        if self.chunk < 1:
            self.get_logger().error(f'chunk_size must be >= 1 (got {self.chunk}); using '
                                    f'{MYO_SAMPLES_PER_PACKET}')
            self.chunk = MYO_SAMPLES_PER_PACKET
        self.pub = self.create_publisher(EmgSamples, topic, stream_qos())
        self.source = None
        try:
            self.source = make_source(kind, data_dir, script, repetition, loop, seed,
                                      rotation, address, report=self._report)
        except (ValueError, RuntimeError) as exc:
            self.get_logger().error(f'emg source: {exc}')
            return
        self.rate = self.source.sample_rate_hz
        self.sent = 0
        self._t0_stamp = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='emg_pacing', daemon=True)
        self._thread.start()
        self.get_logger().info(f'{kind} EMG source on {topic}: {self.rate:g} Hz, '
                               f'{self.chunk} samples per message')

    def _report(self, kind, text):
        self.get_logger().warning(f'{kind}: {text}', throttle_duration_sec=5.0)

    def _run(self):
        """Pacing thread: publish each chunk at its last sample's time (or a Myo's packets)."""
        self._t0_stamp = self.get_clock().now().nanoseconds
        pacer = ChunkPacer(self.rate, self.chunk, t0=time.monotonic())
        try:
            while not self._stop.is_set():
                if isinstance(self.source, MyoSource):
                    if self.source.wait(0.1):
                        rows = self.source.read(1 << 16)
                        for i in range(0, len(rows), self.chunk):
                            self._publish(rows[i:i + self.chunk])
                    continue
                wait = pacer.ready_at(self.sent) - time.monotonic()
                if wait > 0:
                    self._stop.wait(wait)
                    continue
                rows = self.source.read(pacer.due(self.sent, time.monotonic(), self.rate))
                if len(rows):
                    self._publish(rows)
                elif self.source.finished:
                    self.get_logger().info('script finished')
                    return
        except Exception as exc:  # noqa: BLE001 - shutdown while publishing ends the thread
            if not self._stop.is_set() and self.context.ok():
                self.get_logger().error(f'emg source stopped: {type(exc).__name__}: {exc}')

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
        """Stop the pacing thread and release the source."""
        if self.source is not None:
            if hasattr(self, '_stop'):
                self._stop.set()
                self._thread.join(timeout=2.0)
            self.source.close()
        super().destroy_node()


def main(args=None):
    """Run the node until shut down."""
    return run_node(EmgSourceNode, 'emg_source', args=args)
