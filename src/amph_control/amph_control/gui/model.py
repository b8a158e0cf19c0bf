"""The operator GUI's presenter: what the touchscreen shows and what its buttons send.

Plain Python (no rclpy, no Qt), so it is tested alone. The Qt window (widgets.py) only
draws what this module computes, and the node (gui_node.py) only turns the `Outgoing`
intents into messages and the messages into the plain arguments taken here.

Everything is driven from the Qt thread; nothing here is thread-safe on purpose.
"""

from collections import deque
from dataclasses import dataclass
import math
import time

import numpy as np

from amph_common import ACTIONS, GRASPS

#: Image encodings the live view understands (sensor_msgs/Image names).
ENCODINGS = {'rgb8': 3, 'bgr8': 3, 'mono8': 1}

#: Hand states during which a grasp button corrects the grasp being executed.
_BUSY_STATES = ('grasping', 'holding')

#: Wording of each action for the feedback box.
_ACTION_WORDS = {
    'open': 'open the hand',
    'close': 'close the hand',
    'stop': 'stop every motor',
    'power_down': 'open fully and power down the motors',
}


class ImageError(ValueError):
    """A camera image the live view cannot show (one-line message)."""


def image_to_rgb(encoding, width, height, step, data):
    """Return an (height, width, 3) uint8 RGB array of a sensor_msgs/Image's fields.

    Raises ImageError with a one-line reason on an unknown encoding, a zero or negative
    size, a step shorter than a row, or a data buffer shorter than step * height.
    """
    enc = str(encoding).strip().lower()
    if enc not in ENCODINGS:
        raise ImageError(f'unsupported image encoding {encoding!r}; '
                         f'expected one of {", ".join(ENCODINGS)}')
    width, height, step = int(width), int(height), int(step)
    if width <= 0 or height <= 0:
        raise ImageError(f'image size {width}x{height} is empty')
    channels = ENCODINGS[enc]
    row = width * channels
    if step == 0:
        step = row
    if step < row:
        raise ImageError(f'image step {step} is shorter than a row of {row} bytes '
                         f'({width}x{height} {enc})')
    buffer = np.frombuffer(bytes(data), dtype=np.uint8)
    if buffer.size < step * height:
        raise ImageError(f'image data has {buffer.size} bytes, {width}x{height} {enc} '
                         f'needs {step * height}')
    rows = buffer[:step * height].reshape(height, step)[:, :row]
    pixels = rows.reshape(height, width, channels)
    if enc == 'mono8':
        return np.ascontiguousarray(np.repeat(pixels, 3, axis=2))
    if enc == 'bgr8':
        pixels = pixels[:, :, ::-1]
    return np.ascontiguousarray(pixels)


@dataclass(frozen=True)
class Outgoing:
    """One message the GUI sends: a grasp label, a hand command, or a sentence for the NLU."""

    kind: str            # 'label', 'command' or 'text'
    action: str = ''     # for 'command': open, close, grasp, stop, power_down
    grasp: str = ''      # for 'label' and 'command' grasp
    correction: bool = False
    text: str = ''       # for 'text'


@dataclass(frozen=True)
class PredictionView:
    """The classifier's latest decision as the GUI shows it."""

    grasp: str
    posteriors: tuple    # six floats, GRASPS order
    model_version: str
    text: str


@dataclass(frozen=True)
class RetrainView:
    """State of the retraining request: idle, busy (with elapsed seconds) or finished."""

    busy: bool
    text: str


def _clean(text):
    """Return `text` as one stripped line."""
    return ' '.join(str(text).split())


class FeedbackLog:
    """The read-only feedback box: time-stamped lines, newest last, bounded."""

    def __init__(self, max_lines=200, clock=time.localtime):
        self.lines = deque(maxlen=max(1, int(max_lines)))
        self._clock = clock

    def add(self, text):
        """Append one line (prefixed with HH:MM:SS) and return it; empty text is ignored."""
        text = _clean(text)
        if not text:
            return None
        line = time.strftime('%H:%M:%S', self._clock()) + '  ' + text
        self.lines.append(line)
        return line


class GuiPresenter:
    """What the GUI shows and sends, independent of Qt and ROS.

    Every method that reacts to an input returns what the window should show (a line for
    the feedback box, or a view) and, for button presses, the list of `Outgoing` messages.
    """

    def __init__(self, feedback_lines=200, clock=time.monotonic):
        self.feedback = FeedbackLog(feedback_lines)
        self.status = None            # dict of the last /hand/status
        self.prediction = None        # PredictionView
        self.model_version = ''       # from /grasp/model (or the newest prediction)
        self.retrain_started = None   # monotonic time of the pending request, else None
        self._clock = clock

    # ---- the wearer's inputs -------------------------------------------------------------

    def grasp_pressed(self, grasp):
        """Return (outgoing, feedback line) for a grasp button: a label, then a GRASP."""
        grasp = _clean(grasp).lower()
        if grasp not in GRASPS:
            return [], self.feedback.add(
                f'Unknown grasp {grasp!r}; valid grasps: {", ".join(GRASPS)}.')
        correction = self._is_correction(grasp)
        outgoing = [Outgoing('label', grasp=grasp, correction=correction),
                    Outgoing('command', action='grasp', grasp=grasp)]
        why = (f'correcting the {self.status["active_grasp"]} grasp' if correction
               else 'you pressed its button')
        line = self.feedback.add(
            f'Asked the hand for a {grasp} grasp ({why}); the current view is '
            f'stored as a {grasp} example.')
        return outgoing, line

    def action_pressed(self, action):
        """Return (outgoing, feedback line) for the open, stop and power-down buttons."""
        action = _clean(action).lower()
        if action not in ACTIONS or action == 'grasp':
            return [], self.feedback.add(f'Unknown hand action {action!r}.')
        return ([Outgoing('command', action=action)],
                self.feedback.add(f'Asked the hand to {_ACTION_WORDS[action]}.'))

    def text_submitted(self, text):
        """Return (outgoing, feedback line) for a sentence typed into the text box."""
        text = _clean(text)
        if not text:
            return [], self.feedback.add('Type a sentence first, e.g. "perform a pinch grasp".')
        return [Outgoing('text', text=text)], self.feedback.add(f'Sent "{text}" to the '
                                                                'language pipeline.')

    def retrain_requested(self, mode):
        """Return (allowed, feedback line) for a retrain button; refuses while one is busy."""
        if self.retrain_started is not None:
            return False, self.feedback.add('Retraining is already running; please wait.')
        self.retrain_started = self._clock()
        word = 'Adapting the model to the newest examples' if mode == 'adapt' else \
            'Retraining the model on every stored example'
        return True, self.feedback.add(f'{word}...')

    # ---- what the system reports ---------------------------------------------------------

    def status_received(self, state, active_grasp, source, message, motors_enabled):
        """Record /hand/status; return (status text, feedback line or None when unchanged)."""
        status = {'state': _clean(state), 'active_grasp': _clean(active_grasp),
                  'source': _clean(source), 'message': _clean(message),
                  'motors_enabled': bool(motors_enabled)}
        changed = status != self.status
        self.status = status
        text = self.status_text()
        if not changed:
            return text, None
        said = status['message'] or f'the hand is {status["state"].replace("_", " ")}'
        origin = f' [{status["source"]}]' if status['source'] and \
            status['source'] not in said else ''
        return text, self.feedback.add(f'Hand: {said}{origin}')

    def status_text(self):
        """Return the one-line hand state shown under the camera view."""
        if self.status is None:
            return "Hand: waiting for the hand controller's status"
        st = self.status
        text = 'Hand: ' + (st['state'].replace('_', ' ') or 'unknown')
        if st['active_grasp']:
            text += f' {st["active_grasp"]}'
        if st['source']:
            text += f' (by {st["source"]})'
        if not st['motors_enabled']:
            text += ', motors off'
        return text

    def prediction_received(self, grasp, posteriors, model_version, inference_ms=0.0):
        """Record /grasp/prediction; return its PredictionView, or raise ValueError."""
        probs = [float(p) for p in posteriors]
        if len(probs) != len(GRASPS):
            raise ValueError(f'prediction has {len(probs)} posteriors, expected {len(GRASPS)}')
        if not all(math.isfinite(p) for p in probs):
            raise ValueError('prediction posteriors are not finite')
        grasp = _clean(grasp).lower()
        if grasp not in GRASPS:
            grasp = GRASPS[int(np.argmax(probs))]
        version = _clean(model_version)
        best = probs[GRASPS.index(grasp)]
        text = f'Prediction: {grasp} {best * 100:.0f}%'
        if inference_ms and math.isfinite(float(inference_ms)):
            text += f'  {float(inference_ms):.0f} ms'
        self.prediction = PredictionView(grasp, tuple(probs), version, text)
        if version and not self.model_version:
            self.model_version = version
        return self.prediction

    def model_received(self, version, num_examples, class_names, per_class_accuracy):
        """Record /grasp/model; return (model text, feedback line)."""
        self.model_version = _clean(version) or '?'
        accs = [float(a) for a in per_class_accuracy]
        known = [a for a in accs if math.isfinite(a)]
        text = f'Model {self.model_version}: {int(num_examples)} examples'
        if known:
            text += f', mean held-out accuracy {100 * sum(known) / len(known):.0f}%'
        return text, self.feedback.add(f'Classifier model {self.model_version} is in use '
                                       f'({int(num_examples)} training examples).')

    def nlu_received(self, text, action, grasp, failure, failure_reason, confidence):
        """Record /nlu/result; return (short text, feedback line)."""
        heard = _clean(text)
        if _clean(failure):
            reason = _clean(failure_reason) or f'{_clean(failure)} failure'
            short = f'Heard "{heard}": not understood'
            return short, self.feedback.add(f'Did not understand "{heard}": {reason}')
        action = _clean(action)
        meaning = f'{_clean(grasp)} grasp' if action == 'grasp' else action.replace('_', ' ')
        short = f'Heard "{heard}": {meaning} ({float(confidence) * 100:.0f}%)'
        return short, self.feedback.add(f'Understood "{heard}" as: {meaning}.')

    # ---- retraining ----------------------------------------------------------------------

    def retrain_progress(self):
        """Return the RetrainView while a request is pending (elapsed seconds), else idle."""
        if self.retrain_started is None:
            return RetrainView(False, '')
        return RetrainView(True, f'Training... {self._clock() - self.retrain_started:.0f} s')

    def retrain_finished(self, success, message, version, per_class_accuracy, duration_s):
        """Record the trainer's answer; return (RetrainView, feedback line)."""
        self.retrain_started = None
        if not success:
            why = _clean(message) or 'no reason given'
            return (RetrainView(False, 'Retraining failed'),
                    self.feedback.add(f'Retraining failed, the current model is kept: {why}'))
        accs = [float(a) for a in per_class_accuracy if math.isfinite(float(a))]
        acc = f', mean held-out accuracy {100 * sum(accs) / len(accs):.0f}%' if accs else ''
        if _clean(version):
            self.model_version = _clean(version)
        text = f'New model {_clean(version)} in {float(duration_s):.1f} s{acc}'
        return RetrainView(False, text), self.feedback.add(text + '.')

    def retrain_error(self, reason):
        """Record a failed request (no trainer, timeout, exception); return view and line."""
        self.retrain_started = None
        return (RetrainView(False, 'Retraining failed'),
                self.feedback.add(f'Retraining failed: {_clean(reason)}'))

    def error(self, reason):
        """Add an error line to the feedback box and return it."""
        return self.feedback.add(f'Error: {_clean(reason)}')

    def _is_correction(self, grasp):
        st = self.status
        return bool(st and st['state'] in _BUSY_STATES and st['active_grasp']
                    and st['active_grasp'] != grasp)
