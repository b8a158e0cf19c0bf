"""ros2 run [--prefix CMD] PKG EXE [args] [--ros-args ...]: ros2run's lookup and exit code."""

import argparse
import os
import shlex
import signal
import subprocess

MSG_PREFIX = '[ros2run]'
FORWARDED_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


def add_arguments(parser):
    """Arguments of ros2run."""
    parser.add_argument('--prefix', metavar='PREFIX',
                        help='Prefix command, which should go before the executable. '
                             'Command must be wrapped in quotes if it contains spaces '
                             "(e.g. --prefix 'gdb -ex run --args').")
    parser.add_argument('package_name', help='Name of the ROS package')
    parser.add_argument('executable_name', help='Name of the executable')
    parser.add_argument('argv', nargs=argparse.REMAINDER,
                        help='Pass arbitrary arguments to the executable')


def executable_path(package, executable):
    """Path of lib/PKG/EXE under the package's ament prefix (None when there is none)."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        prefix = get_package_prefix(package)
    except (PackageNotFoundError, ValueError):
        raise RuntimeError(f"Package '{package}' not found") from None
    matches = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(prefix, 'lib', package)):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
        for filename in sorted(filenames):
            path = os.path.join(dirpath, filename)
            if filename == executable and os.access(path, os.X_OK):
                matches.append(path)
    if len(matches) > 1:
        raise RuntimeError('Multiple executables found:' + ''.join(f'\n- {p}' for p in matches))
    return matches[0] if matches else None


def main(args):
    """Run the executable in the foreground; its exit code becomes ours."""
    path = executable_path(args.package_name, args.executable_name)
    if path is None:
        return 'No executable found'
    cmd = [path] + args.argv
    if args.prefix is not None:
        cmd = shlex.split(args.prefix) + cmd
    try:
        process = subprocess.Popen(cmd)
    except OSError as exc:
        return f'{MSG_PREFIX} Failed to start {cmd[0]}: {exc.strerror}'
    # SIGTERM / SIGHUP reach only this process (`timeout`, `kill PID`, a closed terminal,
    # a service manager), unlike Ctrl-C's SIGINT to the whole group: hand them on, or the
    # node ran on as an orphan beside its restarted copy (two EMG sources in one domain).

    def forward(signum, frame):
        process.send_signal(signum)
    previous = {sig: signal.signal(sig, forward) for sig in FORWARDED_SIGNALS}
    try:
        while process.returncode is None:
            try:
                process.communicate()
            except KeyboardInterrupt:
                pass  # the child got the signal too; wait for it to finish
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if process.returncode != 0:
        if process.returncode < 0 and -process.returncode in signal.valid_signals():
            print(MSG_PREFIX, signal.strsignal(-process.returncode))
        else:
            print(MSG_PREFIX, f'Process exited with failure {process.returncode}')
    return process.returncode
