"""ros2 service call SRV TYPE 'YAML': print the request, wait for the service, print the reply."""

import time

from amph_ros2cli.graph import cli_node
from amph_ros2cli.interfaces import get_service
from amph_ros2cli.yaml_msg import parse_values, set_message_fields


def _positive_float(text):
    value = float(text)
    if not value > 0.0:
        raise ValueError(text)
    return value


def add_arguments(parser):
    """Arguments of ros2cli's `ros2 service call`."""
    parser.add_argument('service_name', help="Name of the ROS service to call to (e.g. "
                        "'/add_two_ints')")
    parser.add_argument('service_type', help="Type of the ROS service (e.g. "
                        "'std_srvs/srv/Empty')")
    parser.add_argument('values', nargs='?', default='{}',
                        help='Values to fill the service request with in YAML format '
                             '(e.g. "{a: 1, b: 2}"), otherwise the service request will be '
                             'published with default values')
    parser.add_argument('-r', '--rate', metavar='N', type=_positive_float,
                        help='Repeat the call at a specific rate in Hz')


def main(args):
    """Call once (or at --rate until Ctrl-C); a failed call is one line and exit 1."""
    import rclpy
    srv_type = get_service(args.service_type)
    values = parse_values(args.values)
    request = srv_type.Request()
    try:
        stamps = set_message_fields(request, values)
    except Exception as exc:  # noqa: B902 - any bad value is one line for the user
        return f'Failed to populate field: {exc}'
    with cli_node() as node:
        client = node.create_client(srv_type, args.service_name)
        if not client.service_is_ready():
            print('waiting for service to become available...', flush=True)
            while not client.wait_for_service(timeout_sec=1.0):
                pass
        period = None if args.rate is None else 1.0 / args.rate
        while True:
            now = node.get_clock().now().to_msg()
            for setter in stamps:
                setter(now)
            print(f'requester: making request: {request!r}\n', flush=True)
            started = time.monotonic()
            future = client.call_async(request)
            rclpy.spin_until_future_complete(node, future)
            if future.result() is None:
                return f'Exception while calling service: {future.exception()!r}'
            print(f'response:\n{future.result()!r}\n', flush=True)
            if period is None:
                return 0
            time.sleep(max(0.0, started + period - time.monotonic()))
