"""Dataset recorder: stores every /grasp/example as DIR/<grasp>/<id>.png + JSON sidecar.

    ros2 run amph_perception dataset_recorder --ros-args -p dataset_dir:=~/amph/examples

Subscribes reliable + transient local: the example collector keeps its last examples
(history_depth) and hands them to a recorder that (re)starts, so examples published while
the recorder was down are not lost. Examples already on disk (same example stamp and image
stamp, read from the sidecars at start) are skipped, so a restart stores nothing twice.
"""

import os

from amph_common.node_main import run_node
from amph_msgs.msg import GraspExample
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from amph_perception.vision.dataset import DatasetStore, example_key
from amph_perception.vision.ros_convert import example_meta, stamp_ns, store_example

DEFAULT_DIR = os.path.join('~', '.local', 'share', 'amph', 'examples')


class DatasetRecorderNode(Node):
    """Write examples atomically; refuse bad labels and images with one line."""

    def __init__(self, **kwargs):
        """Declare parameters, open the store, subscribe."""
        super().__init__('dataset_recorder', **kwargs)
        folder = self.declare_parameter(
            'dataset_dir', DEFAULT_DIR,
            ParameterDescriptor(description='dataset folder (DIR/<grasp>/<id>.png)')).value
        depth = int(self.declare_parameter(
            'history_depth', 100, ParameterDescriptor(
                description='examples queued (and, transient local, taken from the '
                            "collector's history on start)")).value)
        self.store = DatasetStore(os.path.expanduser(folder))
        self.known = self.store.stored_keys()
        self.stored = 0
        self.duplicates = 0
        # Reliable and transient local: a restarted recorder receives the examples the
        # collector published while it was down; a deep queue so a burst is not
        # overwritten while the previous ones are being fsynced.
        qos = QoSProfile(depth=max(1, depth), reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(GraspExample, '/grasp/example', self._on_example, qos)
        self.get_logger().info(f'recording examples into {self.store.root} '
                               f'({len(self.known)} there already)')

    def _on_example(self, msg):
        key = example_key({'example_stamp_ns': stamp_ns(msg.header.stamp),
                           'image_stamp_ns': stamp_ns(msg.image.header.stamp)})
        if key is not None and key in self.known:
            self.duplicates += 1
            self.get_logger().info(f'example {msg.grasp}@{key[0]} already stored: skipped')
            return
        try:
            ex = store_example(self.store, msg)
        except (ValueError, OSError) as exc:
            self.get_logger().warning(f'example refused: {exc}')
            return
        if key is None:
            key = example_key(example_meta(msg))
        if key is not None:
            self.known.add(key)
        self.stored += 1
        self.get_logger().info(f'stored {ex.grasp}/{ex.id}')


def main(args=None):
    """Run the dataset recorder."""
    return run_node(DatasetRecorderNode, 'dataset_recorder', args=args)
