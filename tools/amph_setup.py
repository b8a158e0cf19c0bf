#!/usr/bin/env python3
"""Set-up steps of the workspace that are easier to get right (and test) in Python.

    amph_setup.py detect            print "system" when a ROS 2 Jazzy is installed and
                                    sourced (apt, /opt/ros/jazzy), else "wheels"
    amph_setup.py patch-cmake VENV  point the ROS wheels' CMake exports at VENV's own
                                    Python and numpy headers (idempotent)
    amph_setup.py fetch-libemg DEST fetch the libemg 2.0.3 sdist from PyPI, check its
                                    sha256 and extract tests/data into DEST

Standard library only: it runs before the virtual environment exists.
"""

import glob
import hashlib
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile

LIBEMG_VERSION = '2.0.3'
LIBEMG_SHA256 = '0fc38a65ab1c035ae5b08786c6e06c72ed10a52f86622493902c6059e1ed3ca6'
WHEEL_PYTHON_PREFIX = '/opt/python/cp311-cp311'


def detect_ros(environ=None, path_exists=os.path.exists):
    """Return 'system' when a system ROS 2 Jazzy is sourced, else 'wheels'.

    A system install counts when ROS_DISTRO is jazzy and AMENT_PREFIX_PATH names a prefix
    that holds rclpy's ament index entry (e.g. /opt/ros/jazzy). A venv of wheels sets neither.
    """
    env = os.environ if environ is None else environ
    if env.get('ROS_DISTRO') != 'jazzy':
        return 'wheels'
    for prefix in filter(None, env.get('AMENT_PREFIX_PATH', '').split(os.pathsep)):
        marker = os.path.join(prefix, 'share', 'ament_index', 'resource_index', 'packages',
                              'rclpy')
        if path_exists(marker) and '.venv' not in prefix:
            return 'system'
    return 'wheels'


def python_includes(venv):
    """Python and numpy include directories of the venv's interpreter."""
    python = os.path.join(venv, 'bin', 'python')
    code = ('import sysconfig, numpy; '
            'print(sysconfig.get_paths()["include"]); print(numpy.get_include())')
    out = subprocess.run([python, '-c', code], check=True, capture_output=True, text=True)
    py_inc, np_inc = out.stdout.split()
    return py_inc, np_inc


def patch_text(text, py_inc, np_inc, pyver='3.11'):
    """Replace the wheels' build-machine include paths in one CMake file's text."""
    old_py = f'{WHEEL_PYTHON_PREFIX}/include/python{pyver}'
    old_np = f'{WHEEL_PYTHON_PREFIX}/lib/python{pyver}/site-packages/numpy/_core/include'
    return text.replace(old_np, np_inc).replace(old_py, py_inc)


def patch_cmake(venv):
    """Rewrite every CMake export under VENV/share that names the wheel build paths."""
    py_inc, np_inc = python_includes(venv)
    pyver = '.'.join(map(str, sys.version_info[:2]))
    changed = 0
    for path in glob.glob(os.path.join(venv, 'share', '*', 'cmake', '*.cmake')):
        with open(path, encoding='utf-8') as stream:
            text = stream.read()
        if WHEEL_PYTHON_PREFIX not in text:
            continue
        new = patch_text(text, py_inc, np_inc, pyver)
        if new != text:
            with open(path, 'w', encoding='utf-8') as stream:
                stream.write(new)
            changed += 1
    print(f'patch-cmake: {changed} CMake export(s) now point at {py_inc} and {np_inc}')
    return changed


def sha256(path):
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        for block in iter(lambda: stream.read(1 << 16), b''):
            digest.update(block)
    return digest.hexdigest()


def fetch_libemg(dest, pip=(sys.executable, '-m', 'pip')):
    """Fetch, verify and extract libemg's tests/data into DEST (skip when present)."""
    marker = os.path.join(dest, '.complete')
    if os.path.exists(marker):
        print(f'fetch-libemg: {dest} already holds libemg {LIBEMG_VERSION} test data')
        return
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(list(pip) + ['download', '--no-deps', '--no-binary', ':all:',
                                    '--quiet', '-d', tmp, f'libemg=={LIBEMG_VERSION}'],
                       check=True)
        archives = glob.glob(os.path.join(tmp, f'libemg-{LIBEMG_VERSION}.tar.gz'))
        if not archives:
            sys.exit(f'fetch-libemg: pip did not produce libemg-{LIBEMG_VERSION}.tar.gz')
        got = sha256(archives[0])
        if got != LIBEMG_SHA256:
            sys.exit(f'fetch-libemg: sha256 mismatch ({got} != {LIBEMG_SHA256}); refusing it')
        prefix = f'libemg-{LIBEMG_VERSION}/tests/data/'
        staging = dest + '.partial'
        shutil.rmtree(staging, ignore_errors=True)
        os.makedirs(staging)
        with tarfile.open(archives[0]) as tar:
            for member in tar.getmembers():
                if not member.name.startswith(prefix) or not member.isfile():
                    continue
                rel = member.name[len(prefix):]
                target = os.path.join(staging, rel)
                os.makedirs(os.path.dirname(target), exist_ok=True)
                with tar.extractfile(member) as src, open(target, 'wb') as out:
                    shutil.copyfileobj(src, out)
        open(os.path.join(staging, '.complete'), 'w').close()
        shutil.rmtree(dest, ignore_errors=True)
        os.replace(staging, dest)
    count = len(glob.glob(os.path.join(dest, 'myo_dataset', '**', '*.csv'), recursive=True))
    print(f'fetch-libemg: extracted libemg {LIBEMG_VERSION} tests/data to {dest} '
          f'({count} Myo recordings)')


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        sys.exit(__doc__)
    verb, args = argv[0], argv[1:]
    if verb == 'detect':
        print(detect_ros())
    elif verb == 'patch-cmake' and len(args) == 1:
        patch_cmake(args[0])
    elif verb == 'fetch-libemg' and len(args) == 1:
        fetch_libemg(args[0])
    else:
        sys.exit(f'amph_setup.py: unknown or incomplete command {" ".join(argv)!r}')


if __name__ == '__main__':
    main()
