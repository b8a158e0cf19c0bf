"""ros2 topic pub: publish a message from YAML at a rate, N times or once (ros2cli's loop)."""

import time

from amph_ros2cli.graph import add_qos_arguments, apply_qos_arguments, cli_node, SETTLE_TIME
from amph_ros2cli.interfaces import get_message
from amph_ros2cli.yaml_msg import parse_values, set_message_fields


def _nonnegative_int(text):
    value = int(text)
    if value < 0:
        raise ValueError(text)
    return value


def _positive_float(text):
    value = float(text)
    if not value > 0.0:
        raise ValueError(text)
    return value


def add_arguments(parser):
    """Arguments of ros2cli's `ros2 topic pub`."""
    parser.add_argument('topic_name', help="Name of the ROS topic to publish to (e.g. '/chatter')")
    parser.add_argument('message_type', help="Type of the ROS message (e.g. 'std_msgs/String')")
    parser.add_argument('values', nargs='?', default='{}',
                        help='Values to fill the message with in YAML format '
                             '(e.g. "data: Hello World"), otherwise the message will be '
                             'published with default values')
    parser.add_argument('-r', '--rate', metavar='N', type=_positive_float, default=1.0,
                        help='Publishing rate in Hz (default: 1)')
    parser.add_argument('-p', '--print', metavar='N', type=int, default=1,
                        help='Only print every N-th published message (default: 1)')
    group = parser.add_mutually_exclusive_group()
    group.add_argument('-1', '--once', action='store_true', help='Publish one message and exit')
    group.add_argument('-t', '--times', type=_nonnegative_int, default=0,
                       help='Publish this number of times and then exit')
    parser.add_argument('-w', '--wait-matching-subscriptions', type=_nonnegative_int,
                        default=None,
                        help='Wait until finding the specified number of matching '
                             'subscriptions. Defaults to 1 when using "-1"/"--once"/"--times", '
                             'otherwise defaults to 0.')
    parser.add_argument('--max-wait-time-secs', type=_positive_float, default=None,
                        help='Give up waiting for matching subscriptions after this many '
                             'seconds (default: wait forever)')
    parser.add_argument('--keep-alive', metavar='N', type=_positive_float, default=0.1,
                        help='Keep publishing node alive for N seconds after the last msg '
                             '(default: 0.1)')
    parser.add_argument('-n', '--node-name', help='Name of the created publishing node')
    add_qos_arguments(parser, 'publish')


def main(args):
    """Publish until Ctrl-C, or `--times`/`--once` messages."""
    from rclpy.qos import QoSProfile
    times = 1 if args.once else args.times
    wait = args.wait_matching_subscriptions
    if wait is None:
        wait = 1 if times else 0
    msg_type = get_message(args.message_type)
    values = parse_values(args.values)
    msg = msg_type()
    try:
        stamps = set_message_fields(msg, values)
    except Exception as exc:  # noqa: B902 - any bad value is one line for the user
        return f'Failed to populate field: {exc}'
    profile = apply_qos_arguments(QoSProfile(depth=10), args)
    with cli_node(args.node_name) as node:
        pub = node.create_publisher(msg_type, args.topic_name, profile)
        error = _wait_for_subscriptions(pub, wait, args.max_wait_time_secs)
        if error:
            return error
        print('publisher: beginning loop', flush=True)
        count = 0

        def publish():
            nonlocal count
            count += 1
            now = node.get_clock().now().to_msg()
            for setter in stamps:
                setter(now)
            if args.print and count % args.print == 0:
                print(f'publishing #{count}: {msg!r}\n', flush=True)
            pub.publish(msg)

        import rclpy
        publish()
        if times != 1:
            node.create_timer(1.0 / args.rate, publish)
        while times == 0 or count < times:
            rclpy.spin_once(node)
        time.sleep(args.keep_alive)  # let the last message reach the wire
    return 0


def _wait_for_subscriptions(pub, wanted, max_wait, settle=SETTLE_TIME):
    """Wait for `wanted` matching subscriptions, then until their count stops changing.

    ros2cli publishes at the first match. A topic with several subscribers (/hand/command:
    the hand controller and the simulator) then often reached only the one discovered first,
    and a best-effort subscriber that had not yet matched the publisher on its own side
    dropped the message: `--once` lost about one command in five here. So after the first
    match the count must hold still for `settle` s (a discovery period with the workspace's
    Fast DDS profile), at most until `max_wait`. Returns an error line or None.
    """
    start = time.monotonic()
    ticks = 0
    while pub.get_subscription_count() < wanted:
        if max_wait is not None and time.monotonic() - start > max_wait:
            return (f'Timed out waiting for subscriptions: expected {wanted}, '
                    f'found {pub.get_subscription_count()}')
        if ticks % 10 == 0:
            print(f'Waiting for at least {wanted} matching subscription(s)...', flush=True)
        ticks += 1
        time.sleep(0.1)
    if wanted == 0:
        return None
    count, since = pub.get_subscription_count(), time.monotonic()
    while time.monotonic() - since < settle:
        if max_wait is not None and time.monotonic() - start > max_wait:
            break
        time.sleep(0.02)
        now = pub.get_subscription_count()
        if now != count:
            count, since = now, time.monotonic()
    return None
