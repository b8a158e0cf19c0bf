"""Interface names and classes: 'pkg/msg/Name' or 'pkg/Name' to the generated Python type."""

import importlib


def split_type(identifier, kind):
    """Return (package, kind, name) of 'pkg/kind/Name' or 'pkg/Name'; ValueError if neither."""
    parts = str(identifier).split('/')
    if len(parts) == 2:
        parts.insert(1, kind)
    if len(parts) != 3 or not all(parts) or parts[1] != kind:
        raise ValueError(f"The passed {_KIND_NAMES[kind]} type is invalid: '{identifier}'")
    return tuple(parts)


_KIND_NAMES = {'msg': 'message', 'srv': 'service'}


def get_interface(identifier, kind):
    """Import the message ('msg') or service ('srv') class named by `identifier`."""
    package, kind, name = split_type(identifier, kind)
    try:
        cls = getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        cls = None
    wanted = 'Request' if kind == 'srv' else 'get_fields_and_field_types'
    if cls is None or not hasattr(cls, wanted):
        raise ValueError(f"The passed {_KIND_NAMES[kind]} type is invalid: '{identifier}'")
    return cls


def get_message(identifier):
    """Message class of 'std_msgs/msg/String' or 'std_msgs/String'."""
    return get_interface(identifier, 'msg')


def get_service(identifier):
    """Service class of 'std_srvs/srv/Trigger' or 'std_srvs/Trigger'."""
    return get_interface(identifier, 'srv')


def full_name(cls):
    """'pkg/msg/Name' of a generated message or service class."""
    package, kind = cls.__module__.split('.')[:2]
    return f'{package}/{kind}/{cls.__name__}'


def class_of_namespaced_type(namespaced_type):
    """Return the class of a rosidl_parser NamespacedType (e.g. a message in an array field)."""
    module = importlib.import_module('.'.join(namespaced_type.namespaces))
    return getattr(module, namespaced_type.name)
