"""The `ros2` entry point: ros2cli's command/verb layout for the verbs this workspace uses."""

import argparse
import importlib
import signal
import sys

VERBS = {
    'run': ('run', 'Run a package specific executable'),
    'topic': {
        'list': ('topic_list', 'Output a list of available topics'),
        'pub': ('topic_pub', 'Publish a message to a topic'),
        'echo': ('topic_echo', 'Output messages from a topic'),
        'hz': ('topic_hz', 'Print the average publishing rate to screen'),
    },
    'service': {
        'list': ('service_list', 'Output a list of available services'),
        'call': ('service_call', 'Call a service'),
    },
    'node': {'list': ('node_list', 'Output a list of available nodes')},
    'param': {
        'list': ('param:list', 'Output a list of available parameters'),
        'get': ('param:get', 'Get parameter'),
        'describe': ('param:describe', 'Show descriptive information about declared '
                     'parameters'),
    },
    'interface': {'show': ('interface_show', 'Output the interface definition')},
}
COMMAND_HELP = {
    'topic': 'Various topic related sub-commands',
    'service': 'Various service related sub-commands',
    'node': 'Various node related sub-commands',
    'param': 'Various param related sub-commands',
    'interface': 'Show information about ROS interfaces',
}


def _add_verb(subparsers, name, spec):
    module_name, help_text = spec
    module_name, _, prefix = module_name.partition(':')   # 'param:get': param.get_main
    module = importlib.import_module(f'amph_ros2cli.{module_name}')
    parser = subparsers.add_parser(name, help=help_text, description=help_text)
    getattr(module, f'add_{prefix}_arguments' if prefix else 'add_arguments')(parser)
    parser.set_defaults(_main=getattr(module, f'{prefix}_main' if prefix else 'main'))
    return parser


def build_parser():
    """Build the whole command line of `ros2`."""
    parser = argparse.ArgumentParser(
        prog='ros2', description='ros2 is an extensible command-line tool for ROS 2.')
    commands = parser.add_subparsers(title='Commands', metavar='Call `ros2 <command> -h` '
                                     'for more detailed usage.')
    for command, spec in VERBS.items():
        if isinstance(spec, tuple):
            _add_verb(commands, command, spec)
            continue
        sub = commands.add_parser(command, help=COMMAND_HELP[command],
                                  description=COMMAND_HELP[command])
        sub.set_defaults(_parser=sub)
        verbs = sub.add_subparsers(title='Commands', metavar=f'Call `ros2 {command} <command> '
                                   '-h` for more detailed usage.')
        for verb, verb_spec in spec.items():
            _add_verb(verbs, verb, verb_spec)
    return parser


def main(argv=None):
    """Run one verb; its return value is the exit status (a string: one line on stderr)."""
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    verb_main = getattr(args, '_main', None)
    if verb_main is None:
        getattr(args, '_parser', parser).print_help()
        return 0
    try:
        rc = verb_main(args)
    except KeyboardInterrupt:
        rc = signal.SIGINT
    except (RuntimeError, ValueError, LookupError) as exc:
        rc = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    except Exception as exc:  # noqa: B902 - e.g. rclpy's ExternalShutdownException on Ctrl-C
        if type(exc).__name__ != 'ExternalShutdownException':
            raise
        rc = signal.SIGINT
    if isinstance(rc, str):
        print(rc, file=sys.stderr)
        return 1
    return int(rc)


if __name__ == '__main__':
    sys.exit(main())
