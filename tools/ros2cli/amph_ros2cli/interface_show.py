"""ros2 interface show TYPE: the .msg/.srv text, nested types expanded (tab-indented)."""

import os
import re

_PRIMITIVES = {
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring', 'duration', 'time',
}


def add_arguments(parser):
    """Arguments of `ros2 interface show`."""
    parser.add_argument('type', help="Show an interface definition (e.g. 'std_msgs/msg/String')")
    group = parser.add_mutually_exclusive_group()
    group.add_argument('--all-comments', action='store_true',
                       help='Show all comments, including for nested interface definitions')
    group.add_argument('--no-comments', action='store_true', help='Show no comments or '
                       'whitespace')


def interface_path(identifier):
    """Path of share/PKG/{msg,srv}/NAME.{msg,srv} for 'pkg/kind/Name' or 'pkg/Name'."""
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    parts = identifier.split('/')
    kinds = [parts[1]] if len(parts) == 3 else ['msg', 'srv']
    if len(parts) not in (2, 3) or not all(parts) or not set(kinds) <= {'msg', 'srv'}:
        raise ValueError(f"Invalid name '{identifier}'. Expected two or three parts "
                         "separated by '/'")
    package, name = parts[0], parts[-1]
    try:
        share = get_package_share_directory(package)
    except (PackageNotFoundError, ValueError):
        raise LookupError(f"Unknown package '{package}'") from None
    for kind in kinds:
        path = os.path.join(share, kind, f'{name}.{kind}')
        if os.path.isfile(path):
            return path
    raise LookupError(f"Could not find the interface '{identifier}'")


def _nested_type(line, package):
    """'pkg/msg/Name' of the non-primitive field type on `line`, else None."""
    code = line.split('#', 1)[0].strip()
    if not code or code == '---':
        return None
    words = code.split()
    if len(words) < 2 or '=' in words[1]:
        return None   # constant or garbage
    base = re.sub(r'(\[.*\]|<=\d+)$', '', words[0])
    base = re.sub(r'<=\d+$', '', base)
    if base in _PRIMITIVES:
        return None
    if base == 'Header':
        return 'std_msgs/msg/Header'
    parts = base.split('/')
    if len(parts) == 1:
        return f'{package}/msg/{base}'
    return f'{parts[0]}/msg/{parts[-1]}'


def render(identifier, all_comments=False, no_comments=False, indent=0):
    """Return the interface text, with every nested message definition expanded below its field."""
    path = interface_path(identifier)
    package = identifier.split('/')[0]
    with open(path, encoding='utf-8') as stream:
        lines = stream.read().rstrip('\n').split('\n')
    keep_comments = not no_comments and (indent == 0 or all_comments)
    out = []
    for line in lines:
        text = line if keep_comments else line.split('#', 1)[0].rstrip()
        if not text.strip() and not keep_comments:
            continue
        out.append('\t' * indent + text)
        nested = _nested_type(line, package)
        if nested:
            out.extend(render(nested, all_comments, no_comments, indent + 1))
    return out


def main(args):
    """Print the definition; an unknown type is one line and exit 1."""
    try:
        lines = render(args.type, args.all_comments, args.no_comments)
    except (LookupError, ValueError) as exc:
        return str(exc.args[0])
    print('\n'.join(lines))
    return 0
