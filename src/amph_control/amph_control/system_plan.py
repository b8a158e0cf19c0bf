"""The system plan: which nodes make up AMPH in simulation or on the real hand.

Plain Python (no rclpy, no launch): read config/system.yaml, pick the nodes of a mode, and
turn each into the executable and ROS arguments that start it. The bring-up tool and the
launch file both call plan(), so they start the same nodes with the same parameters.
"""

from dataclasses import dataclass, field
import os

import yaml

MODES = ('sim', 'real')


class PlanError(ValueError):
    """The system file is missing or malformed (one-line message)."""


@dataclass
class NodeEntry:
    """One node of the plan, resolved for a mode."""

    name: str
    package: str
    executable: str
    params_files: list = field(default_factory=list)
    parameters: dict = field(default_factory=dict)
    optional: bool = False

    def ros_args(self):
        """ROS arguments: node name, parameter files, then inline parameter overrides."""
        args = ['--ros-args', '-r', f'__node:={self.name}']
        for path in self.params_files:
            args += ['--params-file', path]
        for key, value in self.parameters.items():
            args += ['-p', f'{key}:={yaml.safe_dump(value, default_flow_style=True).strip()}'
                     .replace('\n...', '')]
        return args


def default_system_file():
    """config/system.yaml in amph_control's share directory, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = os.path.join(get_package_share_directory('amph_control'), 'config',
                            'system.yaml')
        if os.path.exists(path):
            return path
    except Exception:  # not installed: use the source tree
        pass
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        'config', 'system.yaml')


def _share_dir(package):
    try:
        from ament_index_python.packages import get_package_share_directory
        return get_package_share_directory(package)
    except Exception:
        return None


def load_system(path=None):
    """Parse the system file into a list of raw node mappings."""
    return _read_system(path)[0]


def _read_system(path):
    path = path or default_system_file()
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream) or {}
    except OSError as exc:
        raise PlanError(f'cannot read system file {path}: {exc.strerror}') from exc
    except yaml.YAMLError as exc:
        raise PlanError(f'system file {path} is not valid YAML: {exc}') from exc
    nodes = data.get('nodes')
    if not isinstance(nodes, list) or not nodes:
        raise PlanError(f'{path}: expected a non-empty list under "nodes"')
    names = set()
    for entry in nodes:
        for key in ('name', 'package', 'executable'):
            if not isinstance(entry, dict) or not entry.get(key):
                raise PlanError(f'{path}: every node needs {key!r}: {entry!r}')
        if entry['name'] in names:
            raise PlanError(f'{path}: node name {entry["name"]!r} appears twice')
        names.add(entry['name'])
        for mode in entry.get('modes', MODES):
            if mode not in MODES:
                raise PlanError(f'{path}: node {entry["name"]}: unknown mode {mode!r}')
    clocks = data.get('clock') or {}
    if not isinstance(clocks, dict):
        raise PlanError(f'{path}: "clock" must map a mode to a node name')
    for mode, name in clocks.items():
        if mode not in MODES:
            raise PlanError(f'{path}: clock: unknown mode {mode!r}')
        source = next((e for e in nodes if e['name'] == name), None)
        if source is None or mode not in source.get('modes', MODES):
            raise PlanError(f'{path}: clock: {mode}: {name!r} is not a node of that mode')
    return nodes, clocks


def plan(mode='sim', include_optional=(), only=None, overrides=None, path=None,
         share_dir=_share_dir):
    """Return the NodeEntry list for `mode`.

    include_optional: names of optional nodes to start (e.g. {'gui'}); only: restrict to
    these node names; overrides: {node_name: {param: value}} applied last. When the system
    file names a clock node for the mode, it gets publish_clock: true and every other node
    use_sim_time: true (before the node's own parameters, which may say otherwise), unless
    `only` leaves the clock node out.
    """
    if mode not in MODES:
        raise PlanError(f'unknown mode {mode!r}; valid modes: {", ".join(MODES)}')
    overrides = overrides or {}
    entries = []
    known = set()
    nodes, clocks = _read_system(path)
    clock = clocks.get(mode)
    if only is not None and clock not in only:
        clock = None                   # the clock's node is not started: wall clock for all
    for raw in nodes:
        known.add(raw['name'])
        if mode not in raw.get('modes', MODES):
            continue
        if only is not None and raw['name'] not in only:
            continue
        if raw.get('optional') and raw['name'] not in include_optional and not (
                only is not None and raw['name'] in only):
            continue
        params = {}
        if clock:
            params['publish_clock' if raw['name'] == clock else 'use_sim_time'] = True
        inline = raw.get('parameters') or {}
        for key, value in inline.items():
            if key in MODES:
                if key == mode:
                    params.update(value or {})
            else:
                params[key] = value
        params.update(overrides.get(raw['name'], {}))
        files = []
        for rel in raw.get('params', []) or []:
            base = share_dir(raw['package'])
            files.append(os.path.join(base, rel) if base else rel)
        entries.append(NodeEntry(raw['name'], raw['package'], raw['executable'], files,
                                 params, bool(raw.get('optional'))))
    unknown = (set(only or ()) | set(overrides)) - known   # a --param typo was ignored
    if unknown:
        raise PlanError(f'unknown node(s) {", ".join(sorted(unknown))}; '
                        f'valid: {", ".join(sorted(known))}')
    return entries
