"""ros2 param list/get/describe NODE [NAME]: a node's parameters via its parameter services."""

from amph_ros2cli.graph import cli_node

_TYPE_NAMES = {1: 'boolean', 2: 'integer', 3: 'double', 4: 'string', 5: 'byte array',
               6: 'boolean array', 7: 'integer array', 8: 'double array', 9: 'string array'}
_VALUE_LABELS = {1: 'Boolean', 2: 'Integer', 3: 'Double', 4: 'String', 5: 'Byte values',
                 6: 'Boolean values', 7: 'Integer values', 8: 'Double values',
                 9: 'String values'}
_FIELDS = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
           5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
           8: 'double_array_value', 9: 'string_array_value'}


def add_list_arguments(parser):
    """Arguments of `ros2 param list NODE`."""
    parser.add_argument('node_name', help='Name of the ROS node')


def add_get_arguments(parser):
    """Arguments of `ros2 param get NODE NAME`."""
    parser.add_argument('node_name', help='Name of the ROS node')
    parser.add_argument('parameter_name', help='Name of the parameter')
    parser.add_argument('--hide-type', action='store_true',
                        help='Hide the type information')


def add_describe_arguments(parser):
    """Arguments of `ros2 param describe NODE NAME...`."""
    parser.add_argument('node_name', help='Name of the ROS node')
    parser.add_argument('parameter_names', nargs='+', help='Names of the parameters')


def _call(node, srv_name, srv_type, request, timeout=10.0):
    import rclpy
    client = node.create_client(srv_type, srv_name)
    if not client.wait_for_service(timeout_sec=timeout):
        raise RuntimeError(f'Node not found: no service {srv_name}')
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if future.result() is None:
        raise RuntimeError(f'Exception while calling service of node: {future.exception()!r}')
    return future.result()


def _node_name(name):
    return name if name.startswith('/') else '/' + name


def list_main(args):
    """Print the node's parameter names, sorted, two-space indented (as ros2param)."""
    from rcl_interfaces.srv import ListParameters
    with cli_node() as node:
        result = _call(node, f'{_node_name(args.node_name)}/list_parameters', ListParameters,
                       ListParameters.Request())
    for name in sorted(result.result.names):
        print(f'  {name}')
    return 0


def value_text(value):
    """Return (label, text) of an rcl_interfaces/ParameterValue, as `ros2 param get` prints."""
    if value.type not in _FIELDS:
        return None, None
    raw = getattr(value, _FIELDS[value.type])
    if value.type >= 5:
        raw = list(raw)
    return _VALUE_LABELS[value.type], str(raw)


def get_main(args):
    """Print '<Type> value is: <value>' (or only the value with --hide-type)."""
    from rcl_interfaces.srv import GetParameters
    with cli_node() as node:
        result = _call(node, f'{_node_name(args.node_name)}/get_parameters', GetParameters,
                       GetParameters.Request(names=[args.parameter_name]))
    label, text = value_text(result.values[0]) if result.values else (None, None)
    if label is None:
        return 'Parameter not set.'
    print(text if args.hide_type else f'{label} value is: {text}')
    return 0


def describe_main(args):
    """Print name, type, description and constraints of each parameter."""
    from rcl_interfaces.srv import DescribeParameters
    with cli_node() as node:
        result = _call(node, f'{_node_name(args.node_name)}/describe_parameters',
                       DescribeParameters,
                       DescribeParameters.Request(names=list(args.parameter_names)))
    for descriptor in result.descriptors:
        print(f'Parameter name: {descriptor.name}')
        print(f"  Type: {_TYPE_NAMES.get(descriptor.type, 'not set')}")
        if descriptor.description:
            print(f'  Description: {descriptor.description}')
        print('  Constraints:')
        if descriptor.read_only:
            print('    Read only: true')
        if descriptor.dynamic_typing:
            print('    Dynamic typing: true')
        if descriptor.additional_constraints:
            print(f'    Additional constraints: {descriptor.additional_constraints}')
        for bound in list(descriptor.integer_range) + list(descriptor.floating_point_range):
            print(f'    Min value: {bound.from_value}')
            print(f'    Max value: {bound.to_value}')
            if bound.step:
                print(f'    Step: {bound.step}')
    return 0
