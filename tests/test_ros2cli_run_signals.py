"""`ros2 run` hands SIGTERM to the node it started instead of leaving it running."""

import os
import signal
import subprocess
import sys
import time

import pytest

ROS2 = [sys.executable, '-m', 'amph_ros2cli']
TOOL = os.path.join(os.path.dirname(__file__), '..', 'tools', 'ros2cli')


def alive(pid):
    """Tell whether process `pid` still runs (a zombie counts as gone)."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().split(') ')[-1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGHUP])
def test_a_terminated_ros2_run_ends_its_node(tmp_path, signum):
    marker = tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'demo_pkg'
    marker.parent.mkdir(parents=True)
    marker.write_text('')
    exe = tmp_path / 'lib' / 'demo_pkg' / 'sleeper'
    exe.parent.mkdir(parents=True)
    pid_file = tmp_path / 'pid'
    exe.write_text(f'#!/bin/sh\necho $$ > {pid_file}\nexec sleep 60\n')
    exe.chmod(0o755)
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = f"{tmp_path}{os.pathsep}{env.get('AMENT_PREFIX_PATH', '')}"
    env['PYTHONPATH'] = f"{TOOL}{os.pathsep}{env.get('PYTHONPATH', '')}"
    run = subprocess.Popen([*ROS2, 'run', 'demo_pkg', 'sleeper'], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while not (pid_file.exists() and pid_file.read_text().strip()):
        assert time.monotonic() < deadline and run.poll() is None
        time.sleep(0.05)
    node = int(pid_file.read_text())
    try:
        run.send_signal(signum)
        out, _ = run.communicate(timeout=10)
        deadline = time.monotonic() + 5
        while alive(node) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not alive(node)            # was left running, adopted by init
        assert run.returncode != 0 and '[ros2run]' in out
    finally:
        if alive(node):
            os.kill(node, signal.SIGKILL)
