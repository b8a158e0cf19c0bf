"""Guided calibration routine fed by the live stream (no rclpy).

For every gesture in turn the wearer is prompted, gets `settle_s` seconds to get into
the gesture (discarded), then holds it for `hold_s` seconds while samples are collected.
Prompts go to `prompt(text)` (the node logs them). Feed samples with `feed(rows)` (with the
stream's sequence number of the first row, so samples the stream lost count as time that
passed and never shift later samples into the next gesture's recording); when
`done`, `data` maps gesture -> (samples, channels) and `apply(model)` refits the model
(or, with realign_only, re-aligns it from the first active gesture).
"""

import math

import numpy as np

DEFAULT_GESTURES = ('rest', 'fist', 'spread', 'wave_in', 'wave_out')
#: apply() refuses a routine in which a gesture recorded under this share of its hold samples
#: (lost packets and non-finite rows are time held, not recorded).
MIN_RECORDED = 0.5


class CalibrationRoutine:
    """State machine of the guided routine; see the module docstring."""

    def __init__(self, gestures=DEFAULT_GESTURES, hold_s=3.0, settle_s=1.0,
                 sample_rate_hz=200.0, realign_only=False, prompt=None):
        """Configure the gesture sequence and timing."""
        gestures = [str(g).strip().lower() for g in gestures if str(g).strip()]
        if not gestures:
            raise ValueError('no gestures to calibrate')
        if len(set(gestures)) != len(gestures):
            raise ValueError('a gesture is listed twice')
        # `not`: NaN fails too, and infinity (which int() cannot take: OverflowError, not
        # caught by the calibrate service, killed the gesture node)
        if not (0 < hold_s < math.inf and 0 <= settle_s < math.inf):
            raise ValueError('hold time must be > 0 and settle time >= 0, both finite')
        if realign_only:
            active = [g for g in gestures if g != 'rest']
            if not active:
                raise ValueError('re-alignment needs an active gesture (fist, spread, ...)')
            gestures = active[:1]
        self.gestures = gestures
        self.realign_only = bool(realign_only)
        self.rate = float(sample_rate_hz)
        self.hold = int(round(hold_s * sample_rate_hz))
        self.settle = int(round(settle_s * sample_rate_hz))
        self.prompt = prompt or (lambda text: None)
        self.data = {}
        self._index = 0
        self._seen = 0
        self._rows = []
        self._next = None    # the sequence number the next sample should have
        self.lost = 0        # samples the stream lost while the routine ran
        self.prompt(self._instruction())

    def _instruction(self):
        g = self.gestures[self._index]
        secs = self.hold / self.rate
        return (f'calibration {self._index + 1}/{len(self.gestures)}: {g.upper()} now, '
                f'hold it for {secs:.1f} s')

    @property
    def done(self):
        """Tell whether every gesture has been recorded."""
        return self._index >= len(self.gestures)

    @property
    def progress(self):
        """Fraction of the routine done, 0..1."""
        per = self.settle + self.hold
        return min(1.0, (self._index * per + self._seen) / (len(self.gestures) * per))

    def feed(self, rows, sequence=None):
        """Take (n, channels) samples of the live stream.

        sequence: the stream's number of the first row (EmgSamples.sequence), or None. A
        jump ahead is samples the stream lost: they count as time held (recording nothing),
        so the wearer's later samples stay in the gesture they were prompted for; rows
        numbered before the next expected one (a repeat) are dropped. A row that is not
        finite is time held too, but not recorded.
        """
        rows = np.asarray(rows, dtype=float)
        if sequence is not None:
            sequence = int(sequence)
            if self._next is not None and sequence < self._next:
                rows, sequence = rows[self._next - sequence:], self._next
            elif self._next is not None and sequence > self._next:
                self.lost += sequence - self._next
                for _ in range(min(sequence - self._next, self._remaining())):
                    self._tick(None)
            self._next = sequence + len(rows)
        for row in rows:
            if self.done:
                return
            self._tick(row if np.all(np.isfinite(row)) else None)

    def _remaining(self):
        """Return how many samples the routine still takes."""
        per = self.settle + self.hold
        return max(0, (len(self.gestures) - self._index) * per - self._seen)

    def _tick(self, row):
        """Advance the routine by one sample, recording `row` if given and holding."""
        if self.done:
            return
        if self._seen >= self.settle and row is not None:
            self._rows.append(row)
        self._seen += 1
        if self._seen >= self.settle + self.hold:
            gesture = self.gestures[self._index]
            self.data[gesture] = np.array(self._rows)
            self._rows, self._seen = [], 0
            self._index += 1
            if self.done:
                self.prompt('calibration: relax, recording complete')
            else:
                self.prompt(self._instruction())

    def apply(self, model):
        """Refit or re-align `model` from the recorded data; return (accuracy, text)."""
        if not self.done:
            raise RuntimeError('calibration is not complete')
        short = [f'{g} {len(d)} of {self.hold}' for g, d in self.data.items()
                 if len(d) < MIN_RECORDED * self.hold]
        if short:
            raise ValueError(f'too few samples arrived ({", ".join(short)}: the stream lost '
                             f'or garbled the rest): calibrate again')
        if self.realign_only:
            info = model.realign(self.data)
            acc = model.accuracy(self.data)
            return acc, (f're-aligned from {", ".join(self.data)}: shift {info["shift"]:g} '
                         f'electrodes{", reversed" if info["flip"] else ""}')
        acc = cross_validated_accuracy(model, self.data)
        info = model.recalibrate(self.data)
        return acc, (f'refit on {", ".join(self.data)}: shift {info.get("shift", 0):g} '
                     f'electrodes{", reversed" if info.get("flip") else ""}')


def cross_validated_accuracy(model, data, folds=2):
    """Window accuracy on each half of the calibration data when refit on the other half."""
    hits = total = 0
    for k in range(folds):
        train, test = {}, {}
        for g, d in data.items():
            parts = np.array_split(np.asarray(d), folds)
            test[g] = parts[k]
            train[g] = np.vstack([p for j, p in enumerate(parts) if j != k])
        trial = model.copy()
        trial.recalibrate(train)
        for g, d in test.items():
            pred = trial.predict(d)
            hits += sum(p == g for p in pred)
            total += len(pred)
    return hits / total if total else float('nan')
