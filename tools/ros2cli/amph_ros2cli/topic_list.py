"""ros2 topic list [-t] [-c] [-a]: topics of the graph, sorted, as ros2cli prints them."""

from amph_ros2cli.graph import add_list_arguments, print_names_and_types


def add_arguments(parser):
    """Arguments of `ros2 topic list`."""
    add_list_arguments(parser, 'topic')


def main(args):
    """Print one topic per line (with its types in brackets for -t)."""
    return print_names_and_types(args, lambda node: node.get_topic_names_and_types())
