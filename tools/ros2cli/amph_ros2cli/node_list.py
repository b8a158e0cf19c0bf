"""ros2 node list [-a] [-c]: fully qualified node names, sorted."""

import sys

from amph_ros2cli.graph import add_spin_time, cli_node, is_hidden


def add_arguments(parser):
    """Arguments of `ros2 node list`."""
    parser.add_argument('-a', '--all', action='store_true',
                        help='Display all nodes even hidden ones')
    parser.add_argument('-c', '--count-nodes', action='store_true',
                        help='Only display the number of nodes discovered')
    add_spin_time(parser)


def main(args):
    """Print one node per line; warn (like ros2cli) when two nodes share a name."""
    with cli_node(spin_time=args.spin_time) as node:
        own = node.get_fully_qualified_name()
        pairs = node.get_node_names_and_namespaces()
    names = sorted(ns.rstrip('/') + '/' + name for name, ns in pairs)
    names = [n for n in names if n != own and (args.all or not is_hidden(n))]
    if args.count_nodes:
        print(len(names))
        return 0
    if len(set(names)) != len(names):
        print('WARNING: Be aware that there are nodes in the graph that share an exact name, '
              'which can have unintended side effects.', file=sys.stderr)
    for name in names:
        print(name)
    return 0
