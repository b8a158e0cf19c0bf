"""Launch the whole AMPH system with `ros2 launch amph_control amph.launch.py` (apt ROS 2).

Reads the same plan as `ros2 run amph_control bringup` (config/system.yaml through
amph_control.system_plan), so the two start the same nodes with the same parameters.
Arguments: mode:=sim|real, gui:=true|false.
"""

from amph_control.system_plan import plan


def node_specs(mode='sim', gui=False):
    """(package, executable, name, params) of every node, from the shared plan."""
    specs = []
    for entry in plan(mode, include_optional={'gui'} if gui else set()):
        specs.append((entry.package, entry.executable, entry.name,
                      list(entry.params_files) + ([entry.parameters] if entry.parameters
                                                  else [])))
    return specs


def generate_launch_description():
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    def make_nodes(context):
        mode = LaunchConfiguration('mode').perform(context)
        gui = LaunchConfiguration('gui').perform(context).lower() in ('1', 'true', 'yes')
        return [Node(package=pkg, executable=exe, name=name, parameters=params,
                     output='screen')
                for pkg, exe, name, params in node_specs(mode, gui)]

    return LaunchDescription([
        DeclareLaunchArgument('mode', default_value='sim', description='sim or real'),
        DeclareLaunchArgument('gui', default_value='false', description='start the GUI'),
        OpaqueFunction(function=make_nodes),
    ])
