"""Example collector: pairs /grasp/label with the frame of the last grasp decision.

Runs beside the camera. Frames (/camera/image_raw) and predictions (/grasp/prediction) are
buffered by image stamp; a CLOSE on /hand/command is a grasp decision (the hand closes with
the classifier's grasp) and pins the newest predicted frame. A label with a zero stamp then
labels that frame while the decision is recent (decision_window), else the current frame.

/grasp/example is reliable + transient local with a history of `history_depth` examples: a
dataset recorder that restarts receives the ones it missed (and skips those it has).
"""

from amph_common import GRASPS
from amph_common.node_main import run_node
from amph_msgs.msg import GraspExample, GraspLabel, GraspPrediction, HandCommand
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile
from sensor_msgs.msg import Image
from std_msgs.msg import String

from amph_perception.vision.collector import ExampleCollector
from amph_perception.vision.ros_convert import example_qos, msg_to_rgb, stamp_ns


class ExampleCollectorNode(Node):
    """Turn labels into examples on /grasp/example."""

    def __init__(self, **kwargs):
        """Declare parameters and subscribe."""
        super().__init__('example_collector', **kwargs)

        def param(name, default, text):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text)).value
        capacity = param('buffer_frames', 90, 'number of recent frames kept')
        window = param('decision_window', 10.0, 'seconds a grasp decision stays the frame '
                       'that zero-stamp labels refer to')
        tolerance = param('stamp_tolerance', 0.005, 'seconds of slack when a label names '
                          'a frame by stamp')
        depth = int(param('history_depth', 100, 'examples kept (transient local) for a '
                          'dataset recorder that (re)starts late'))
        self.core = ExampleCollector(capacity, window, tolerance)
        self.object_name = ''
        self.sent = 0
        self.rejected = 0  # camera frames not buffered: not an image a store takes
        reliable = QoSProfile(depth=10)
        self.pub = self.create_publisher(GraspExample, '/grasp/example', example_qos(depth))
        self.create_subscription(Image, '/camera/image_raw', self._on_image,
                                 qos_profile_sensor_data)
        self.create_subscription(GraspPrediction, '/grasp/prediction', self._on_prediction,
                                 reliable)
        self.create_subscription(HandCommand, '/hand/command', self._on_command, reliable)
        self.create_subscription(GraspLabel, '/grasp/label', self._on_label, reliable)
        self.create_subscription(
            String, '/sim/object', self._on_object,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _now(self):
        return self.get_clock().now().nanoseconds

    def _on_image(self, msg):
        # A frame no store would take (an unsupported encoding or size) is not buffered, so
        # a label never pairs with it and is lost at the recorder.
        try:
            msg_to_rgb(msg)
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().warning(f'ignoring image: {exc}', throttle_duration_sec=5.0)
            return
        self.core.add_frame(stamp_ns(msg.header.stamp), (msg, self.object_name))

    def _on_prediction(self, msg):
        self.core.add_prediction(stamp_ns(msg.header.stamp), msg)

    def _on_object(self, msg):
        self.object_name = msg.data.strip()

    def _on_command(self, msg):
        if msg.action == HandCommand.CLOSE:
            self.core.mark_decision(self._now())

    def _on_label(self, msg):
        grasp = msg.grasp.strip().lower()
        if grasp not in GRASPS:
            self.get_logger().warning(f'refusing label {msg.grasp!r} from {msg.source!r}: '
                                      f'not one of {", ".join(GRASPS)}')
            return
        try:
            found = self.core.resolve(stamp_ns(msg.header.stamp), self._now())
        except LookupError as exc:
            self.get_logger().warning(f'label {grasp!r} from {msg.source!r} dropped: {exc}')
            return
        image, object_name = found.frame
        out = GraspExample()
        out.header.stamp = self.get_clock().now().to_msg()
        out.header.frame_id = image.header.frame_id
        out.image = image
        out.grasp = grasp
        out.source = msg.source
        out.object_name = object_name
        if found.prediction is not None:
            out.has_prediction = True
            out.prediction = found.prediction
        self.pub.publish(out)
        self.sent += 1
        self.get_logger().info(f'example {grasp} from {msg.source or "?"} on the '
                               f'{found.reason} frame'
                               + (f' ({object_name})' if object_name else ''))


def main(args=None):
    """Run the example collector."""
    return run_node(ExampleCollectorNode, 'example_collector', args=args)
