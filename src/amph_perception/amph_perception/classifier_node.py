"""Grasp classifier node: /camera/image_raw -> /grasp/prediction, hot-swapping /grasp/model."""

from amph_common import GRASPS
from amph_common.node_main import run_node
from amph_msgs.msg import GraspModel, GraspPrediction
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data, ReliabilityPolicy
from sensor_msgs.msg import Image

from amph_perception.vision.classifier import GraspClassifier
from amph_perception.vision.model_io import load_model_file
from amph_perception.vision.ros_convert import msg_to_rgb

MODEL_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       reliability=ReliabilityPolicy.RELIABLE)


class ClassifierNode(Node):
    """Classify every camera frame with the current model; swap models without a gap."""

    def __init__(self, **kwargs):
        """Declare parameters, load the initial model if given, subscribe."""
        super().__init__('classifier_node', **kwargs)

        def param(name, default, text):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text)).value
        model_path = param('model_path', '', 'initial model file (safetensors); empty = '
                           'wait for /grasp/model')
        self.warn_period = float(param('warn_period', 5.0,
                                       'seconds between repeated warnings about a stream'))
        image_topic = param('image_topic', '/camera/image_raw', 'input image topic')
        self.classifier = None
        self.classified = 0
        self.rejected = 0
        if model_path:
            try:
                model, info = load_model_file(model_path)
                self.classifier = GraspClassifier(model, info.architecture,
                                                  info.version or 'file', info.calibrated)
                self.get_logger().info(f'loaded model {self.classifier.describe()} '
                                       f'from {model_path}')
            except ValueError as exc:
                self.get_logger().error(f'{exc}; waiting for /grasp/model')
        self.pub = self.create_publisher(GraspPrediction, '/grasp/prediction',
                                         QoSProfile(depth=10))
        # Models are decoded in their own callback group: frames keep being classified
        # with the old model until the new one is ready, then one reference swap.
        self.create_subscription(GraspModel, '/grasp/model', self._on_model, MODEL_QOS,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self.create_subscription(Image, image_topic, self._on_image, qos_profile_sensor_data,
                                 callback_group=MutuallyExclusiveCallbackGroup())

    def _on_model(self, msg):
        try:
            if msg.architecture and msg.class_names and list(msg.class_names) != list(GRASPS):
                raise ValueError(f'model classes {list(msg.class_names)} are not the six grasps')
            new = GraspClassifier.from_bytes(bytes(msg.weights), version=msg.version or None)
            if msg.architecture and msg.architecture != new.architecture:
                raise ValueError(f'message says {msg.architecture!r} but weights are '
                                 f'{new.architecture!r}')
        except ValueError as exc:
            self.get_logger().error(f'rejected model {msg.version!r}: {exc}; keeping '
                                    f'{self.classifier.version if self.classifier else "none"}')
            return
        self.classifier = new
        self.get_logger().info(f'now using model {new.describe()}')

    def _on_image(self, msg):
        clf = self.classifier
        if clf is None:
            self.get_logger().warning('no grasp model yet (waiting for /grasp/model)',
                                      throttle_duration_sec=self.warn_period)
            return
        try:
            rgb = msg_to_rgb(msg)
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().warning(f'ignoring image: {exc}',
                                      throttle_duration_sec=self.warn_period)
            return
        pred = clf.predict(rgb)
        out = GraspPrediction()
        out.header = msg.header
        out.grasp_id = pred.index
        out.grasp = pred.grasp
        out.posteriors = [float(p) for p in pred.posteriors]
        out.model_version = clf.version
        out.inference_ms = float(pred.inference_ms)
        self.pub.publish(out)
        self.classified += 1


def main(args=None):
    """Run the classifier node (two threads: frames and model swaps)."""
    import torch
    torch.set_num_threads(1)
    return run_node(ClassifierNode, 'classifier_node', threads=2, args=args)
