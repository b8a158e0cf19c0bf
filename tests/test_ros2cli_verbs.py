"""Every verb of the `ros2` command against live rclpy nodes spun in this process.

The command runs as a subprocess (it inherits the isolated ROS domain of conftest.py), so
this tests what a user types. Each subprocess needs ~1 s for start-up and discovery.
"""

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time

from amph_msgs.msg import GraspModel, HandCommand
from amph_msgs.srv import Retrain
from ament_index_python.packages import get_package_share_directory
from rcl_interfaces.msg import ParameterDescriptor
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSDurabilityPolicy, QoSProfile
from std_msgs.msg import String
import yaml

TOOL = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'tools', 'ros2cli')
MODE_FILE = os.path.join(sys.prefix, '.amph-ros-mode')


def _ros2_command():
    """The installed `ros2` when it is this package (wheels), else this package by module.

    With an apt ROS 2 the real ros2cli is on PATH and this package is not installed; the
    tests still check this implementation then, run as `python -m amph_ros2cli`.
    """
    path = shutil.which('ros2')
    if path and os.path.dirname(path) == os.path.join(sys.prefix, 'bin'):
        return [path], {}
    pythonpath = os.pathsep.join(filter(None, [TOOL, os.environ.get('PYTHONPATH')]))
    return [sys.executable, '-m', 'amph_ros2cli'], {'PYTHONPATH': pythonpath}


ROS2, EXTRA_ENV = _ros2_command()


def _env(env=None):
    return dict(os.environ if env is None else env, **EXTRA_ENV)


SPIN = ['--spin-time', '8']   # an upper bound: the list verbs return once the graph settles


def ros2(*args, timeout=30, env=None):
    """Run `ros2 ARGS...`; return the CompletedProcess (text)."""
    return subprocess.run([*ROS2, *args], capture_output=True, text=True, timeout=timeout,
                          env=_env(env))


def ros2_all(*calls, timeout=60, env=None):
    """Run several `ros2` calls concurrently (each waits mostly on discovery)."""
    procs = [subprocess.Popen([*ROS2, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=_env(env)) for args in calls]
    results = []
    for args, proc in zip(calls, procs):
        out, err = proc.communicate(timeout=timeout)
        results.append(subprocess.CompletedProcess(args, proc.returncode, out, err))
    return results


def wait_until(predicate, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


class Graph:
    """A talker, a latched publisher, a command subscriber and a service in one node."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('fixture_node', namespace='/ros2cli_test',
                                      context=self.context)
        self.commands = []
        self.node.create_subscription(HandCommand, '/test/command', self.commands.append, 10)
        self.chatter = self.node.create_publisher(String, '/test/chatter', 10)
        self.count = 0
        self.node.create_timer(0.05, self._talk)
        latched = QoSProfile(depth=1, durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
        self.model = self.node.create_publisher(GraspModel, '/test/model', latched)
        self.model.publish(GraspModel(version='v7-test', class_names=['hook', 'pinch'],
                                      weights=list(range(200)), num_examples=42))
        self.node.create_service(Retrain, '/test/retrain', self._retrain)
        self.node.declare_parameter('fallback', 'cylindrical', ParameterDescriptor(
            description='grasp used when none is predicted'))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _talk(self):
        self.count += 1
        self.chatter.publish(String(data=f'hello {self.count}'))

    def _retrain(self, request, response):
        response.success = True
        response.message = f'mode {request.mode} newest {request.newest}'
        response.version = 'v8'
        response.per_class_accuracy = [0.25] * 6
        return response

    def close(self):
        self.executor.shutdown()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope='module')
def graph():
    g = Graph()
    # Fast DDS's first contact with a new participant can take an announcement period (3 s);
    # later ones are quick. Warm up once so every test sees the same, settled graph.
    warm = ros2('node', 'list', '--spin-time', '10')
    assert '/ros2cli_test/fixture_node' in warm.stdout.splitlines(), warm
    yield g
    g.close()


def test_setup_installed_this_ros2_with_the_wheels():
    with open(MODE_FILE) as stream:
        mode = stream.read().strip()
    assert mode in ('wheels', 'system')
    if mode == 'wheels':   # no ros2cli in the wheels: `make setup` installs this one
        assert ROS2 == [os.path.join(sys.prefix, 'bin', 'ros2')]


def test_topic_list(graph):
    out, typed = ros2_all(['topic', 'list', *SPIN], ['topic', 'list', '-t', *SPIN])
    assert out.returncode == 0, out.stderr
    names = out.stdout.split()
    assert {'/test/chatter', '/test/command', '/test/model'} <= set(names)
    assert names == sorted(names)
    typed = typed.stdout.splitlines()
    assert '/test/chatter [std_msgs/msg/String]' in typed
    assert '/test/command [amph_msgs/msg/HandCommand]' in typed


def test_node_and_service_list(graph):
    nodes, services = ros2_all(['node', 'list', *SPIN], ['service', 'list', '-t', *SPIN])
    assert nodes.returncode == 0, nodes.stderr
    assert '/ros2cli_test/fixture_node' in nodes.stdout.splitlines()
    assert not any(line.split('/')[-1].startswith('_') for line in nodes.stdout.splitlines())
    assert services.returncode == 0, services.stderr
    lines = services.stdout.splitlines()
    assert '/test/retrain [amph_msgs/srv/Retrain]' in lines
    assert '/ros2cli_test/fixture_node/get_parameters [rcl_interfaces/srv/GetParameters]' in lines


def test_list_counts_match_the_lists(graph):
    topics, n_topics, services, n_services = ros2_all(
        ['topic', 'list', *SPIN], ['topic', 'list', '-c', *SPIN],
        ['service', 'list', *SPIN], ['service', 'list', '--count-services', *SPIN])
    for listed, counted in ((topics, n_topics), (services, n_services)):
        assert counted.returncode == 0, counted.stderr
        assert int(counted.stdout.strip()) == len(listed.stdout.split()) > 0


def test_pub_once_reaches_the_subscriber_with_constants_and_stamp(graph):
    before = len(graph.commands)
    out = ros2('topic', 'pub', '--once', '/test/command', 'amph_msgs/HandCommand',
               '{header: {stamp: now, frame_id: cli}, action: GRASP, grasp: pinch, '
               'source: cli}')
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert 'publisher: beginning loop' in lines
    assert any(line.startswith('publishing #1: amph_msgs.msg.HandCommand(header=std_msgs.msg.'
                               'Header(stamp=builtin_interfaces.msg.Time(sec=')
               and "action=2, grasp='pinch', source='cli')" in line for line in lines)
    assert wait_until(lambda: len(graph.commands) > before)
    msg = graph.commands[-1]
    assert (msg.action, msg.grasp, msg.source, msg.header.frame_id) == (2, 'pinch', 'cli', 'cli')
    assert abs(msg.header.stamp.sec - time.time()) < 60


def test_pub_times_rate_and_bad_field(graph):
    before = len(graph.commands)
    out, bad, wrong_type = ros2_all(
        ['topic', 'pub', '-t', '3', '-r', '20', '/test/command', 'amph_msgs/msg/HandCommand',
         '{action: 1, source: times}'],
        ['topic', 'pub', '--once', '/test/command', 'amph_msgs/HandCommand', '{actoin: 1}'],
        ['topic', 'pub', '--once', '/test/command', 'amph_msgs/HandCmd', '{}'])
    assert out.returncode == 0, out.stderr
    assert re.findall(r'^publishing #(\d+)', out.stdout, re.M) == ['1', '2', '3']
    assert wait_until(lambda: sum(m.source == 'times' for m in graph.commands[before:]) == 3)
    assert bad.returncode == 1
    assert bad.stderr.strip() == \
        "Failed to populate field: 'HandCommand' object has no attribute 'actoin'"
    assert wrong_type.returncode == 1 and len(wrong_type.stderr.strip().splitlines()) == 1
    assert 'The passed message type is invalid' in wrong_type.stderr


def test_pub_default_rate_until_ctrl_c(graph):
    proc = subprocess.Popen([*ROS2, 'topic', 'pub', '/test/command', 'amph_msgs/HandCommand',
                             '{source: rate}'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_env())
    arrivals = []

    def seen():
        rate = [m for m in graph.commands if m.source == 'rate']
        while len(arrivals) < len(rate):
            arrivals.append(time.monotonic())
        return len(rate) >= 3

    try:
        assert wait_until(seen, timeout=15)
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
    gaps = [b - a for a, b in zip(arrivals, arrivals[1:])]
    assert all(0.5 < gap < 2.0 for gap in gaps), gaps   # 1 Hz by default
    assert 'Traceback' not in err and 'publisher: beginning loop' in out


def test_pub_once_without_subscribers_can_give_up(graph):
    out = ros2('topic', 'pub', '--once', '--max-wait-time-secs', '1', '/test/nobody',
               'std_msgs/String', '{data: x}')
    assert out.returncode == 1
    assert 'Waiting for at least 1 matching subscription(s)...' in out.stdout
    assert out.stderr.strip().startswith('Timed out waiting for subscriptions')


def test_echo_once_infers_the_type(graph):
    out, explicit = ros2_all(['topic', 'echo', '--once', '/test/chatter'],
                             ['topic', 'echo', '--once', '/test/chatter', 'std_msgs/msg/String'])
    assert out.returncode == 0, out.stderr
    assert re.fullmatch(r"data: hello \d+\n---\n", out.stdout), out.stdout
    assert re.fullmatch(r"data: hello \d+\n---\n", explicit.stdout), explicit.stdout


def test_echo_latched_model_as_yaml_with_truncation(graph):
    out = ros2('topic', 'echo', '--once', '--timeout', '10', '/test/model')
    assert out.returncode == 0, out.stderr
    assert out.stdout.endswith('---\n')
    data = yaml.safe_load(out.stdout[:-len('---\n')])
    assert data['version'] == 'v7-test' and data['class_names'] == ['hook', 'pinch']
    assert data['num_examples'] == 42
    assert data['weights'][:128] == list(range(128)) and data['weights'][128:] == ['...']


def test_echo_timeout_and_unknown_topic(graph):
    start = time.monotonic()
    quiet, unknown = ros2_all(['topic', 'echo', '--timeout', '1', '/test/silent',
                               'std_msgs/String'],
                              ['topic', 'echo', '--timeout', '1', '/test/unknown'])
    assert quiet.returncode == 0 and quiet.stdout == ''
    assert time.monotonic() - start < 15
    assert unknown.returncode == 1
    assert unknown.stderr.splitlines() == [
        'WARNING: topic [/test/unknown] does not appear to be published yet',
        'Could not determine the type for the passed topic']


def test_hz_reports_the_talkers_rate(graph):
    proc = subprocess.Popen([*ROS2, 'topic', 'hz', '/test/chatter'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env())
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
    reader.start()
    try:
        assert wait_until(lambda: sum(ln.startswith('average rate') for ln in lines) >= 2,
                          timeout=20), lines
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
    reader.join(timeout=5)
    first = lines.index(next(ln for ln in lines if ln.startswith('average rate')))
    rate = float(re.fullmatch(r'average rate: (\d+\.\d{3})\n', lines[first]).group(1))
    stats = re.fullmatch(r'\tmin: (\d+\.\d{3})s max: (\d+\.\d{3})s std dev: (\d+\.\d{5})s '
                         r'window: (\d+)\n', lines[first + 1])
    assert stats, lines[first + 1]
    assert 10.0 < rate < 30.0      # the talker publishes at 20 Hz
    # the mean period lies between min and max (printed to 1 ms)
    assert float(stats.group(1)) - 0.0005 <= 1.0 / rate <= float(stats.group(2)) + 0.0005
    assert int(stats.group(4)) >= 2


def test_service_call(graph):
    out, bad = ros2_all(['service', 'call', '/test/retrain', 'amph_msgs/srv/Retrain',
                         '{mode: ADAPT, newest: 7}'],
                        ['service', 'call', '/test/retrain', 'amph_msgs/Retrain', '{mdoe: 1}'])
    assert out.returncode == 0, out.stderr
    assert 'requester: making request: amph_msgs.srv.Retrain_Request(mode=1, newest=7)\n\n' \
        in out.stdout
    response = out.stdout.split('response:\n', 1)[1]
    assert response.startswith("amph_msgs.srv.Retrain_Response(success=True, "
                               "message='mode 1 newest 7', version='v8', "
                               "per_class_accuracy=[0.25, 0.25")
    assert bad.returncode == 1
    assert bad.stderr.strip() == \
        "Failed to populate field: 'Retrain_Request' object has no attribute 'mdoe'"


def test_param_list_get_describe(graph):
    node = '/ros2cli_test/fixture_node'
    listed, got, described = ros2_all(['param', 'list', node],
                                      ['param', 'get', node, 'fallback'],
                                      ['param', 'describe', node, 'fallback'])
    assert listed.returncode == 0, listed.stderr
    assert '  fallback' in listed.stdout.splitlines()
    assert listed.stdout.splitlines() == sorted(listed.stdout.splitlines())
    assert (got.returncode, got.stdout) == (0, 'String value is: cylindrical\n')
    assert described.stdout.splitlines()[:4] == [
        'Parameter name: fallback', '  Type: string',
        '  Description: grasp used when none is predicted', '  Constraints:']


def test_interface_show():
    out, short, nested, missing = ros2_all(
        ['interface', 'show', 'amph_msgs/srv/Retrain'], ['interface', 'show', 'std_msgs/String'],
        ['interface', 'show', 'amph_msgs/msg/HandStatus'],
        ['interface', 'show', 'amph_msgs/msg/Nope'])
    assert out.returncode == 0, out.stderr
    with open(os.path.join(get_package_share_directory('amph_msgs'), 'srv',
                           'Retrain.srv')) as stream:
        assert out.stdout == stream.read().rstrip('\n') + '\n'
    assert 'string data' in short.stdout.splitlines()
    assert 'std_msgs/Header header\n\tbuiltin_interfaces/Time stamp\n\t\tint32 sec\n' \
        in nested.stdout
    assert missing.returncode == 1
    assert missing.stderr.strip() == "Could not find the interface 'amph_msgs/msg/Nope'"


@pytest.fixture
def demo_prefix(tmp_path):
    """An ament prefix with package demo_pkg and lib/demo_pkg/demo_exe (exits 3)."""
    marker = tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'demo_pkg'
    marker.parent.mkdir(parents=True)
    marker.write_text('')
    exe = tmp_path / 'lib' / 'demo_pkg' / 'demo_exe'
    exe.parent.mkdir(parents=True)
    exe.write_text('#!/bin/sh\necho "args: $*"\necho "FOO=$FOO"\nexit 3\n')
    exe.chmod(0o755)
    (tmp_path / 'lib' / 'demo_pkg' / 'not_executable').write_text('#!/bin/sh\n')
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = f"{tmp_path}{os.pathsep}{env.get('AMENT_PREFIX_PATH', '')}"
    return env


def test_run_passes_args_and_exit_code(demo_prefix):
    out = ros2('run', 'demo_pkg', 'demo_exe', 'a', '--flag', '--ros-args', '-p', 'x:=1',
               env=demo_prefix)
    assert out.returncode == 3
    assert out.stdout.splitlines()[0] == 'args: a --flag --ros-args -p x:=1'
    assert '[ros2run] Process exited with failure 3' in out.stdout
    prefixed = ros2('run', '--prefix', 'env FOO=bar', 'demo_pkg', 'demo_exe', env=demo_prefix)
    assert prefixed.returncode == 3 and 'FOO=bar' in prefixed.stdout.splitlines()


def test_run_errors(demo_prefix):
    no_pkg, no_exe, not_exec = ros2_all(['run', 'no_such_pkg', 'x'],
                                        ['run', 'demo_pkg', 'missing'],
                                        ['run', 'demo_pkg', 'not_executable'], env=demo_prefix)
    assert (no_pkg.returncode, no_pkg.stderr) == (1, "Package 'no_such_pkg' not found\n")
    assert (no_exe.returncode, no_exe.stderr) == (1, 'No executable found\n')
    assert (not_exec.returncode, not_exec.stderr) == (1, 'No executable found\n')
