"""YAML values to messages and messages to YAML, as rosidl_runtime_py does for ros2cli.

set_message_fields() follows rosidl_runtime_py.set_message_fields (with 'auto' headers and
'now' stamps expanded); message_to_yaml() follows rosidl_runtime_py.message_to_yaml.
"""

import array
from functools import partial
import sys

import numpy
from rosidl_parser.definition import AbstractNestedType
from rosidl_parser.definition import AbstractSequence
from rosidl_parser.definition import NamespacedType
import yaml

from amph_ros2cli.interfaces import class_of_namespaced_type

_HEADER = 'std_msgs.msg._header.Header'
_TIME = 'builtin_interfaces.msg._time.Time'


class FieldError(ValueError):
    """A value that does not fit its field; the message names the field."""


def parse_values(text):
    """Parse the YAML argument of pub/call; it must be a mapping (or empty)."""
    try:
        values = yaml.safe_load(text) if text.strip() else {}
    except yaml.YAMLError as exc:
        raise ValueError('The passed value is not valid YAML: '
                         + ' '.join(str(exc).split())) from None
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise ValueError('The passed value needs to be a dictionary in YAML format')
    return values


def _qualified(obj):
    cls = type(obj)
    return f'{cls.__module__}.{cls.__name__}'


def set_message_fields(msg, values, stamps=None, path=''):
    """Fill `msg` from the dict `values`; return setters for 'now'/'auto' stamps.

    Call every returned setter with a builtin_interfaces/Time to stamp the message.
    Raises AttributeError for an unknown field (naming it, like rosidl_runtime_py) and
    FieldError for a value that does not fit (naming the field's path).
    """
    stamps = [] if stamps is None else stamps
    if hasattr(msg, '_check_fields'):
        msg._check_fields = True   # the generated setters check types and ranges
    if not isinstance(values, dict):
        raise FieldError(f"{path or 'message'}: value {values!r} is expected to be a "
                         f'dictionary but is a {type(values).__name__}')
    slot_types = dict(zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES))
    for name, value in values.items():
        field = getattr(msg, str(name))
        where = f'{path}.{name}' if path else str(name)
        if _qualified(field) == _HEADER and value == 'auto':
            stamps.append(partial(setattr, field, 'stamp'))
            continue
        if _qualified(field) == _TIME and value == 'now':
            stamps.append(partial(setattr, msg, name))
            continue
        try:
            new = _convert(msg, field, slot_types[name], value, stamps, where)
            setattr(msg, name, new)
        except (AttributeError, FieldError):
            raise
        except (TypeError, ValueError, OverflowError, AssertionError) as exc:
            raise FieldError(f'{where}: {exc}') from None
    return stamps


def _convert(msg, field, rosidl_type, value, stamps, where):
    if isinstance(rosidl_type, AbstractNestedType):
        return _convert_sequence(field, rosidl_type, value, stamps, where)
    if isinstance(rosidl_type, NamespacedType):
        sub = type(field)()
        set_message_fields(sub, value, stamps, where)
        return sub
    if isinstance(field, bool):
        if not isinstance(value, (bool, int)):
            raise TypeError(f'expected a boolean, got {value!r}')
        return bool(value)
    if isinstance(field, int) and isinstance(value, str):
        return _constant(msg, value)
    if isinstance(field, int) and isinstance(value, float) and not value.is_integer():
        raise ValueError(f'expected an integer, got {value!r}')
    if type(value) is type(field):
        return value
    return type(field)(value)


def _constant(msg, name):
    """Integer fields accept the message's constant names: {action: STOP}."""
    value = getattr(type(msg), name, None) if name.isupper() else None
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    known = [k for k in dir(type(msg)) if k.isupper() and not k.startswith('_')
             and isinstance(getattr(type(msg), k), int)]
    if known and name.isupper():
        raise ValueError(f"no constant {name!r} in {type(msg).__name__} "
                         f"(one of {', '.join(known)})")
    raise ValueError(f'invalid literal for int() with base 10: {name!r}')


def _convert_sequence(field, rosidl_type, value, stamps, where):
    if isinstance(value, (str, bytes)) and isinstance(field, (bytes, str)):
        return value
    if not isinstance(value, (list, tuple)):
        raise TypeError(f'expected a list, got {value!r}')
    if isinstance(rosidl_type, AbstractSequence) and rosidl_type.has_maximum_size() \
            and len(value) > rosidl_type.maximum_size:
        raise ValueError(f'at most {rosidl_type.maximum_size} elements allowed, '
                         f'got {len(value)}')
    if isinstance(rosidl_type.value_type, NamespacedType):
        cls = class_of_namespaced_type(rosidl_type.value_type)
        items = []
        for index, item in enumerate(value):
            sub = cls()
            set_message_fields(sub, item, stamps, f'{where}[{index}]')
            items.append(sub)
        return items
    if isinstance(field, array.array):
        return array.array(field.typecode, value)
    if isinstance(field, numpy.ndarray):
        if len(value) != field.size:
            raise ValueError(f'expected exactly {field.size} elements, got {len(value)}')
        return numpy.array(value, dtype=field.dtype)
    return list(value)


def message_to_plain(msg, truncate_length=None, no_arr=False, no_str=False):
    """Message to a dict of plain Python values (field order kept)."""
    out = {}
    for (name, _), slot in zip(msg.get_fields_and_field_types().items(), msg.SLOT_TYPES):
        out[name] = _plain(getattr(msg, name), slot, truncate_length, no_arr, no_str)
    return out


def _plain(value, slot, truncate_length, no_arr, no_str):
    if isinstance(value, bytes):
        value = ''.join(chr(c) for c in value)
    if isinstance(value, str):
        if no_str:
            return f'<string length: <{len(value)}>>'
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + '...'
        return value
    if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        if no_arr and slot is not None:
            return _abbreviate(value, slot)
        items = list(value)
        cut = truncate_length is not None and len(items) > truncate_length
        items = [_plain(v, None, truncate_length, no_arr, no_str)
                 for v in (items[:truncate_length] if cut else items)]
        return items + ['...'] if cut else items
    if isinstance(value, numpy.generic):
        return value.item()
    if isinstance(value, (bool, int, float)):
        return value
    return message_to_plain(value, truncate_length, no_arr, no_str)


def _abbreviate(value, slot):
    name = getattr(slot.value_type, 'typename', None) or '/'.join(
        getattr(slot.value_type, 'namespaced_name', lambda: ['unknown'])())
    if isinstance(slot, AbstractSequence):
        if slot.has_maximum_size():
            return f'<sequence type: {name}[{slot.maximum_size}], length: {len(value)}>'
        return f'<sequence type: {name}, length: {len(value)}>'
    return f'<array type: {name}[{slot.size}]>'


def message_to_yaml(msg, truncate_length=None, no_arr=False, no_str=False, flow_style=False):
    """Message to YAML text, block style, fields in .msg order (rosidl_runtime_py's format)."""
    return yaml.safe_dump(message_to_plain(msg, truncate_length, no_arr, no_str),
                          allow_unicode=True, width=sys.maxsize,
                          default_flow_style=flow_style, sort_keys=False)
