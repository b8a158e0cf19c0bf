"""ros2 service list [-t] [-c] [-a]: services of the graph, sorted."""

from amph_ros2cli.graph import add_spin_time, cli_node, is_hidden


def add_arguments(parser):
    """Arguments of `ros2 service list`."""
    parser.add_argument('-t', '--show-types', action='store_true',
                        help='Additionally show the service type')
    parser.add_argument('-c', '--count-services', action='store_true',
                        help='Only display the number of services discovered')
    parser.add_argument('-a', '--include-hidden-services', action='store_true',
                        help='Consider hidden services as well')
    add_spin_time(parser)


def main(args):
    """Print one service per line (with its types in brackets for -t)."""
    with cli_node(spin_time=args.spin_time) as node:
        services = sorted(node.get_service_names_and_types())
    services = [(n, t) for n, t in services
                if args.include_hidden_services or not is_hidden(n)]
    if args.count_services:
        print(len(services))
        return 0
    for name, types in services:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0
