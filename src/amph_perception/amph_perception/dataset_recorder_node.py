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

from amph_perception.vision.dataset import DatasetStore
from amph_perception.vision.ros_convert import example_qos, ExampleIntake, log_intake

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
        self.intake = ExampleIntake(DatasetStore(os.path.expanduser(folder)))
        # Reliable and transient local: a restarted recorder receives the examples the
        # collector published while it was down; a deep queue so a burst is not
        # overwritten while the previous ones are being fsynced.
        self.create_subscription(GraspExample, '/grasp/example', self._on_example,
                                 example_qos(depth))
        self.get_logger().info(f'recording examples into {self.intake.store.root} '
                               f'({len(self.intake.known)} there already)')

    @property
    def stored(self):
        """Examples stored since start."""
        return self.intake.stored

    @property
    def duplicates(self):
        """Re-sent examples skipped since start."""
        return self.intake.duplicates

    def _on_example(self, msg):
        log_intake(self.get_logger(), *self.intake.take(msg))


def main(args=None):
    """Run the dataset recorder."""
    return run_node(DatasetRecorderNode, 'dataset_recorder', args=args)
