"""NLU node: /nlu/text and /speech/text in; /nlu/result, /hand/command, /grasp/label out.

Thin wrapper around amph_language.nlu.Understander. Only an understood utterance commands the
hand; a failure is published on /nlu/result alone (with its kind and reason).
"""

from amph_common.node_main import run_node
from amph_msgs.msg import GraspLabel, HandCommand, Understanding
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import String

from amph_language.dcg import DcgModel
from amph_language.nlu import Understander

ACTION_CODES = {
    'open': HandCommand.OPEN,
    'close': HandCommand.CLOSE,
    'grasp': HandCommand.GRASP,
    'stop': HandCommand.STOP,
    'power_down': HandCommand.POWER_DOWN,
}


def to_message(result, stamp=None):
    """Convert an nlu.Understanding to an amph_msgs/Understanding."""
    msg = Understanding()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.text = result.text
    msg.parse = result.parse
    msg.groundings = list(result.groundings)
    msg.action = result.action or ''
    msg.grasp = result.grasp or ''
    msg.correction = bool(result.correction)
    msg.failure = result.failure or ''
    msg.failure_reason = result.failure_reason
    msg.confidence = float(result.confidence)
    msg.runtime_ms = float(result.runtime_ms)
    return msg


class NluNode(Node):
    """Understands text and speech transcripts and commands the hand."""

    def __init__(self, **kwargs):
        """Declare parameters, load the model, create the topics."""
        super().__init__('nlu', **kwargs)
        self.declare_parameter('model', '', ParameterDescriptor(
            description='DCG model JSON file; empty = the shipped data/dcg_model.json'))
        self.declare_parameter('threshold', 0.6, ParameterDescriptor(
            description='root grounding confidence below which an utterance is a '
                        '"grounding" failure (no command)'))
        self.declare_parameter('source', 'nlu', ParameterDescriptor(
            description='source field of the HandCommand and GraspLabel messages'))
        path = self.get_parameter('model').value
        model = DcgModel.load(path or None)
        self.nlu = Understander(model=model,
                                threshold=float(self.get_parameter('threshold').value))
        self.source = self.get_parameter('source').value
        qos = QoSProfile(depth=10)
        self.result_pub = self.create_publisher(Understanding, '/nlu/result', qos)
        self.command_pub = self.create_publisher(HandCommand, '/hand/command', qos)
        self.label_pub = self.create_publisher(GraspLabel, '/grasp/label', qos)
        self.create_subscription(String, '/nlu/text', self._on_text, qos)
        self.create_subscription(String, '/speech/text', self._on_text, qos)
        self.get_logger().info('listening on /nlu/text and /speech/text')

    def _on_text(self, msg):
        result = self.nlu.understand(msg.data)
        self.publish_result(result)

    def publish_result(self, result):
        """Publish the result, and the command and label when understood."""
        stamp = self.get_clock().now().to_msg()
        self.result_pub.publish(to_message(result, stamp))
        if result.action is None:
            self.get_logger().info(f'not understood {result.text[:80]!r}: {result.failure}: '
                                   f'{result.failure_reason}')
            return
        cmd = HandCommand()
        cmd.header.stamp = stamp
        cmd.action = ACTION_CODES[result.action]
        cmd.grasp = result.grasp or ''
        cmd.source = self.source
        self.command_pub.publish(cmd)
        if result.action == 'grasp':
            label = GraspLabel()  # zero stamp: the frame of the latest grasp decision
            label.grasp = result.grasp
            label.source = self.source
            label.correction = bool(result.correction)
            self.label_pub.publish(label)
        self.get_logger().info(f'{result.text[:80]!r} -> {result.action} {cmd.grasp}'
                               f'{" (correction)" if result.correction else ""}')


def main(args=None):
    """Run the node until shut down."""
    return run_node(NluNode, 'nlu_node', args=args)


if __name__ == '__main__':
    main()
