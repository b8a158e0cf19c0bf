"""Streaming gesture decisions from chunks of raw sEMG (the core of the gesture node).

StreamDecoder takes chunks (sequence number of the first sample, stamp of the first
sample, (n, channels) samples), keeps a sliding window, classifies every `increment`
samples and reports one decision per window. It defends the hand against bad streams:

- wrong channel counts, NaN/inf and saturated samples are skipped and reported;
- repeated samples (sequence going backwards) are dropped, missing ones reported;
- a gap longer than `gap_timeout_s` (in the sequence or in arrival time, see `check`)
  empties the window and decides `rest`; after a gap a whole fresh window is needed
  before anything else, so a gap never produces a close;
- a stall of the decoder's own process is not a silent stream: a `check` that comes more
  than `stall_s` after the decoder last ran (an arrival or a check) cannot tell, because
  samples sent meanwhile may still wait in its queue (an executor runs the timer before
  the subscription), so it starts listening again instead of timing out.

GestureTracker turns decisions into on-change gesture events and hand commands on the
transition into a mapped gesture (default fist -> close, spread -> open).
"""

from collections import Counter, deque

import numpy as np

DEFAULT_COMMANDS = {'fist': 'close', 'spread': 'open'}


def parse_command_map(text):
    """Parse 'fist:close,spread:open' into a dict; ValueError on bad entries."""
    out = {}
    for item in str(text).split(','):
        item = item.strip()
        if not item:
            continue
        gesture, sep, action = item.partition(':')
        gesture, action = gesture.strip().lower(), action.strip().lower()
        if not sep or not gesture or action not in ('open', 'close'):
            raise ValueError(f'bad command map entry {item!r}: use gesture:open|close')
        if gesture == 'rest':
            raise ValueError('rest cannot be mapped to a hand command')
        out[gesture] = action
    return out


class Decision:
    """One window's decision: gesture, confidence, stamp (s) of the window's last sample."""

    __slots__ = ('gesture', 'confidence', 'stamp', 'reason')

    def __init__(self, gesture, confidence, stamp, reason='window'):
        """Store the fields."""
        self.gesture = gesture
        self.confidence = float(confidence)
        self.stamp = float(stamp)
        self.reason = reason

    def __repr__(self):
        """Readable form for logs and tests."""
        return (f'Decision({self.gesture!r}, {self.confidence:.2f}, {self.stamp:.3f}, '
                f'{self.reason})')


class StreamDecoder:
    """Sliding-window classification of a chunked stream; see the module docstring."""

    def __init__(self, model, vote=1, gap_timeout_s=0.25, saturation=(-128.0, 127.0),
                 report=None, stall_s=None):
        """Wrap a fitted GestureModel; `report(kind, text)` receives problems.

        `stall_s` (default `gap_timeout_s`): a `check` this long after the decoder last ran
        finds it stalled; a caller checking on a timer passes about twice its period.
        """
        self.model = model
        self.vote = max(1, int(vote))
        self.gap_timeout_s = float(gap_timeout_s)
        self.stall_s = self.gap_timeout_s if stall_s is None else float(stall_s)
        self.saturation = saturation
        self.report = report or (lambda kind, text: None)
        self.counts = Counter()
        self.reset()

    @property
    def channels(self):
        """Return the expected channel count."""
        return self.model.channels

    @property
    def rate(self):
        """Return the nominal sampling frequency (Hz)."""
        return self.model.sample_rate_hz

    def reset(self):
        """Forget the window, the vote history and the sequence position."""
        self._buf = deque(maxlen=self.model.window)
        self._since = 0
        self._votes = deque(maxlen=self.vote)
        self._next_seq = None
        self._last_stamp = None
        self._last_arrival = None
        self._timed_out = False
        self._last_check = None
        self._listen_from = None
        self._stalled = False

    def _problem(self, kind, text):
        self.counts[kind] += 1
        self.report(kind, text)

    def _gap(self, stamp, why):
        """Empty the window and decide rest (once per gap)."""
        self._buf.clear()
        self._since = 0
        self._votes.clear()
        if self._timed_out:
            return []
        self._timed_out = True
        return [Decision('rest', 1.0, stamp, reason=why)]

    def push(self, sequence, stamp, data, channel_count=None, arrival=None):
        """Feed one chunk; return the list of Decisions it completes."""
        data = np.asarray(data, dtype=float)
        if channel_count is not None and int(channel_count) != self.channels:
            self._problem('channels', f'chunk has {channel_count} channels, expected '
                          f'{self.channels}: skipped')
            return []
        if data.ndim == 1:
            if data.size % self.channels:
                self._problem('channels', f'chunk of {data.size} values is not a multiple of '
                              f'{self.channels} channels: skipped')
                return []
            data = data.reshape(-1, self.channels)
        if data.ndim != 2 or data.shape[1] != self.channels:
            self._problem('channels', f'chunk shape {data.shape}, expected (n, '
                          f'{self.channels}): skipped')
            return []
        n = len(data)
        if n == 0:
            return []
        sequence = int(sequence)
        period = 1.0 / self.rate
        out = []
        if self._next_seq is not None:
            if sequence < self._next_seq:
                overlap = self._next_seq - sequence
                self._problem('repeated', f'{min(overlap, n)} repeated samples dropped '
                              f'(sequence {sequence}, expected {self._next_seq})')
                if overlap >= n:
                    return []
                data = data[overlap:]
                stamp += overlap * period
                sequence += overlap
                n = len(data)
            elif sequence > self._next_seq:
                missing = sequence - self._next_seq
                self._problem('missing', f'{missing} samples missing before sequence '
                              f'{sequence}')
                if missing * period >= self.gap_timeout_s:
                    out += self._gap(stamp, 'gap')
        self._next_seq = sequence + n
        self._last_arrival = arrival
        finite = np.all(np.isfinite(data), axis=1)
        lo, hi = self.saturation
        saturated = np.any((data <= lo) | (data >= hi), axis=1) & finite
        good = finite & ~saturated
        if not finite.all():
            self._problem('nan', f'{int((~finite).sum())} samples with NaN/inf skipped')
        if saturated.any():
            self._problem('saturated', f'{int(saturated.sum())} saturated samples skipped')
        mdl = self.model
        idx = np.nonzero(good)[0]
        deferred = None
        for pos, i in enumerate(idx):
            self._buf.append(data[i])
            self._since += 1
            if len(self._buf) < mdl.window or self._since < mdl.increment:
                continue
            remaining = len(idx) - 1 - pos
            if remaining and (deferred is not None or remaining < mdl.increment):
                # the chunk's last window ends inside it: decide at the chunk's end on
                # the newer samples that came with it (they are here already); the grid
                # carries the samples past its nominal end, keeping one per increment
                deferred = pos if deferred is None else deferred
                continue
            self._since = 0 if deferred is None else pos - deferred
            deferred = None
            self._timed_out = False
            out.append(self._decide(stamp + i * period))
        if len(idx):
            self._last_stamp = stamp + idx[-1] * period
        return out

    def _decide(self, stamp):
        gesture, conf = self.model.classify_window(np.asarray(self._buf))
        if self.vote > 1:
            self._votes.append((gesture, conf))
            counts = Counter(g for g, _ in self._votes)
            best = max(counts.values())
            # ties resolve to the most recent of the tied gestures
            for g, _ in reversed(self._votes):
                if counts[g] == best:
                    gesture = g
                    break
            conf = float(np.mean([c for g, c in self._votes if g == gesture]))
        return Decision(gesture, conf, stamp)

    def check(self, now, last_arrival=None):
        """Call periodically: a stream silent for gap_timeout_s (arrival clock) -> rest.

        The silence counts from the last arrival, or from the end of a stall of the decoder
        itself: a check more than `stall_s` after the decoder last ran (an arrival or a
        check) starts listening again and decides nothing, since what was sent meanwhile may
        be waiting in the queue. A second stalled check in a row is judged, so a starved
        decoder still times out.
        """
        arrival = self._last_arrival if last_arrival is None else last_arrival
        previous, self._last_check = self._last_check, now
        if arrival is None or self._timed_out:
            return []
        ran = arrival if previous is None else max(arrival, previous)
        stalled = now - ran > self.stall_s
        if stalled and not self._stalled:
            self._stalled = True
            self._listen_from = now
            self._problem('stall', f'the decoder did not run for {now - ran:.2f} s: '
                          'listening again before any timeout')
            return []
        self._stalled = stalled
        since = arrival if self._listen_from is None else max(arrival, self._listen_from)
        if now - since >= self.gap_timeout_s:
            self._problem('timeout', f'no EMG for {now - arrival:.2f} s: rest')
            stamp = self._last_stamp if self._last_stamp is not None else now
            self._next_seq = None
            return self._gap(stamp, 'timeout')
        return []


class GestureTracker:
    """On-change gesture events and hand commands on the transition into mapped gestures.

    Commands need the tracker to be armed: by a rest decided from a real window. Start-up,
    stream gaps, time-outs and calibrations disarm it, so a gesture that was (or seems to
    be) held across one of them never commands the hand until the wearer relaxed once.
    """

    def __init__(self, commands=None):
        """`commands` maps gesture -> 'open'|'close' (default fist->close, spread->open)."""
        self.commands = dict(DEFAULT_COMMANDS if commands is None else commands)
        self.current = None
        self.armed = False

    def disarm(self):
        """Suppress commands until the next real rest."""
        self.armed = False

    def update(self, decision):
        """Return (changed, command or None) for one Decision."""
        changed = decision.gesture != self.current
        self.current = decision.gesture
        if decision.reason != 'window':
            self.armed = False       # gaps and time-outs never command the hand
            return changed, None
        if decision.gesture == 'rest':
            self.armed = True
            return changed, None
        if changed and self.armed:
            return True, self.commands.get(decision.gesture)
        return changed, None
