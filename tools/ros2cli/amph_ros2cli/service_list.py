"""ros2 service list [-t] [-c] [-a]: services of the graph, sorted."""

from amph_ros2cli.graph import add_list_arguments, print_names_and_types


def add_arguments(parser):
    """Arguments of `ros2 service list`."""
    add_list_arguments(parser, 'service')


def main(args):
    """Print one service per line (with its types in brackets for -t)."""
    return print_names_and_types(args, lambda node: node.get_service_names_and_types())
