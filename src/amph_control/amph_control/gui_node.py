"""ROS 2 node of the operator touchscreen GUI (`ros2 run amph_control gui`).

Subscribes /camera/image_raw (sensor-data QoS), /grasp/prediction, /nlu/result, and
/hand/status and /grasp/model (both transient local, as their publishers); publishes
/grasp/label and /hand/command (source "gui") and /nlu/text; calls /trainer/retrain
asynchronously.

Threads: rclpy spins in a background thread; its callbacks only emit Qt signals of a
`RosBridge`, which Qt delivers (queued) on the Qt thread, where the presenter and the
window are updated. Button presses publish from the Qt thread (rclpy publishers and
call_async are safe to use from another thread than the one spinning).
"""

import os
import sys
import time

from amph_common import ACTIONS
from amph_common.spinning import ExecutorThread
from amph_msgs.msg import (GraspLabel, GraspModel, GraspPrediction, HandCommand, HandStatus,
                           Understanding)
from amph_msgs.srv import Retrain
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from rcl_interfaces.msg import ParameterDescriptor
from sensor_msgs.msg import Image
from std_msgs.msg import String

from amph_control.gui.model import GuiPresenter, image_to_rgb, ImageError
from PySide6.QtCore import QObject, QTimer, Signal
from PySide6.QtWidgets import QApplication


SOURCE = 'gui'
RELIABLE = QoSProfile(depth=10)
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS_QOS = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class RosBridge(QObject):
    """Signals carrying ROS callbacks' data from the spinning thread to the Qt thread."""

    frame = Signal(object)          # (h, w, 3) uint8 RGB numpy array
    cameraError = Signal(str)
    prediction = Signal(object)     # amph_msgs/GraspPrediction
    status = Signal(object)         # amph_msgs/HandStatus
    nlu = Signal(object)            # amph_msgs/Understanding
    model = Signal(object)          # amph_msgs/GraspModel
    retrainDone = Signal(object)    # rclpy Future of a Retrain call


class GuiNode(Node):
    """The GUI's ROS side: subscriptions emit `bridge` signals, send() publishes."""

    def __init__(self, bridge, **kwargs):
        super().__init__('gui', **kwargs)
        self.bridge = bridge
        self.display_rate_hz = self._param(
            'display_rate_hz', 15.0, 'Most camera frames per second drawn (the rest dropped)')
        self.camera_timeout_s = self._param(
            'camera_timeout_s', 2.0, 'Seconds without a camera image before the placeholder')
        self.retrain_timeout_s = self._param(
            'retrain_timeout_s', 900.0, 'Seconds to wait for /trainer/retrain to answer')
        self.adapt_newest = int(self._param(
            'adapt_newest', 0, 'Retrain ADAPT: newest examples to adapt from (0: default)'))
        self.fullscreen = bool(self._param(
            'fullscreen', False, 'Show the window full screen (the forearm touchscreen)'))
        self._last_frame = 0.0
        self._last_image_error = 0.0

        self.label_pub = self.create_publisher(GraspLabel, '/grasp/label', RELIABLE)
        self.command_pub = self.create_publisher(HandCommand, '/hand/command', RELIABLE)
        self.text_pub = self.create_publisher(String, '/nlu/text', RELIABLE)
        self.retrain_client = self.create_client(Retrain, '/trainer/retrain')
        self.create_subscription(Image, '/camera/image_raw', self._on_image,
                                 qos_profile_sensor_data)
        # rclpy inspects callbacks' signatures, which Qt's emit has none of: wrap them.
        self.create_subscription(GraspPrediction, '/grasp/prediction',
                                 lambda msg: bridge.prediction.emit(msg), RELIABLE)
        # The hand controller latches its status (transient local, its only publisher):
        # a GUI started later shows the hand's state at once.
        self.create_subscription(HandStatus, '/hand/status',
                                 lambda msg: bridge.status.emit(msg), STATUS_QOS)
        self.create_subscription(Understanding, '/nlu/result',
                                 lambda msg: bridge.nlu.emit(msg), RELIABLE)
        self.create_subscription(GraspModel, '/grasp/model',
                                 lambda msg: bridge.model.emit(msg), LATCHED)

    def _param(self, name, default, description):
        return self.declare_parameter(
            name, default, ParameterDescriptor(description=description)).value

    def _on_image(self, msg):
        now = time.monotonic()
        if self.display_rate_hz > 0 and now - self._last_frame < 1.0 / self.display_rate_hz:
            return
        try:
            rgb = image_to_rgb(msg.encoding, msg.width, msg.height, msg.step, msg.data)
        except ImageError as exc:
            if now - self._last_image_error >= 1.0:   # throttled: the stream may be 30 Hz
                self._last_image_error = now
                self.get_logger().error(f'camera: {exc}')
                self.bridge.cameraError.emit(f'camera: {exc}')
            return
        self._last_frame = now
        self.bridge.frame.emit(rgb)

    def send(self, outgoing):
        """Publish one model.Outgoing; return a warning when nobody listens, else None."""
        stamp = self.get_clock().now().to_msg()
        if outgoing.kind == 'label':
            msg = GraspLabel(grasp=outgoing.grasp, source=SOURCE,
                             correction=outgoing.correction)
            # stamp zero: "the frame of the most recent grasp decision, or the current one"
            self.label_pub.publish(msg)
            if self.label_pub.get_subscription_count() == 0:
                return 'no example collector listens on /grasp/label: the example is not stored'
        elif outgoing.kind == 'command':
            msg = HandCommand(action=ACTIONS.index(outgoing.action), grasp=outgoing.grasp,
                              source=SOURCE)
            msg.header.stamp = stamp
            self.command_pub.publish(msg)
            if self.command_pub.get_subscription_count() == 0:
                return 'no hand controller listens on /hand/command: the hand did not move'
        elif outgoing.kind == 'text':
            self.text_pub.publish(String(data=outgoing.text))
            if self.text_pub.get_subscription_count() == 0:
                return 'the language node is not running (/nlu/text has no subscriber)'
        return None

    def request_retrain(self, mode):
        """Call /trainer/retrain without blocking; return an error line or None."""
        if not self.retrain_client.service_is_ready():
            return 'the trainer is not running (/trainer/retrain is not available)'
        request = Retrain.Request(mode=Retrain.Request.ADAPT if mode == 'adapt'
                                  else Retrain.Request.FULL,
                                  newest=self.adapt_newest if mode == 'adapt' else 0)
        future = self.retrain_client.call_async(request)
        future.add_done_callback(lambda done: self.bridge.retrainDone.emit(done))
        return None


class OperatorGui:
    """The GUI put together: node + presenter + window, wired through the bridge."""

    def __init__(self, context=None, window=None, node_args=None):
        from amph_control.gui.widgets import OperatorWindow
        self.bridge = RosBridge()
        self.node = GuiNode(self.bridge, context=context, **(node_args or {}))
        self.presenter = GuiPresenter()
        self.window = window or OperatorWindow()
        self._frame_time = None
        self._model_shown = False
        self._spinner = None

        w, b = self.window, self.bridge
        w.graspPressed.connect(self.on_grasp)
        w.actionPressed.connect(self.on_action)
        w.textSubmitted.connect(self.on_text)
        w.retrainPressed.connect(self.on_retrain)
        b.frame.connect(self.on_frame)
        b.cameraError.connect(w.show_camera_error)
        b.prediction.connect(self.on_prediction)
        b.status.connect(self.on_status)
        b.nlu.connect(self.on_nlu)
        b.model.connect(self.on_model)
        b.retrainDone.connect(self.on_retrain_done)
        self.timer = QTimer()
        self.timer.setInterval(250)
        self.timer.timeout.connect(self.tick)
        self.timer.start()
        w.show_status(self.presenter.status_text())

    # ---- spinning ----------------------------------------------------------------------

    def start(self):
        """Spin the node in a background thread."""
        executor = SingleThreadedExecutor(context=self.node.context)
        executor.add_node(self.node)
        self._spinner = ExecutorThread(executor, name='gui-ros').start()

    def shutdown(self):
        """Stop the timer and the spinning thread, destroy the node."""
        self.timer.stop()
        if self._spinner is not None:
            self._spinner.stop(timeout=2.0)
        self.node.destroy_node()

    # ---- the wearer's inputs (Qt thread) -----------------------------------------------

    def _send_all(self, outgoing, line):
        self.window.add_feedback(line)
        for item in outgoing:
            warning = self.node.send(item)
            if warning:
                self.window.add_feedback(self.presenter.error(warning))

    def on_grasp(self, grasp):
        """Label the view, then command the grasp of a grasp button."""
        self._send_all(*self.presenter.grasp_pressed(grasp))

    def on_action(self, action):
        """Send OPEN, STOP or POWER DOWN."""
        self._send_all(*self.presenter.action_pressed(action))

    def on_text(self, text):
        """Send a sentence from the text box to the NLU."""
        self._send_all(*self.presenter.text_submitted(text))

    def on_retrain(self, mode):
        """Call the trainer for a retrain button, without blocking the screen."""
        allowed, line = self.presenter.retrain_requested(mode)
        self.window.add_feedback(line)
        if not allowed:
            return
        error = self.node.request_retrain(mode)
        if error:
            view, line = self.presenter.retrain_error(error)
            self.window.add_feedback(line)
        else:
            view = self.presenter.retrain_progress()
        self.window.show_retrain(view)

    # ---- what the system reports (Qt thread) -------------------------------------------

    def on_frame(self, rgb):
        """Draw a camera frame."""
        self.window.show_frame(rgb)
        self._frame_time = time.monotonic()

    def on_prediction(self, msg):
        """Show the classifier's decision."""
        try:
            view = self.presenter.prediction_received(msg.grasp, msg.posteriors,
                                                      msg.model_version, msg.inference_ms)
        except ValueError as exc:
            self.node.get_logger().error(f'/grasp/prediction: {exc}')
            return
        self.window.show_prediction(view)
        if not self._model_shown and view.model_version:
            self.window.show_model(f'Model {view.model_version} (from the classifier)')

    def on_status(self, msg):
        """Show the hand's state; its message goes to the feedback box when it changes."""
        text, line = self.presenter.status_received(msg.state, msg.active_grasp, msg.source,
                                                    msg.message, msg.motors_enabled)
        self.window.show_status(text, self.presenter.status['active_grasp'])
        self.window.add_feedback(line)

    def on_nlu(self, msg):
        """Show what the language pipeline understood."""
        text, line = self.presenter.nlu_received(msg.text, msg.action, msg.grasp, msg.failure,
                                                 msg.failure_reason, msg.confidence)
        self.window.show_nlu(text)
        self.window.add_feedback(line)

    def on_model(self, msg):
        """Show the model version in use."""
        text, line = self.presenter.model_received(msg.version, msg.num_examples,
                                                   msg.class_names, msg.per_class_accuracy)
        self.window.show_model(text)
        self.window.add_feedback(line)
        self._model_shown = True

    def on_retrain_done(self, future):
        """Show the trainer's answer (or why the call failed)."""
        if self.presenter.retrain_started is None:
            return      # already reported as timed out
        try:
            response = future.result()
        except Exception as exc:  # noqa: B902 - any failure of the call is shown, not raised
            view, line = self.presenter.retrain_error(f'{type(exc).__name__}: {exc}')
        else:
            if response is None:
                view, line = self.presenter.retrain_error('the call was cancelled')
            else:
                view, line = self.presenter.retrain_finished(
                    response.success, response.message, response.version,
                    response.per_class_accuracy, response.duration_s)
        self.window.show_retrain(view)
        self.window.add_feedback(line)

    def tick(self):
        """Every 250 ms: camera placeholder after a silence, retrain progress and timeout."""
        if (self._frame_time is not None
                and time.monotonic() - self._frame_time > self.node.camera_timeout_s):
            self._frame_time = None
            self.window.show_placeholder(
                f'No camera image for {self.node.camera_timeout_s:g} s')
        view = self.presenter.retrain_progress()
        if view.busy:
            started = self.presenter.retrain_started
            if time.monotonic() - started > self.node.retrain_timeout_s:
                view, line = self.presenter.retrain_error(
                    f'no answer from the trainer in {self.node.retrain_timeout_s:g} s')
                self.window.add_feedback(line)
            self.window.show_retrain(view)


def display_error(environ=None, platform=None):
    """Return why Qt could not open a screen here (one line), or None when it can.

    Qt aborts the process when its platform plugin finds no display, so the node checks
    first: xcb needs DISPLAY, wayland needs WAYLAND_DISPLAY; offscreen, eglfs, linuxfb
    (a framebuffer touchscreen) and vnc need neither. Unset means xcb or wayland on Linux.
    """
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if not platform.startswith('linux'):
        return None
    plugin = environ.get('QT_QPA_PLATFORM', '').split(':')[0].strip().lower()
    has_x = bool(environ.get('DISPLAY'))
    has_wayland = bool(environ.get('WAYLAND_DISPLAY'))
    hint = ('set QT_QPA_PLATFORM=eglfs or linuxfb for a framebuffer touchscreen, '
            'or offscreen to run without a screen')
    if plugin == 'xcb' and not has_x:
        return f'no display: QT_QPA_PLATFORM=xcb but DISPLAY is unset ({hint})'
    if plugin.startswith('wayland') and not has_wayland:
        return f'no display: QT_QPA_PLATFORM={plugin} but WAYLAND_DISPLAY is unset ({hint})'
    if not plugin and not (has_x or has_wayland):
        return f'no display: DISPLAY and WAYLAND_DISPLAY are unset ({hint})'
    return None


def main(args=None):
    """Run the GUI: `ros2 run amph_control gui [--ros-args -p fullscreen:=true]`."""
    problem = display_error()
    if problem:
        print(f'gui: {problem}', file=sys.stderr)
        return 1
    from rclpy.exceptions import ParameterException
    rclpy.init(args=args)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    try:
        gui = OperatorGui()
    except ParameterException as exc:    # `-p fullscreen:=yes`: one line, not a traceback
        print(f'gui: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    gui.start()
    if gui.node.fullscreen:
        gui.window.showFullScreen()
    else:
        gui.window.show()
    import signal
    signal.signal(signal.SIGINT, lambda *_: app.quit())
    signal.signal(signal.SIGTERM, lambda *_: app.quit())
    keepalive = QTimer()          # lets Python run its signal handlers inside Qt's loop
    keepalive.timeout.connect(lambda: None)
    keepalive.start(200)
    try:
        app.exec()
    finally:
        gui.shutdown()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == '__main__':
    sys.exit(main())
