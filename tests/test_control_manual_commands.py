"""The README's `ros2 topic pub --once` lines, typed as a person would, drive a live controller.

The lines are read from src/amph_control/README.md (so the documentation cannot drift from
what is tested) and run with the workspace's `ros2` command against a hand controller node
in this process; a pretend classifier streams fresh predictions so CLOSE has one to use.
The sentence goes through amph_language's NLU node, also live in this process.
"""

import os
import re
import shlex
import shutil
import subprocess
import threading
import time

from amph_control.hand_controller_node import HandControllerNode
from amph_language.nlu_node import NluNode
from amph_msgs.msg import GraspPrediction, HandStatus
from amph_common.testing import wait_until
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
README = os.path.join(TOP, 'src', 'amph_control', 'README.md')
STATUS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def readme_lines():
    """Return the `ros2 topic pub --once` lines of the README's Manual commands section."""
    with open(README, encoding='utf-8') as stream:
        text = stream.read()
    section = text.split('## Manual commands', 1)[1]
    return [line.strip() for line in section.splitlines()
            if line.strip().startswith('ros2 topic pub --once ')]


class Watcher(Node):
    """Streams classifier predictions and records /hand/status and /nlu/text."""

    def __init__(self, context):
        super().__init__('manual_commands_watcher', context=context)
        self.lock = threading.Lock()
        self.statuses = []
        self.texts = []
        self.create_subscription(HandStatus, '/hand/status', self._on_status, STATUS_QOS)
        self.create_subscription(String, '/nlu/text', self._on_text, QoSProfile(depth=10))
        self.prediction_pub = self.create_publisher(GraspPrediction, '/grasp/prediction', 10)
        self.create_timer(0.1, self._predict)

    def _predict(self):
        msg = GraspPrediction(grasp_id=GraspPrediction.SPHERICAL, grasp='spherical')
        msg.posteriors = [0.02, 0.9, 0.02, 0.02, 0.02, 0.02]
        msg.header.stamp = self.get_clock().now().to_msg()
        self.prediction_pub.publish(msg)

    def _on_status(self, msg):
        with self.lock:
            self.statuses.append(msg)

    def _on_text(self, msg):
        with self.lock:
            self.texts.append(msg.data)

    def status(self):
        with self.lock:
            return self.statuses[-1]


def wait_for(condition, timeout=10.0):
    return wait_until(condition, timeout, period=0.01)


def test_readme_lines_drive_a_live_controller():
    lines = readme_lines()
    assert len(lines) == 11, lines
    ros2 = shutil.which('ros2')
    assert ros2, 'no ros2 command: make setup installs tools/ros2cli'
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    controller = HandControllerNode(context=context)
    nlu = NluNode(context=context)
    watcher = Watcher(context)
    for node in (controller, nlu, watcher):
        executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        assert wait_for(lambda: watcher.statuses and controller.core.predictions)

        def typed(line, expect):
            result = subprocess.run(shlex.split(line), capture_output=True, text=True,
                                    timeout=60, env=dict(os.environ))
            assert result.returncode == 0, (line, result.stderr)
            assert wait_for(lambda: expect(watcher.status())), (line, watcher.status())

        grasps = []
        for line in lines:
            payload = line.split('"')[1]
            if line.split()[4] == '/nlu/text':
                sentence = re.search(r"data: '([^']*)'", payload).group(1)
                typed(line, lambda s: s.source == 'nlu' and s.active_grasp == 'tripod'
                      and s.motors_enabled)          # the NLU node commanded the grasp
                assert sentence in watcher.texts
                continue
            action = int(re.search(r'action: (\d)', payload).group(1))
            grasp = re.search(r'grasp: (\w+)', payload)
            assert re.search(r'source: cli', payload)
            if action == 0:
                typed(line, lambda s: s.state in ('open', 'opening') and s.source == 'cli')
            elif action == 1:        # CLOSE picks the streaming classifier's grasp
                typed(line, lambda s: s.state in ('grasping', 'holding')
                      and s.active_grasp == 'spherical' and 'classifier' in s.message)
            elif action == 2:
                grasps.append(grasp.group(1))
                typed(line, lambda s: s.active_grasp == grasp.group(1)
                      and s.state in ('grasping', 'holding'))
            elif action == 3:
                typed(line, lambda s: s.state == 'stopped')
                frozen = list(controller.core.setpoints)
                time.sleep(0.2)
                assert list(controller.core.setpoints) == frozen
            elif action == 4:
                typed(line, lambda s: s.state == 'powered_down' and not s.motors_enabled)
        assert sorted(grasps) == sorted(['cylindrical', 'spherical', 'hook', 'lateral',
                                         'pinch', 'tripod'])
    finally:
        executor.shutdown()
        spinner.join(timeout=5)
        for node in (controller, nlu, watcher):
            node.destroy_node()
        rclpy.shutdown(context=context)
