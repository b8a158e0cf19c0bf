"""ros2 topic echo: print each message as YAML followed by '---', QoS adapted to publishers."""

import sys
import time

from amph_ros2cli.graph import add_qos_arguments, apply_qos_arguments, cli_node
from amph_ros2cli.graph import expand_topic, spin_for, wait_for_topic_type
from amph_ros2cli.interfaces import get_message
from amph_ros2cli.yaml_msg import message_to_yaml

DEFAULT_TRUNCATE_LENGTH = 128
EXPLICIT_TYPE_DISCOVERY_TIME = 1.0   # with TYPE given: only for choosing the QoS
PUBLISHER_DISCOVERY_TIME = 1.0   # a topic's type may be known from a subscriber first
TYPE_DISCOVERY_TIME = 5.0     # no daemon: first contact can take a DDS announcement period


def add_arguments(parser):
    """Arguments of ros2cli's `ros2 topic echo`."""
    parser.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    parser.add_argument('message_type', nargs='?',
                        help="Type of the ROS message (e.g. 'std_msgs/msg/String')")
    parser.add_argument('--once', action='store_true', help='Print the first message received '
                        'and then exit.')
    parser.add_argument('--timeout', metavar='S', type=float, default=None,
                        help='Stop waiting for messages after S seconds')
    parser.add_argument('--full-length', '-f', action='store_true',
                        help='Output all elements for arrays, bytes, and string with a length '
                             "> '--truncate-length', by default they are truncated after "
                             "'--truncate-length' elements with '...'")
    parser.add_argument('--truncate-length', '-l', type=int, default=DEFAULT_TRUNCATE_LENGTH,
                        help='The length to truncate arrays, bytes, and string to '
                             '(default: %(default)s)')
    parser.add_argument('--no-arr', action='store_true', help="Don't print array fields of "
                        'messages')
    parser.add_argument('--no-str', action='store_true', help="Don't print string fields of "
                        'messages')
    parser.add_argument('--flow-style', action='store_true',
                        help='Print collections in the block style (not available in csv '
                             'format)')
    add_qos_arguments(parser, 'subscribe')


def choose_qos(node, topic, args):
    """ros2cli's rule: sensor_data, made reliable / transient local when every publisher is."""
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    from rclpy.qos import qos_profile_sensor_data
    profile = QoSProfile(**{k: getattr(qos_profile_sensor_data, k)
                            for k in ('history', 'depth', 'reliability', 'durability')})
    infos = node.get_publishers_info_by_topic(topic)
    if infos:
        reliable = [i.qos_profile.reliability == QoSReliabilityPolicy.RELIABLE for i in infos]
        latched = [i.qos_profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL
                   for i in infos]
        if any(reliable) and not all(reliable):
            print('Some, but not all, publishers are offering QoSReliabilityPolicy.RELIABLE. '
                  'Falling back to QoSReliabilityPolicy.BEST_EFFORT as it will connect to '
                  'all publishers', file=sys.stderr)
        profile.reliability = (QoSReliabilityPolicy.RELIABLE if all(reliable)
                               else QoSReliabilityPolicy.BEST_EFFORT)
        profile.durability = (QoSDurabilityPolicy.TRANSIENT_LOCAL if all(latched)
                              else QoSDurabilityPolicy.VOLATILE)
    return apply_qos_arguments(profile, args)


def wait_for_publishers(node, topic, timeout):
    """Poll up to `timeout` s until `topic` has a known publisher; return their infos.

    The type of a topic is often known from a subscriber (the simulator's on /hand/status)
    before the publisher was discovered; the QoS chosen then was sensor_data, volatile, and
    `ros2 topic echo /hand/status --once` never printed the latched status (2 runs in 10 here).
    """
    deadline = time.monotonic() + timeout
    while True:
        infos = node.get_publishers_info_by_topic(topic)
        if infos or time.monotonic() >= deadline:
            return infos
        spin_for(node, 0.05)


def main(args):
    """Echo until Ctrl-C, the first message (--once) or --timeout."""
    import rclpy
    with cli_node() as node:
        topic = expand_topic(node, args.topic_name)
        type_name = args.message_type
        if type_name is None:
            wait = TYPE_DISCOVERY_TIME if args.timeout is None else args.timeout
            type_name = wait_for_topic_type(node, topic, wait)
            if type_name is None:
                print(f'WARNING: topic [{topic}] does not appear to be published yet',
                      file=sys.stderr)
                return 'Could not determine the type for the passed topic'
        else:  # a little discovery, so the QoS can match the publishers (latched ones too)
            wait_for_topic_type(node, topic, EXPLICIT_TYPE_DISCOVERY_TIME)
        wait_for_publishers(node, topic, PUBLISHER_DISCOVERY_TIME)
        msg_type = get_message(type_name)
        truncate = None if args.full_length else args.truncate_length
        received = 0

        def callback(msg):
            nonlocal received
            received += 1
            print(message_to_yaml(msg, truncate, args.no_arr, args.no_str, args.flow_style),
                  end='---\n', flush=True)

        node.create_subscription(msg_type, topic, callback, choose_qos(node, topic, args))
        timed_out = False

        def on_timeout():
            nonlocal timed_out
            timed_out = True

        if args.timeout is not None:
            node.create_timer(args.timeout, on_timeout)
        while not timed_out and not (args.once and received):
            rclpy.spin_once(node)
    return 0
