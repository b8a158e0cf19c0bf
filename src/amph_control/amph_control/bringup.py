"""Start the whole AMPH system as separate processes: `ros2 run amph_control bringup`.

The PyPI ROS 2 has no `ros2 launch`, so this tool starts the nodes of config/system.yaml
(the same list the launch file reads) as child processes, prefixes their output with the
node name, and shuts them all down cleanly on Ctrl-C (SIGINT, then SIGTERM, then SIGKILL).
A node that dies is reported with its exit code; the others keep running (and --respawn
restarts it). No rclpy: the supervisor only manages processes.

    ros2 run amph_control bringup                 # simulation, headless
    ros2 run amph_control bringup --mode real     # the real hand (motor driver, camera, Myo)
    ros2 run amph_control bringup --gui --param simulator.gui=true
    ros2 run amph_control bringup --dry-run --json
"""

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time

import yaml

from amph_control.system_plan import MODES, plan, PlanError


def executable_path(package, executable):
    """lib/<package>/<executable> of the package's install prefix (ament index)."""
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError as exc:
        raise PlanError(f"package '{package}' not found (is the workspace built and "
                        'sourced?)') from exc
    path = os.path.join(prefix, 'lib', package, executable)
    if not os.access(path, os.X_OK):
        raise PlanError(f'no executable {executable!r} in package {package!r} ({path})')
    return path


def command_line(entry, extra_ros_args=()):
    """Return the argv that starts one NodeEntry."""
    return [executable_path(entry.package, entry.executable)] + entry.ros_args() + list(
        extra_ros_args)


class Supervisor:
    """Child processes of the system, with prefixed output and clean shutdown."""

    def __init__(self, entries, respawn=False, out=sys.stdout, argv_for=command_line):
        self.entries = {e.name: e for e in entries}
        self.respawn = respawn
        self.out = out
        self.argv_for = argv_for
        self.procs = {}
        self.exit_codes = {}
        self._lock = threading.Lock()
        self._stopping = False

    def _pump(self, name, stream):
        for line in iter(stream.readline, ''):
            with self._lock:
                self.out.write(f'[{name}] {line}')
                self.out.flush()
        stream.close()

    def start(self, name):
        argv = self.argv_for(self.entries[name])
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, bufsize=1, start_new_session=True)
        self.procs[name] = proc
        threading.Thread(target=self._pump, args=(name, proc.stdout), daemon=True).start()
        self.say(f'started {name} (pid {proc.pid})')
        return proc

    def say(self, text):
        with self._lock:
            self.out.write(f'[bringup] {text}\n')
            self.out.flush()

    def start_all(self):
        for name in self.entries:
            self.start(name)

    def poll(self):
        """Report (and optionally respawn) processes that ended; returns how many run."""
        running = 0
        for name, proc in list(self.procs.items()):
            code = proc.poll()
            if code is None:
                running += 1
                continue
            if name not in self.exit_codes or self.exit_codes[name] is None:
                self.exit_codes[name] = code
                if not self._stopping:
                    self.say(f'{name} exited with code {code}')
                    if self.respawn:
                        self.exit_codes[name] = None
                        self.start(name)
                        running += 1
        return running

    def stop_all(self, timeout=5.0):
        """SIGINT every child, then SIGTERM, then SIGKILL whatever is left."""
        self._stopping = True
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 1.0)):
            alive = [p for p in self.procs.values() if p.poll() is None]
            if not alive:
                break
            for proc in alive:
                try:
                    os.killpg(proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(p.poll() is None for p in alive):
                time.sleep(0.05)
        for name, proc in self.procs.items():
            self.exit_codes[name] = proc.poll()
        return self.exit_codes


def parse_overrides(items):
    """--param node.key=value (YAML value) -> {node: {key: value}}."""
    overrides = {}
    for item in items or ():
        target, sep, value = item.partition('=')
        node, dot, key = target.partition('.')
        if not sep or not dot or not node or not key:
            raise PlanError(f'--param expects node.parameter=value, got {item!r}')
        overrides.setdefault(node, {})[key] = yaml.safe_load(value)
    return overrides


def main(argv=None):
    parser = argparse.ArgumentParser(prog='bringup', description=__doc__.split('\n')[0])
    parser.add_argument('--mode', choices=MODES, default='sim',
                        help='sim: PyBullet hand and camera; real: motor driver, camera, Myo')
    parser.add_argument('--gui', action='store_true', help='also start the touchscreen GUI')
    parser.add_argument('--only', help='comma-separated node names to start')
    parser.add_argument('--param', action='append', metavar='NODE.KEY=VALUE',
                        help='override a parameter (YAML value); repeatable')
    parser.add_argument('--system', help='system file (default: amph_control config)')
    parser.add_argument('--respawn', action='store_true', help='restart nodes that die')
    parser.add_argument('--dry-run', action='store_true', help='print the plan and exit')
    parser.add_argument('--json', action='store_true', help='with --dry-run: JSON output')
    args, extra = parser.parse_known_args(argv)
    try:
        only = set(args.only.split(',')) if args.only else None
        entries = plan(args.mode, include_optional={'gui'} if args.gui else set(), only=only,
                       overrides=parse_overrides(args.param), path=args.system)
        if args.dry_run:
            rows = [{'name': e.name, 'package': e.package, 'executable': e.executable,
                     'argv': [e.executable] + e.ros_args()} for e in entries]
            if args.json:
                print(json.dumps({'mode': args.mode, 'nodes': rows}, indent=2))
            else:
                for row in rows:
                    print(f'{row["name"]:<18} ros2 run {row["package"]} {" ".join(row["argv"])}')
            return 0
        for entry in entries:  # fail before starting anything when one is missing
            executable_path(entry.package, entry.executable)
    except PlanError as exc:
        print(f'bringup: {exc}', file=sys.stderr)
        return 2
    sup = Supervisor(entries, respawn=args.respawn)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    sup.start_all()
    sup.say(f'{len(entries)} nodes running in {args.mode} mode; Ctrl-C stops them all')
    while not stop.is_set():
        if sup.poll() == 0:
            sup.say('every node has exited')
            break
        stop.wait(0.2)
    codes = sup.stop_all()
    sup.say('stopped: ' + ', '.join(f'{n}={c}' for n, c in codes.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
