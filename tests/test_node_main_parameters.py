"""run_node: a parameter of the wrong type is one line on stderr and exit status 1."""

from amph_common.node_main import run_node
from rclpy.node import Node


class Rated(Node):
    """A node with one double parameter, as every AMPH node declares its rates."""

    def __init__(self):
        """Declare rate_hz (a double)."""
        super().__init__('rated_test_node')
        self.declare_parameter('rate_hz', 50.0)


def test_an_integer_for_a_double_is_one_line(capsys):
    for value in ('15', 'abc'):
        code = run_node(Rated, 'rated_test_node',
                        args=['prog', '--ros-args', '-p', f'rate_hz:={value}'])
        printed = capsys.readouterr().err.strip()
        assert code == 1                       # was an InvalidParameterTypeException traceback
        assert printed.startswith('rated_test_node: Trying to set parameter')
        assert "'rate_hz'" in printed and '\n' not in printed
