"""The GUI (window + node) offscreen with pytest-qt against real rclpy nodes.

A recorder node listens to what the GUI sends and publishes what the GUI shows; a fake
trainer node answers /trainer/retrain. Everything runs in this process on the package's
isolated ROS domain.
"""

import os
import threading
import time

os.environ['QT_QPA_PLATFORM'] = 'offscreen'   # before pytest-qt creates the QApplication

from amph_common import GRASPS  # noqa: E402
from amph_common.spinning import ExecutorThread  # noqa: E402
from amph_control.gui_node import OperatorGui  # noqa: E402
from amph_msgs.msg import (GraspLabel, GraspModel, GraspPrediction, HandCommand,  # noqa: E402
                           HandStatus, Understanding)
from amph_msgs.srv import Retrain  # noqa: E402
import numpy as np  # noqa: E402
from PySide6.QtCore import Qt  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import (DurabilityPolicy, QoSProfile,  # noqa: E402
                       qos_profile_sensor_data)
from sensor_msgs.msg import Image  # noqa: E402
from std_msgs.msg import String  # noqa: E402

WAIT_MS = 8000


class Recorder(Node):
    """Records /grasp/label, /hand/command and /nlu/text; publishes the GUI's inputs."""

    def __init__(self, context):
        super().__init__('gui_test_recorder', context=context)
        self.lock = threading.Lock()
        self.labels, self.commands, self.texts = [], [], []
        self.create_subscription(GraspLabel, '/grasp/label', self._keep(self.labels), 10)
        self.create_subscription(HandCommand, '/hand/command', self._keep(self.commands), 10)
        self.create_subscription(String, '/nlu/text', self._keep(self.texts), 10)
        self.image_pub = self.create_publisher(Image, '/camera/image_raw',
                                               qos_profile_sensor_data)
        self.prediction_pub = self.create_publisher(GraspPrediction, '/grasp/prediction', 10)
        self.status_pub = self.create_publisher(  # latched, as the hand controller's
            HandStatus, '/hand/status',
            QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.nlu_pub = self.create_publisher(Understanding, '/nlu/result', 10)
        self.model_pub = self.create_publisher(
            GraspModel, '/grasp/model',
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _keep(self, bucket):
        def callback(msg):
            with self.lock:
                bucket.append(msg)
        return callback

    def count(self, bucket):
        with self.lock:
            return len(bucket)


class FakeTrainer(Node):
    """Answers /trainer/retrain after a short delay: ADAPT succeeds, FULL fails."""

    def __init__(self, context, delay=0.6):
        super().__init__('fake_trainer', context=context)
        self.delay = delay
        self.requests = []
        self.create_service(Retrain, '/trainer/retrain', self._serve)

    def _serve(self, request, response):
        self.requests.append((request.mode, request.newest))
        time.sleep(self.delay)
        if request.mode == Retrain.Request.ADAPT:
            response.success = True
            response.message = 'adapted from 12 examples'
            response.version = 'v0007-adapt'
            response.per_class_accuracy = [0.9, 0.8, 0.7, 0.9, 0.8, 0.7]
            response.duration_s = self.delay
        else:
            response.success = False
            response.message = 'only 3 stored examples; need at least 6'
        return response


class Spinner:
    """Spin one node in a background thread."""

    def __init__(self, node):
        self.executor = SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.thread = ExecutorThread(self.executor).start()

    def stop(self):
        self.thread.stop(timeout=2.0)


@pytest.fixture(scope='module')
def ros():
    context = rclpy.Context()
    rclpy.init(context=context)
    recorder = Recorder(context)
    spinner = Spinner(recorder)
    yield context, recorder
    spinner.stop()
    recorder.destroy_node()
    rclpy.shutdown(context=context)


def make_gui(qtbot, context, **params):
    overrides = [rclpy.parameter.Parameter(k, value=v) for k, v in params.items()]
    gui = OperatorGui(context=context, node_args={'parameter_overrides': overrides})
    qtbot.addWidget(gui.window)
    gui.window.show()
    gui.start()
    return gui


@pytest.fixture
def gui(qtbot, ros):
    context, recorder = ros
    gui = make_gui(qtbot, context, camera_timeout_s=0.6)
    qtbot.waitUntil(lambda: gui.node.command_pub.get_subscription_count() > 0
                    and gui.node.label_pub.get_subscription_count() > 0
                    and gui.node.text_pub.get_subscription_count() > 0
                    and recorder.status_pub.get_subscription_count() > 0
                    and recorder.image_pub.get_subscription_count() > 0, timeout=WAIT_MS)
    yield gui
    gui.shutdown()


def click(qtbot, button):
    qtbot.mouseClick(button, Qt.LeftButton)


def image(width, height, encoding='rgb8', value=0, data=None):
    channels = 1 if encoding == 'mono8' else 3
    msg = Image(width=width, height=height, encoding=encoding, step=width * channels)
    msg.data = data if data is not None else bytes([value]) * (width * height * channels)
    return msg


def test_window_fits_the_touchscreen_with_large_targets(gui):
    w = gui.window
    assert (w.width(), w.height()) == (800, 480)
    buttons = list(w.grasp_buttons.values()) + list(w.action_buttons.values())
    assert len(buttons) == 9
    for button in buttons:
        assert button.height() >= 60 and button.width() >= 100, button.objectName()
        geo = button.geometry()
        top_left = button.mapTo(w, geo.topLeft() - geo.topLeft())
        assert 0 <= top_left.x() and top_left.x() + geo.width() <= 800
        assert 0 <= top_left.y() and top_left.y() + geo.height() <= 480
    assert w.feedback.isReadOnly()


def test_each_grasp_button_publishes_a_label_and_a_grasp_command(qtbot, gui, ros):
    _, rec = ros
    for grasp in GRASPS:
        labels, commands = rec.count(rec.labels), rec.count(rec.commands)
        click(qtbot, gui.window.grasp_buttons[grasp])
        qtbot.waitUntil(lambda: rec.count(rec.labels) == labels + 1
                        and rec.count(rec.commands) == commands + 1, timeout=WAIT_MS)
        label, command = rec.labels[-1], rec.commands[-1]
        assert (label.grasp, label.source) == (grasp, 'gui')
        assert command.action == HandCommand.GRASP
        assert (command.grasp, command.source) == (grasp, 'gui')
        assert f'{grasp} grasp' in gui.window.feedback_text().splitlines()[-1]


def test_open_stop_power_down_buttons_publish_their_commands(qtbot, gui, ros):
    _, rec = ros
    for name, action in (('open', HandCommand.OPEN), ('stop', HandCommand.STOP),
                         ('power_down', HandCommand.POWER_DOWN)):
        before = rec.count(rec.commands)
        labels = rec.count(rec.labels)
        click(qtbot, gui.window.action_buttons[name])
        qtbot.waitUntil(lambda: rec.count(rec.commands) == before + 1, timeout=WAIT_MS)
        assert rec.commands[-1].action == action and rec.commands[-1].source == 'gui'
        assert rec.count(rec.labels) == labels      # no label for these
    assert 'power down' in gui.window.feedback_text()
    assert 'listens' not in gui.window.feedback_text()     # the recorder listens to both


def test_text_box_sends_the_sentence_to_nlu(qtbot, gui, ros):
    _, rec = ros
    before = rec.count(rec.texts)
    qtbot.keyClicks(gui.window.text_input, 'perform a tripod grasp')
    click(qtbot, gui.window.send)
    qtbot.waitUntil(lambda: rec.count(rec.texts) == before + 1, timeout=WAIT_MS)
    assert rec.texts[-1].data == 'perform a tripod grasp'
    assert gui.window.text_input.text() == ''
    click(qtbot, gui.window.send)                   # empty: nothing sent, a hint shown
    qtbot.wait(200)
    assert rec.count(rec.texts) == before + 1
    assert 'Type a sentence first' in gui.window.feedback_text()


def test_status_prediction_nlu_and_model_are_shown(qtbot, gui, ros):
    _, rec = ros
    w = gui.window
    threads = set()
    for name in ('show_status', 'show_prediction', 'show_nlu', 'show_model', 'add_feedback'):
        def spy(*args, _real=getattr(w, name)):
            threads.add(threading.get_ident())
            return _real(*args)
        setattr(w, name, spy)
    rec.status_pub.publish(HandStatus(
        state='powered_down', active_grasp='', source='gui', motors_enabled=False,
        message='Refused the pinch grasp: the motors are off, press OPEN first.'))
    qtbot.waitUntil(lambda: 'powered down' in w.status.text(), timeout=WAIT_MS)
    assert 'motors off' in w.status.text()
    assert 'Refused the pinch grasp' in w.feedback_text()

    rec.status_pub.publish(HandStatus(state='holding', active_grasp='hook', source='emg',
                                      motors_enabled=True, message='Holding a hook grasp.'))
    qtbot.waitUntil(lambda: 'holding hook' in w.status.text(), timeout=WAIT_MS)
    assert w.grasp_buttons['hook'].property('active') == 'true'
    assert w.grasp_buttons['pinch'].property('active') == 'false'

    pred = GraspPrediction(grasp_id=4, grasp='pinch', model_version='v0003',
                           inference_ms=2.0)
    pred.posteriors = [0.05, 0.05, 0.05, 0.05, 0.7, 0.1]
    rec.prediction_pub.publish(pred)
    qtbot.waitUntil(lambda: 'pinch 70%' in w.prediction.text(), timeout=WAIT_MS)
    assert [w.prob_bars[g].value() for g in GRASPS] == [5, 5, 5, 5, 70, 10]
    assert 'v0003' in w.model.text()
    bad = GraspPrediction(grasp='pinch')
    bad.posteriors = [float('nan')] * 6
    rec.prediction_pub.publish(bad)                 # bad input: logged, view kept
    qtbot.wait(300)
    assert 'pinch 70%' in w.prediction.text()

    rec.nlu_pub.publish(Understanding(text='perform a spherical grasp', action='grasp',
                                      grasp='spherical', confidence=0.95))
    qtbot.waitUntil(lambda: 'spherical grasp' in w.nlu.text(), timeout=WAIT_MS)
    rec.nlu_pub.publish(Understanding(text='grab the florp', failure='parse',
                                      failure_reason='unknown word "florp"'))
    qtbot.waitUntil(lambda: 'not understood' in w.nlu.text(), timeout=WAIT_MS)
    assert 'unknown word "florp"' in w.feedback_text()

    model = GraspModel(version='v0009-full', architecture='paper_mlp', num_examples=321,
                       class_names=list(GRASPS))
    model.per_class_accuracy = [0.9] * 6
    rec.model_pub.publish(model)
    qtbot.waitUntil(lambda: 'v0009-full' in w.model.text(), timeout=WAIT_MS)
    assert '321 examples' in w.model.text()
    assert threads == {threading.main_thread().ident}   # widgets touched on the Qt thread only


def test_camera_feed_placeholder_and_bad_images(qtbot, gui, ros):
    _, rec = ros
    w = gui.window
    assert w.has_frame() is None and w.camera.text() == 'No camera'
    rec.image_pub.publish(image(80, 60, 'rgb8', 200))
    qtbot.waitUntil(lambda: w.has_frame() == (80, 60), timeout=WAIT_MS)
    pixel = w.camera.pixmap().toImage().pixelColor(160, 120)
    assert (pixel.red(), pixel.green(), pixel.blue()) == (200, 200, 200)

    for bad in (image(80, 60, data=bytes(100)), image(0, 0, data=b''),
                image(4, 4, 'yuv422', data=bytes(32))):
        rec.image_pub.publish(bad)
        time.sleep(0.05)
    qtbot.waitUntil(lambda: 'camera:' in w.camera_note.text(), timeout=WAIT_MS)
    assert w.has_frame() == (80, 60)                # the last good frame stays

    time.sleep(0.1)                                 # past the display rate limit
    rec.image_pub.publish(image(64, 48, 'mono8', 30))
    qtbot.waitUntil(lambda: w.has_frame() == (64, 48), timeout=WAIT_MS)
    assert w.camera_note.text() == ''
    data = np.zeros((10, 10, 3), np.uint8)
    data[:, :, 0] = 255                             # blue in BGR
    time.sleep(0.1)
    rec.image_pub.publish(image(10, 10, 'bgr8', data=data.tobytes()))
    qtbot.waitUntil(lambda: w.has_frame() == (10, 10), timeout=WAIT_MS)
    pixel = w.camera.pixmap().toImage().pixelColor(100, 100)
    assert (pixel.red(), pixel.green(), pixel.blue()) == (0, 0, 255)

    qtbot.waitUntil(lambda: w.has_frame() is None, timeout=WAIT_MS)   # camera went silent
    assert 'No camera image' in w.camera.text()


def test_retrain_without_trainer_then_success_then_refusal(qtbot, gui, ros):
    context, _ = ros
    w = gui.window
    click(qtbot, w.retrain_buttons['adapt'])
    assert 'trainer is not running' in w.feedback_text()
    assert w.retrain_buttons['adapt'].isEnabled()

    trainer = FakeTrainer(context)
    spinner = Spinner(trainer)
    try:
        qtbot.waitUntil(gui.node.retrain_client.service_is_ready, timeout=WAIT_MS)
        click(qtbot, w.retrain_buttons['adapt'])
        assert w.retrain_progress.maximum() == 0          # busy indicator
        assert not w.retrain_buttons['full'].isEnabled()
        qtbot.waitUntil(lambda: 'Training' in w.retrain_progress.format(), timeout=WAIT_MS)
        qtbot.waitUntil(lambda: 'v0007-adapt' in w.retrain_progress.format(),
                        timeout=WAIT_MS)
        assert w.retrain_buttons['full'].isEnabled()
        assert 'New model v0007-adapt' in w.feedback_text()
        assert '80%' in w.feedback_text()
        assert trainer.requests[-1][0] == Retrain.Request.ADAPT

        click(qtbot, w.retrain_buttons['full'])
        qtbot.waitUntil(lambda: 'need at least 6' in w.feedback_text(), timeout=WAIT_MS)
        assert w.retrain_progress.format() == 'Retraining failed'
        assert trainer.requests[-1][0] == Retrain.Request.FULL
    finally:
        spinner.stop()
        trainer.destroy_node()


def test_nobody_listening_is_reported(qtbot, ros):
    context, _ = ros
    gui = OperatorGui(context=context, node_args={
        'cli_args': ['--ros-args', '-r', '/hand/command:=/gui_test/nowhere']})
    qtbot.addWidget(gui.window)
    gui.start()
    try:
        click(qtbot, gui.window.action_buttons['stop'])
        assert 'no hand controller listens' in gui.window.feedback_text()
    finally:
        gui.shutdown()


def test_offscreen_screenshot_renders_the_whole_screen(qtbot, tmp_path):
    from amph_control.gui.screenshot import render
    path = str(tmp_path / 'gui.png')
    assert render(path) == (800, 480)
    from PySide6.QtGui import QImage
    shot = QImage(path)
    assert (shot.width(), shot.height()) == (800, 480)
    stop = shot.pixelColor(560, 167)                 # the red STOP button
    assert stop.red() > 180 and stop.green() < 90
