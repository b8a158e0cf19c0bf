"""ros2 topic list [-t] [-c] [-a]: topics of the graph, sorted, as ros2cli prints them."""

from amph_ros2cli.graph import add_spin_time, cli_node, is_hidden


def add_arguments(parser):
    """Arguments of `ros2 topic list`."""
    parser.add_argument('-t', '--show-types', action='store_true',
                        help='Additionally show the topic type')
    parser.add_argument('-c', '--count-topics', action='store_true',
                        help='Only display the number of topics discovered')
    parser.add_argument('-a', '--include-hidden-topics', action='store_true',
                        help='Consider hidden topics as well')
    add_spin_time(parser)


def main(args):
    """Print one topic per line (with its types in brackets for -t)."""
    with cli_node(spin_time=args.spin_time) as node:
        topics = sorted(node.get_topic_names_and_types())
    topics = [(n, t) for n, t in topics if args.include_hidden_topics or not is_hidden(n)]
    if args.count_topics:
        print(len(topics))
        return 0
    for name, types in topics:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0
