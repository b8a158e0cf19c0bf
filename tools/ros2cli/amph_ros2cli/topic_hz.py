"""ros2 topic hz TOPIC: average rate, min/max/std dev of the periods, once a second."""

import math
import sys
import time

from amph_ros2cli.graph import cli_node, expand_topic, spin_for, topic_types
from amph_ros2cli.graph import wait_for_topic_type
from amph_ros2cli.interfaces import get_message

DEFAULT_WINDOW_SIZE = 10000
TYPE_DISCOVERY_TIME = 5.0     # no daemon: first contact can take a DDS announcement period


def add_arguments(parser):
    """Arguments of ros2cli's `ros2 topic hz`."""
    parser.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    parser.add_argument('-w', '--window', metavar='WINDOW', type=int, default=DEFAULT_WINDOW_SIZE,
                        help='window size, in # of messages, for calculating rate '
                             '(default: %(default)s)')


class RateStats:
    """Arrival times of the last `window` messages and their statistics (ros2cli's ROSTopicHz)."""

    def __init__(self, window):
        self.window = window
        self.deltas = []
        self.last = None
        self.last_printed = None

    def add(self, stamp):
        """Record one arrival at `stamp` seconds."""
        if self.last is not None:
            self.deltas.append(stamp - self.last)
            del self.deltas[:-self.window]
        self.last = stamp

    def report(self):
        """Return the report lines, or None when nothing new arrived since the last one."""
        if not self.deltas or self.last == self.last_printed:
            return None
        self.last_printed = self.last
        n = len(self.deltas)
        mean = sum(self.deltas) / n
        rate = 1.0 / mean if mean > 0.0 else 0.0
        std_dev = math.sqrt(sum((d - mean) ** 2 for d in self.deltas) / n)
        return ('average rate: %.3f\n\tmin: %.3fs max: %.3fs std dev: %.5fs window: %s'
                % (rate, min(self.deltas), max(self.deltas), std_dev, n + 1))


def main(args):
    """Subscribe (without deserialising) and print the rate every second until Ctrl-C."""
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    with cli_node() as node:
        topic = expand_topic(node, args.topic_name)
        found = wait_for_topic_type(node, topic, TYPE_DISCOVERY_TIME)
        types = [found] if found else []
        if not types:
            print(f'WARNING: topic [{topic}] does not appear to be published yet',
                  file=sys.stderr, flush=True)
            while not types:
                spin_for(node, 0.1)
                types = topic_types(node, topic)
        stats = RateStats(args.window)
        node.create_subscription(get_message(types[0]), topic,
                                 lambda _: stats.add(time.monotonic()),
                                 qos_profile_sensor_data, raw=True)

        def report():
            text = stats.report()
            if text:
                print(text, flush=True)

        node.create_timer(1.0, report)
        while True:
            rclpy.spin_once(node)
