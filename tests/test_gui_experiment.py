"""The paper's first experiment: the touchscreen buttons against the live nodes.

Pressing each of the six grasp buttons ten times must store ten examples under that grasp
and execute that grasp each time; STOP and POWER DOWN must reach the hand controller.

Live nodes in this process (one isolated ROS domain): the operator GUI (offscreen, clicked
with pytest-qt), the real hand controller, the example collector and dataset recorder,
and a synthetic palm camera publishing a distinct 80x60 frame at 20 Hz. The controller
runs the installed posture table with every ramp five times faster, so that the sixty
presses take seconds; the buttons are pressed round robin, so every press moves the hand
to a new posture (a real execution, checked on /hand/setpoints).
"""

import json
import os
import threading

os.environ['QT_QPA_PLATFORM'] = 'offscreen'   # before pytest-qt creates the QApplication

from amph_common import GRASPS  # noqa: E402
from amph_control.gui_node import OperatorGui  # noqa: E402
from amph_control.hand_controller_node import HandControllerNode  # noqa: E402
from amph_control.postures import default_path, load_postures  # noqa: E402
from amph_msgs.msg import HandStatus  # noqa: E402
from amph_perception.dataset_recorder_node import DatasetRecorderNode  # noqa: E402
from amph_perception.example_collector_node import ExampleCollectorNode  # noqa: E402
import cv2  # noqa: E402
import numpy as np  # noqa: E402
from PySide6.QtCore import Qt  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402
import yaml  # noqa: E402

PRESSES = 10
WAIT_MS = 10000


class Camera(Node):
    """A synthetic palm camera: 80x60 rgb8 frames, each with its own counter pattern."""

    def __init__(self, context):
        super().__init__('test_camera', context=context)
        self.pub = self.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
        self.count = 0
        self.create_timer(0.05, self._tick)

    def _tick(self):
        self.count += 1
        rgb = np.zeros((60, 80, 3), np.uint8)
        rgb[:, :, 0] = self.count % 256
        rgb[:, :, 1] = np.arange(80, dtype=np.uint8)[None, :] * 3
        rgb[:, :, 2] = 128
        msg = Image(width=80, height=60, encoding='rgb8', step=240, data=rgb.tobytes())
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = 'palm_camera'
        self.pub.publish(msg)


class Observer(Node):
    """Records /hand/status and the newest /hand/setpoints."""

    def __init__(self, context):
        super().__init__('test_observer', context=context)
        self.lock = threading.Lock()
        self.statuses = []
        self.setpoints = None
        self.create_subscription(HandStatus, '/hand/status', self._status, QoSProfile(depth=50))
        self.create_subscription(JointState, '/hand/setpoints', self._setpoints,
                                 qos_profile_sensor_data)

    def _status(self, msg):
        with self.lock:
            self.statuses.append(msg)

    def _setpoints(self, msg):
        with self.lock:
            self.setpoints = list(msg.position)

    def since(self, index):
        with self.lock:
            return list(self.statuses[index:])

    def mark(self):
        with self.lock:
            return len(self.statuses)


def make_collectors(context, folder):
    """Return the real example collector and dataset recorder nodes (amph_perception)."""
    recorder = DatasetRecorderNode(context=context, parameter_overrides=[
        rclpy.parameter.Parameter('dataset_dir', value=folder)])
    return [ExampleCollectorNode(context=context), recorder]


def fast_postures(folder, factor=5.0):
    """Write the installed posture table with every ramp `factor` times faster."""
    with open(default_path(), encoding='utf-8') as stream:
        table = yaml.safe_load(stream)
    for posture in table['postures'].values():
        posture['speed'] = float(posture['speed']) * factor
    path = os.path.join(folder, 'postures_fast.yaml')
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(table, stream)
    return path


def stored(folder, grasp):
    path = os.path.join(folder, grasp)
    if not os.path.isdir(path):
        return []
    return sorted(f for f in os.listdir(path) if f.endswith('.png'))


@pytest.fixture(scope='module')
def system(tmp_path_factory):
    data_dir = str(tmp_path_factory.mktemp('dataset'))
    postures = fast_postures(str(tmp_path_factory.mktemp('postures')))
    context = rclpy.Context()
    rclpy.init(context=context)
    controller = HandControllerNode(context=context, parameter_overrides=[
        rclpy.parameter.Parameter('postures_file', value=postures)])
    camera = Camera(context)
    observer = Observer(context)
    collectors = make_collectors(context, data_dir)
    # One thread: joining it guarantees no callback still runs when the nodes go.
    executor = SingleThreadedExecutor(context=context)
    for node in [controller, camera, observer] + collectors:
        executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield {'context': context, 'data_dir': data_dir, 'observer': observer,
           'controller': controller}
    executor.shutdown(timeout_sec=3.0)
    thread.join(timeout=5.0)
    for node in [controller, camera, observer] + collectors:
        node.destroy_node()
    rclpy.shutdown(context=context)


@pytest.fixture(scope='module')
def gui(system):
    from pytestqt.qt_compat import qt_api
    app = qt_api.QtWidgets.QApplication.instance() or qt_api.QtWidgets.QApplication([])
    gui = OperatorGui(context=system['context'])
    gui.window.show()
    gui.start()
    yield gui
    gui.shutdown()
    gui.window.close()
    del app


def test_grasp_buttons_store_ten_examples_each_and_execute_the_grasp(qtbot, system, gui):
    obs, data_dir = system['observer'], system['data_dir']
    node = gui.node
    qtbot.waitUntil(lambda: node.command_pub.get_subscription_count() > 0
                    and node.label_pub.get_subscription_count() > 0
                    and gui.window.has_frame() is not None, timeout=WAIT_MS)
    # The GUI started after the controller still shows its (latched) state.
    qtbot.waitUntil(lambda: gui.window.status.text() == 'Hand: open', timeout=WAIT_MS)
    table = load_postures()
    # Round robin, so that every press moves the hand to a new posture (executes it).
    for press in range(PRESSES):
        for grasp in GRASPS:
            mark = obs.mark()
            qtbot.mouseClick(gui.window.grasp_buttons[grasp], Qt.LeftButton)
            # Executed: the controller takes this grasp from the GUI (a short ramp may go
            # straight to holding within one tick), and the setpoints reach its posture.
            qtbot.waitUntil(lambda: any(
                s.state in ('grasping', 'holding') and s.active_grasp == grasp
                and s.source == 'gui' for s in obs.since(mark)), timeout=WAIT_MS)
            qtbot.waitUntil(lambda: obs.since(mark)[-1].state == 'holding', timeout=WAIT_MS)
            targets = list(table[grasp].targets)
            qtbot.waitUntil(lambda: obs.setpoints == pytest.approx(targets, abs=1e-6),
                            timeout=WAIT_MS)
            qtbot.waitUntil(lambda: len(stored(data_dir, grasp)) == press + 1,
                            timeout=WAIT_MS)
            assert obs.since(mark)[-1].active_grasp == grasp
    counts = {g: len(stored(data_dir, g)) for g in GRASPS}
    assert counts == {g: PRESSES for g in GRASPS}
    for grasp in GRASPS:                       # each example is a camera frame, from the GUI
        for name in stored(data_dir, grasp):
            bgr = cv2.imread(os.path.join(data_dir, grasp, name))
            assert bgr.shape == (60, 80, 3) and (bgr[:, :, 0] == 128).all()
            with open(os.path.join(data_dir, grasp, name[:-4] + '.json')) as stream:
                meta = json.load(stream)
            assert meta['source'] == 'gui' and meta['frame_id'] == 'palm_camera'
    qtbot.waitUntil(lambda: f'holding {GRASPS[-1]}' in gui.window.status.text(),
                    timeout=WAIT_MS)


def test_stop_and_power_down_reach_the_controller(qtbot, system, gui):
    obs = system['observer']
    w = gui.window
    mark = obs.mark()
    qtbot.mouseClick(w.action_buttons['open'], Qt.LeftButton)
    qtbot.waitUntil(lambda: any(s.state == 'open' for s in obs.since(mark)), timeout=WAIT_MS)

    mark = obs.mark()
    qtbot.mouseClick(w.grasp_buttons['cylindrical'], Qt.LeftButton)
    qtbot.waitUntil(lambda: any(s.state == 'grasping' for s in obs.since(mark)),
                    timeout=WAIT_MS)
    qtbot.mouseClick(w.action_buttons['stop'], Qt.LeftButton)
    qtbot.waitUntil(lambda: any(s.state == 'stopped' and s.source == 'gui'
                                for s in obs.since(mark)), timeout=WAIT_MS)
    qtbot.waitUntil(lambda: 'stopped' in w.status.text(), timeout=WAIT_MS)
    frozen = list(obs.setpoints)
    qtbot.wait(300)
    assert obs.setpoints == pytest.approx(frozen)           # frozen where it was

    mark = obs.mark()
    qtbot.mouseClick(w.action_buttons['power_down'], Qt.LeftButton)
    qtbot.waitUntil(lambda: any(s.state == 'powered_down' and not s.motors_enabled
                                for s in obs.since(mark)), timeout=WAIT_MS)
    first = obs.since(mark)[0]
    assert first.source == 'gui' and first.state in ('powering_down', 'powered_down')
    assert obs.setpoints == pytest.approx([0.0] * 6, abs=1e-6)   # opened fully first
    qtbot.waitUntil(lambda: 'motors off' in w.status.text(), timeout=WAIT_MS)
    assert 'powered down' in w.feedback_text()
