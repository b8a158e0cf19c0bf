"""Gesture node: /emg/raw -> /emg/gesture (on change) and /hand/command (OPEN/CLOSE).

    ros2 run amph_perception gesture_node --ros-args -p command_map:="fist:close,spread:open"
    ros2 service call /emg/calibrate amph_msgs/srv/Calibrate "{realign_only: true}"

Classifies 200 ms windows every 25 ms (LDA on time-domain features), publishes the gesture
whenever it changes, and commands the hand on the transition into a mapped gesture. A
silent or broken stream times out to rest and never closes the hand; bad samples are
reported (throttled) and skipped. /emg/calibrate runs the guided routine on the live
stream (prompts in the log) and refits, or re-aligns a re-donned armband from one gesture.
"""

import math
import threading
import time

from amph_common import GESTURES
from amph_common.node_main import run_node
from amph_msgs.msg import EmgSamples, Gesture, HandCommand
from amph_msgs.srv import Calibrate
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile

from amph_perception.emg.calibration import CalibrationRoutine
from amph_perception.emg.classifier import DEFAULT_FEATURES, GestureModel
from amph_perception.emg.dataset import default_data_dir, load_recordings
from amph_perception.emg.ros_convert import stream_qos
from amph_perception.emg.stream import GestureTracker, parse_command_map, StreamDecoder

#: Period (s) of the check for a silent stream; a check twice as late finds the node stalled.
CHECK_PERIOD_S = 0.05


def train_default(data_dir, reps, config):
    """Fit a model on the recordings of `data_dir` restricted to repetitions `reps`."""
    recs = load_recordings(data_dir)
    data = {}
    for (rep, gesture), rec in recs.items():
        if not reps or rep in reps:
            data.setdefault(gesture, []).append(rec)
    if not data:
        raise ValueError(f'no recordings of repetitions {sorted(reps)} in {data_dir}')
    return GestureModel(**config).fit(data)


class GestureNode(Node):
    """Thin ROS wrapper around StreamDecoder, GestureTracker and CalibrationRoutine."""

    def __init__(self, **kwargs):
        """Declare parameters, build the model and wire topics, timer and service."""
        super().__init__('gesture', **kwargs)

        def param(name, default, text):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text)).value
        model_path = param('model', '', 'gesture model file (.npz from a calibration); '
                           'empty = train on train_data')
        train_data = param('train_data', '', 'recordings R_<rep>_C_<class>_EMG.csv to '
                           'train on when no model is given (default $AMPH_DATA/libemg)')
        train_reps = param('train_repetitions', '0,1,2',
                           'repetitions of train_data to train on (empty = all)')
        window_ms = param('window_ms', 200.0, 'classification window (ms)')
        increment_ms = param('increment_ms', 25.0, 'window step (ms); 25 ms = every chunk, '
                             'measured 20-25 ms less decision delay than 50 ms')
        features = param('features', ','.join(DEFAULT_FEATURES), 'comma-separated features')
        reject = param('reject_threshold', 0.6, 'posterior below which a window means rest')
        vote = param('majority_vote', 1, 'majority vote over this many windows (1 = off)')
        gap = param('gap_timeout_s', 0.25, 'silence/gap after which the gesture is rest')
        cmap = param('command_map', 'fist:close,spread:open',
                     'gesture:open|close pairs commanding the hand')
        self.save_path = param('save_model', '', 'write the model here after calibration')
        self.cal_gestures = param('calibration_gestures', 'rest,fist,spread,wave_in,wave_out',
                                  'gestures of the guided calibration, in order')
        self.cal_seconds = float(param('calibration_seconds', 3.0,
                                       'seconds to hold each gesture'))
        self.cal_settle = float(param('calibration_settle_s', 1.0,
                                      'seconds to get into each gesture (discarded)'))
        self.frame_id = param('frame_id', 'emg_armband', 'frame_id of /emg/gesture')
        log = self.get_logger()
        try:
            commands = parse_command_map(cmap)
        except ValueError as exc:
            log.error(f'{exc}; using fist:close,spread:open')
            commands = None
        rate = 200.0

        def samples(ms):     # a non-finite time is 0 samples: "window must be >= 3 samples"
            return int(round(ms * rate / 1000)) if math.isfinite(ms) else 0
        config = {'window': samples(window_ms),
                  'increment': samples(increment_ms),
                  'features': tuple(f.strip().upper() for f in features.split(',') if f.strip()),
                  'reject_threshold': float(reject)}
        self.model = None
        try:
            if model_path:
                self.model = GestureModel.load(model_path)
            else:
                reps = {int(r) for r in str(train_reps).split(',') if r.strip()}
                self.model = train_default(train_data or default_data_dir(), reps, config)
        except (ValueError, RuntimeError) as exc:
            log.error(f'no gesture model ({exc}): call /emg/calibrate to make one')
            try:
                self.model = GestureModel(**config)
            except ValueError as exc2:
                log.error(f'{exc2}; using defaults')
                self.model = GestureModel()
        self.vote = vote
        if not 0 < gap < math.inf:      # NaN: a silent stream never timed out to rest
            log.error(f'gap_timeout_s must be finite and > 0 (got {gap}); using 0.25')
            gap = 0.25
        self.gap = gap
        self.tracker = GestureTracker(commands)
        self.decoder = self._decoder(self.model)
        self._lock = threading.Lock()
        self._routine = None
        self._routine_done = threading.Event()
        self.gesture_pub = self.create_publisher(Gesture, '/emg/gesture', QoSProfile(depth=10))
        self.command_pub = self.create_publisher(HandCommand, '/hand/command',
                                                 QoSProfile(depth=10))
        stream_group = MutuallyExclusiveCallbackGroup()
        self.create_subscription(EmgSamples, '/emg/raw', self._on_samples,
                                 stream_qos(), callback_group=stream_group)
        self.create_timer(CHECK_PERIOD_S, self._check, callback_group=stream_group)
        self.create_service(Calibrate, '/emg/calibrate', self._on_calibrate,
                            callback_group=ReentrantCallbackGroup())
        if self.model.fitted:
            log.info(f'gesture model ready: {", ".join(self.model.classes)}; commands '
                     f'{self.tracker.commands}')

    def _decoder(self, model):
        return StreamDecoder(model, vote=self.vote, gap_timeout_s=self.gap, report=self._report,
                             stall_s=2 * CHECK_PERIOD_S)

    def _report(self, kind, text):
        self.get_logger().warning(f'/emg/raw {kind}: {text}', throttle_duration_sec=2.0)

    # ------------------------------------------------------------------ stream
    def _on_samples(self, msg):
        arrival = time.monotonic()
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        n_ch = int(msg.channel_count)
        with self._lock:
            # `not <=`: a NaN rate fails this too (abs(nan - 200) > 1e-3 is False)
            if not abs(float(msg.sample_rate_hz) - self.model.sample_rate_hz) <= 1e-3:
                self._report('rate', f'{msg.sample_rate_hz:g} Hz, the model expects '
                             f'{self.model.sample_rate_hz:g} Hz: skipped')
                return
            data = np.asarray(msg.data, dtype=float)
            if n_ch != self.model.channels or data.size % max(n_ch, 1):
                self._report('channels', f'{n_ch} channels / {data.size} values, expected '
                             f'{self.model.channels} channels: skipped')
                return
            rows = data.reshape(-1, n_ch)
            if self._routine is not None:
                self._routine.feed(rows, msg.sequence)
                if self._routine.done:
                    self._routine_done.set()
            if not self.model.fitted:
                return
            decisions = self.decoder.push(msg.sequence, stamp, rows, n_ch, arrival)
            self._emit(decisions)

    def _check(self):
        with self._lock:
            if self.model.fitted:
                self._emit(self.decoder.check(time.monotonic()))

    def _emit(self, decisions):
        for d in decisions:
            changed, command = self.tracker.update(d)
            if not changed:
                continue
            msg = Gesture()
            secs = int(d.stamp)
            msg.header.stamp.sec = secs
            msg.header.stamp.nanosec = int(round((d.stamp - secs) * 1e9)) % 1000000000
            msg.header.frame_id = self.frame_id
            msg.gesture = GESTURES.index(d.gesture) if d.gesture in GESTURES else 0
            msg.name = d.gesture
            msg.confidence = float(d.confidence)
            self.gesture_pub.publish(msg)
            if command is not None and self._routine is None:
                cmd = HandCommand()
                cmd.header.stamp = self.get_clock().now().to_msg()
                cmd.action = HandCommand.CLOSE if command == 'close' else HandCommand.OPEN
                cmd.source = 'emg'
                self.command_pub.publish(cmd)
                self.get_logger().info(f'{d.gesture} ({d.confidence:.2f}) -> {command}')

    # ------------------------------------------------------------------ calibration
    def _on_calibrate(self, request, response):
        log = self.get_logger()
        gestures = list(request.gestures) or [g for g in self.cal_gestures.split(',')]
        seconds = float(request.seconds_per_gesture) or self.cal_seconds
        # Refusals come before the routine exists: it prompts its first gesture when made,
        # and "BANANA now, hold it" or a second routine's "REST now" misled the wearer.
        with self._lock:
            busy = self._routine is not None
        if busy:
            response.success, response.message = False, 'a calibration is running'
            return response
        try:
            if request.realign_only and not self.model.fitted:
                raise ValueError('there is no model to re-align: run a full calibration')
            unknown = [g for g in (str(g).strip().lower() for g in gestures)
                       if g and g not in GESTURES]
            if unknown:
                raise ValueError(f'unknown gestures {unknown} (known: {", ".join(GESTURES)})')
            routine = CalibrationRoutine(gestures, hold_s=seconds, settle_s=self.cal_settle,
                                         sample_rate_hz=self.model.sample_rate_hz,
                                         realign_only=request.realign_only,
                                         prompt=lambda text: log.info(text))
        except ValueError as exc:
            response.success, response.message = False, f'calibration refused: {exc}'
            log.error(response.message)
            return response
        with self._lock:
            if self._routine is not None:
                response.success, response.message = False, 'a calibration is running'
                return response
            self._routine_done.clear()
            self._routine = routine
        total = len(routine.gestures) * (seconds + self.cal_settle)
        finished = self._routine_done.wait(timeout=total * 1.5 + 3.0)
        try:
            if not finished:
                raise ValueError(f'no EMG stream on /emg/raw: collected '
                                 f'{routine.progress * 100:.0f}% of the routine')
            trial = self.model.copy()
            acc, text = routine.apply(trial)
        except (ValueError, RuntimeError) as exc:
            with self._lock:
                self._routine = None
            response.success, response.message = False, f'calibration failed: {exc}'
            log.error(response.message)
            return response
        with self._lock:
            self.model = trial
            self.decoder = self._decoder(trial)
            self.tracker.disarm()
            self._routine = None
        if self.save_path:
            try:
                trial.save(self.save_path)
            except (OSError, ValueError) as exc:
                log.error(f'could not save the model to {self.save_path}: {exc}')
        response.success = True
        response.accuracy = float(acc)
        response.message = f'{text}; accuracy {acc:.3f}'
        log.info(f'calibration done: {response.message}')
        return response


def main(args=None):
    """Run the node (multi-threaded: calibration waits while the stream flows)."""
    return run_node(GestureNode, 'gesture_node', threads=3, args=args)
