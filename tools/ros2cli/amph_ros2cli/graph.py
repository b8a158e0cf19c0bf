"""The command's own node and graph look-ups (ros2cli's DirectNode, without a daemon)."""

import contextlib
import os
import time

DEFAULT_SPIN_TIME = 3.5      # ros2cli: 0.5 s with its daemon; first contact here can take 3 s
SETTLE_TIME = 0.5            # the graph is complete once it stopped changing this long
HIDDEN_PREFIX = '_'


def add_spin_time(parser):
    """Add ros2cli's --spin-time option (discovery time of the list verbs)."""
    parser.add_argument(
        '--spin-time', type=float, default=DEFAULT_SPIN_TIME,
        help='Spin time in seconds to wait for discovery: at most this long, less once other '
             f'nodes were found and the graph stopped changing for {SETTLE_TIME} s '
             '(default: %(default)s)')


def add_qos_arguments(parser, what):
    """Add ros2cli's --qos-depth/--qos-reliability/--qos-durability options."""
    parser.add_argument('--qos-depth', metavar='N', type=int, default=None,
                        help=f'Queue size setting to {what} with')
    parser.add_argument('--qos-reliability', choices=['reliable', 'best_effort'], default=None,
                        help=f'Quality of service reliability setting to {what} with')
    parser.add_argument('--qos-durability', choices=['volatile', 'transient_local'],
                        default=None,
                        help=f'Quality of service durability setting to {what} with')


def apply_qos_arguments(profile, args):
    """Override fields of `profile` by the --qos-* options that were given."""
    from rclpy.qos import QoSDurabilityPolicy, QoSReliabilityPolicy
    if args.qos_depth is not None:
        profile.depth = args.qos_depth
    if args.qos_reliability is not None:
        profile.reliability = QoSReliabilityPolicy[args.qos_reliability.upper()]
    if args.qos_durability is not None:
        profile.durability = QoSDurabilityPolicy[args.qos_durability.upper()]
    return profile


@contextlib.contextmanager
def cli_node(name=None, spin_time=0.0):
    """Init rclpy, yield a node (hidden unless named), spin `spin_time` s for discovery."""
    import rclpy
    rclpy.init()
    try:
        node = rclpy.create_node(name or f'{HIDDEN_PREFIX}ros2cli_{os.getpid()}',
                                 start_parameter_services=False)
        try:
            discover(node, spin_time)
            yield node
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


def spin_for(node, seconds):
    """Process callbacks (and discovery) for `seconds`."""
    import rclpy
    deadline = time.monotonic() + seconds
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        rclpy.spin_once(node, timeout_sec=min(left, 0.1))


def _graph_snapshot(node):
    return (sorted(node.get_node_names_and_namespaces()),
            sorted(node.get_topic_names_and_types()),
            sorted(node.get_service_names_and_types()))


def discover(node, spin_time):
    """Spin until the graph (with other nodes in it) is stable, at most `spin_time` s."""
    import rclpy
    start = time.monotonic()
    last, changed = None, start
    while True:
        now = time.monotonic()
        if now - start >= spin_time:
            return
        snapshot = _graph_snapshot(node)
        if snapshot != last:
            last, changed = snapshot, now
        # other visible nodes (another ros2 command's hidden node says nothing about the rest)
        others = [name for name, _ in snapshot[0] if not name.startswith(HIDDEN_PREFIX)]
        if others and now - changed >= SETTLE_TIME:
            return
        rclpy.spin_once(node, timeout_sec=0.05)


def add_list_arguments(parser, noun):
    """Arguments shared by `ros2 topic list` and `ros2 service list` (noun: topic/service)."""
    parser.add_argument('-t', '--show-types', action='store_true',
                        help=f'Additionally show the {noun} type')
    parser.add_argument('-c', f'--count-{noun}s', dest='count', action='store_true',
                        help=f'Only display the number of {noun}s discovered')
    parser.add_argument('-a', f'--include-hidden-{noun}s', dest='include_hidden',
                        action='store_true', help=f'Consider hidden {noun}s as well')
    add_spin_time(parser)


def print_names_and_types(args, lookup):
    """Print `lookup(node)`'s (name, types) pairs sorted, filtered and shaped by `args`."""
    with cli_node(spin_time=args.spin_time) as node:
        pairs = sorted(lookup(node))
    pairs = [(n, t) for n, t in pairs if args.include_hidden or not is_hidden(n)]
    if args.count:
        print(len(pairs))
        return 0
    for name, types in pairs:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def is_hidden(name):
    """ros2cli's rule: a name is hidden when one of its tokens starts with '_'."""
    return any(token.startswith(HIDDEN_PREFIX) for token in name.split('/'))


def expand_topic(node, topic):
    """Fully qualified topic name (relative names resolve against the root namespace)."""
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name
    try:
        name = expand_topic_name(topic, node.get_name(), node.get_namespace())
        validate_full_topic_name(name)
    except Exception as exc:  # noqa: B902 - rclpy raises several kinds; one line for all
        raise RuntimeError(str(exc).splitlines()[0]) from None
    return name


def topic_types(node, topic):
    """Types the graph knows for `topic` (may be empty)."""
    for name, types in node.get_topic_names_and_types():
        if name == topic:
            return types
    return []


def wait_for_topic_type(node, topic, timeout):
    """Return the single type of `topic`, polling the graph up to `timeout` s (None: forever)."""
    deadline = None if timeout is None else time.monotonic() + timeout
    while True:
        types = topic_types(node, topic)
        if len(types) > 1:
            raise RuntimeError(f"Cannot echo topic '{topic}', as it contains more than one "
                               f"type: [{', '.join(types)}]")
        if types:
            return types[0]
        if deadline is not None and time.monotonic() >= deadline:
            return None
        spin_for(node, 0.1)
