"""Dataset recorder: stores every /grasp/example as DIR/<grasp>/<id>.png + JSON sidecar."""

import os

from amph_common.node_main import run_node
from amph_msgs.msg import GraspExample
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import QoSProfile

from amph_perception.vision.dataset import DatasetStore
from amph_perception.vision.ros_convert import store_example

DEFAULT_DIR = os.path.join('~', '.local', 'share', 'amph', 'examples')


class DatasetRecorderNode(Node):
    """Write examples atomically; refuse bad labels and images with one line."""

    def __init__(self, **kwargs):
        """Declare parameters, open the store, subscribe."""
        super().__init__('dataset_recorder', **kwargs)
        folder = self.declare_parameter(
            'dataset_dir', DEFAULT_DIR,
            ParameterDescriptor(description='dataset folder (DIR/<grasp>/<id>.png)')).value
        self.store = DatasetStore(os.path.expanduser(folder))
        self.stored = 0
        # Reliable; a deep history so a burst of examples is not overwritten while the
        # previous ones are being fsynced.
        self.create_subscription(GraspExample, '/grasp/example', self._on_example,
                                 QoSProfile(depth=100))
        self.get_logger().info(f'recording examples into {self.store.root}')

    def _on_example(self, msg):
        try:
            ex = store_example(self.store, msg)
        except (ValueError, OSError) as exc:
            self.get_logger().warning(f'example refused: {exc}')
            return
        self.stored += 1
        self.get_logger().info(f'stored {ex.grasp}/{ex.id}')


def main(args=None):
    """Run the dataset recorder."""
    return run_node(DatasetRecorderNode, 'dataset_recorder', args=args)
