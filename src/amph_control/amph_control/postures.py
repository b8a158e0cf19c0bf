"""Grasp postures: the YAML table of six motor targets and a speed per grasp (and open).

Plain Python, no rclpy. The table ships as share/amph_control/config/postures.yaml; the
simulator's grasp trials and the hand controller both read it through load_postures().

A grasp executes as a sequence (the table's `sequence` entry, GraspSequence): first the
pre-shape motors (the thumb rotation: opposition) move to the grasp's values while the
other motors stay where they are, then, once those are measured within `tolerance_rad` of
their targets (or `timeout_s` after their setpoints got there), every motor ramps to the
posture. The hand controller runs it; the simulator's grasp trials run the controller.
"""

from dataclasses import dataclass
import math
import os

import yaml

from amph_common import GRASPS

#: Motor order of every target vector, setpoint and motor state.
MOTOR_NAMES = ('thumb_flex', 'index_flex', 'middle_flex', 'ring_flex', 'little_flex',
               'thumb_rotation')
OPEN = 'open'


class PostureError(ValueError):
    """The posture table is missing, malformed or out of limits (one-line message)."""


@dataclass(frozen=True)
class Posture:
    """Six motor targets (rad, MOTOR_NAMES order) and the ramp speed (rad/s)."""

    name: str
    targets: tuple
    speed: float


@dataclass(frozen=True)
class GraspSequence:
    """How a grasp is executed: pre-shape motors first, then the whole posture."""

    preshape: tuple = ('thumb_rotation',)
    tolerance_rad: float = 0.1
    timeout_s: float = 0.5

    def phases(self, start, targets):
        """Return the target vectors to ramp through, in order, from setpoints `start`.

        The pre-shape phase (the pre-shape motors at their targets, the others where they
        are) is left out when the pre-shape motors are already within tolerance.
        """
        targets = tuple(targets)
        moved = [MOTOR_NAMES.index(m) for m in self.preshape]
        if all(abs(start[i] - targets[i]) <= self.tolerance_rad for i in moved):
            return [targets]
        first = tuple(targets[i] if i in moved else float(start[i])
                      for i in range(len(MOTOR_NAMES)))
        return [first, targets]

    def preshaped(self, measured, targets):
        """Return True when the measured pre-shape motors are within tolerance."""
        return all(abs(measured[i] - targets[i]) <= self.tolerance_rad
                   for i in (MOTOR_NAMES.index(m) for m in self.preshape))


class PostureTable:
    """The validated table: every grasp and `open` present, targets within limits."""

    def __init__(self, postures, limits, sequence=None):
        self.postures = dict(postures)
        self.limits = dict(limits)
        self.sequence = sequence or GraspSequence()

    def __getitem__(self, name):
        key = str(name).strip().lower()
        if key not in self.postures:
            raise KeyError(f'unknown posture {name!r}; valid: {", ".join(self.postures)}')
        return self.postures[key]

    def __contains__(self, name):
        return str(name).strip().lower() in self.postures

    def names(self):
        """Return every posture name: open, the grasps and any extra."""
        return tuple(self.postures)

    def clamp(self, targets):
        """Clamp a target vector to the motor limits (NaN raises ValueError)."""
        out = []
        for motor, value in zip(MOTOR_NAMES, targets):
            if not math.isfinite(value):
                raise ValueError(f'target for {motor} is not finite: {value!r}')
            low, high = self.limits[motor]
            out.append(min(high, max(low, float(value))))
        return tuple(out)


def default_path():
    """Path of the installed table (share/amph_control/config), or the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = os.path.join(get_package_share_directory('amph_control'), 'config',
                            'postures.yaml')
        if os.path.exists(path):
            return path
    except Exception:  # not installed through colcon: fall back to the source tree
        pass
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        'config', 'postures.yaml')


def load_postures(path=None):
    """Load and validate the posture table; PostureError with a one-line reason."""
    path = path or default_path()
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except OSError as exc:
        raise PostureError(f'cannot read posture table {path}: {exc.strerror}') from exc
    except yaml.YAMLError as exc:
        raise PostureError(f'posture table {path} is not valid YAML: {exc}') from exc
    return parse_postures(data, source=path)


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def parse_postures(data, source='<table>'):
    """Validate a posture table already parsed from YAML."""
    if not isinstance(data, dict):
        raise PostureError(f'{source}: expected a mapping with motors, limits, postures')
    motors = data.get('motors')
    if not isinstance(motors, (list, tuple)) or tuple(motors) != MOTOR_NAMES:
        raise PostureError(f'{source}: motors must be {list(MOTOR_NAMES)}')
    if not isinstance(data.get('limits'), dict):
        raise PostureError(f'{source}: limits must map each motor to [low, high]')
    limits = {}
    for motor in MOTOR_NAMES:
        pair = data['limits'].get(motor)
        if (not isinstance(pair, (list, tuple)) or len(pair) != 2
                or not all(_is_number(v) and math.isfinite(v) for v in pair)
                or pair[0] >= pair[1]):
            raise PostureError(f'{source}: limits.{motor} must be [low, high] with low < high')
        limits[motor] = (float(pair[0]), float(pair[1]))
    postures = {}
    raw = data.get('postures') or {}
    if not isinstance(raw, dict):
        raise PostureError(f'{source}: postures must be a mapping of name -> targets, speed')
    for name in (OPEN,) + GRASPS:
        if name not in raw:
            raise PostureError(f'{source}: posture {name!r} is missing')
    for name, entry in raw.items():
        if not isinstance(entry, dict):
            raise PostureError(f'{source}: posture {name!r} must be a mapping with targets '
                               'and speed')
        targets = entry.get('targets')
        speed = entry.get('speed')
        if not isinstance(targets, (list, tuple)) or len(targets) != len(MOTOR_NAMES):
            raise PostureError(f'{source}: {name}.targets must list {len(MOTOR_NAMES)} values')
        for motor, value in zip(MOTOR_NAMES, targets):
            low, high = limits[motor]
            if not _is_number(value) or not (low <= value <= high):
                raise PostureError(f'{source}: {name}.{motor} = {value!r} is outside '
                                   f'[{low}, {high}]')
        if not _is_number(speed) or not (math.isfinite(speed) and speed > 0):
            raise PostureError(f'{source}: {name}.speed must be a number > 0')
        postures[str(name).lower()] = Posture(str(name).lower(),
                                              tuple(float(v) for v in targets), float(speed))
    return PostureTable(postures, limits, _parse_sequence(data.get('sequence'), source))


def _parse_sequence(raw, source):
    """Validate the optional `sequence` entry (default: GraspSequence())."""
    if raw is None:
        return GraspSequence()
    if not isinstance(raw, dict):
        raise PostureError(f'{source}: sequence must be a mapping with preshape, '
                           'tolerance_rad, timeout_s')
    default = GraspSequence()
    preshape = raw.get('preshape', list(default.preshape))
    if (not isinstance(preshape, (list, tuple))
            or not all(isinstance(m, str) and m in MOTOR_NAMES for m in preshape)):
        raise PostureError(f'{source}: sequence.preshape must list motors of '
                           f'{list(MOTOR_NAMES)}')
    values = {}
    for key in ('tolerance_rad', 'timeout_s'):
        value = raw.get(key, getattr(default, key))
        if not _is_number(value) or not (math.isfinite(value) and value >= 0):
            raise PostureError(f'{source}: sequence.{key} must be a number >= 0')
        values[key] = float(value)
    return GraspSequence(tuple(preshape), **values)
