"""Pair a grasp label with the frame that the last grasp decision was made on.

Frames and predictions are keyed by the image stamp (nanoseconds). A decision (the hand
closing with the classifier's grasp) pins the newest frame that had a prediction; a label with
a zero stamp then refers to that frame while the decision is recent, else to the current
frame. A label with a stamp refers to the buffered frame with that stamp.
"""

from collections import OrderedDict
from dataclasses import dataclass


@dataclass
class Resolved:
    """The frame a label refers to and why."""

    stamp_ns: int
    frame: object
    prediction: object
    reason: str  # 'stamp', 'decision' or 'current'


class ExampleCollector:
    """Ring buffer of recent frames and predictions, plus the last decision."""

    def __init__(self, capacity=90, decision_window_s=10.0, stamp_tolerance_s=0.005):
        """Keep `capacity` frames; a decision stays recent for `decision_window_s`."""
        if capacity < 1:
            raise ValueError('capacity must be >= 1')
        self.capacity = int(capacity)
        self.decision_window_ns = int(decision_window_s * 1e9)
        self.tolerance_ns = int(stamp_tolerance_s * 1e9)
        self._frames = OrderedDict()
        self._predictions = OrderedDict()
        self._decision = None  # (time_ns, Resolved)

    def add_frame(self, stamp_ns, frame):
        """Remember a camera frame."""
        self._frames[int(stamp_ns)] = frame
        self._frames.move_to_end(int(stamp_ns))
        while len(self._frames) > self.capacity:
            self._frames.popitem(last=False)

    def add_prediction(self, stamp_ns, prediction):
        """Remember the classifier's prediction for the image with `stamp_ns`."""
        self._predictions[int(stamp_ns)] = prediction
        while len(self._predictions) > self.capacity:
            self._predictions.popitem(last=False)

    def _find(self, stamp_ns):
        if stamp_ns in self._frames:
            return stamp_ns
        best = None
        for s in self._frames:
            if abs(s - stamp_ns) <= self.tolerance_ns and (
                    best is None or abs(s - stamp_ns) < abs(best - stamp_ns)):
                best = s
        return best

    def _prediction_for(self, stamp_ns):
        return self._predictions.get(stamp_ns)

    def latest(self):
        """Return the newest frame as Resolved, or None when there is none."""
        if not self._frames:
            return None
        stamp = next(reversed(self._frames))
        return Resolved(stamp, self._frames[stamp], self._prediction_for(stamp), 'current')

    def mark_decision(self, now_ns):
        """Pin the frame of the newest prediction (or the newest frame) as decided on."""
        chosen = None
        for stamp in reversed(self._predictions):
            if stamp in self._frames:
                chosen = Resolved(stamp, self._frames[stamp], self._predictions[stamp],
                                  'decision')
                break
        if chosen is None:
            chosen = self.latest()
            if chosen is not None:
                chosen.reason = 'decision'
        self._decision = (int(now_ns), chosen) if chosen is not None else None
        return chosen

    def resolve(self, label_stamp_ns, now_ns):
        """Return the Resolved frame a label refers to; LookupError with a reason if none."""
        label_stamp_ns = int(label_stamp_ns)
        if label_stamp_ns:
            found = self._find(label_stamp_ns)
            if found is None:
                raise LookupError(f'no buffered frame with stamp {label_stamp_ns} ns '
                                  f'(buffer holds the last {len(self._frames)} frames)')
            return Resolved(found, self._frames[found], self._prediction_for(found), 'stamp')
        if self._decision is not None and \
                0 <= int(now_ns) - self._decision[0] <= self.decision_window_ns:
            return self._decision[1]
        current = self.latest()
        if current is None:
            raise LookupError('no camera frame received yet')
        return current
