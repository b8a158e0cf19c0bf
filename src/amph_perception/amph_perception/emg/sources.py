"""EMG sample sources: replay of recordings, seeded synthetic signals, a Myo armband.

Every source yields (n, 8) blocks of samples at its nominal rate through `read(n)` and
knows the ground-truth gesture of every sample it made (`labels`), for tests and benches.
Pacing in real time is the node's job; `ChunkPacer` says when a chunk may leave.
"""

import threading
import time

import numpy as np

from amph_perception.emg.dataset import load_recordings, SAMPLE_RATE_HZ

KNOWN = ('rest', 'fist', 'spread', 'wave_in', 'wave_out', 'tap')

#: Samples per BLE notification of a Myo armband in raw EMG mode (one every 10 ms at 200 Hz).
MYO_SAMPLES_PER_PACKET = 2


class ChunkPacer:
    """When each chunk of a replayed or synthetic stream may leave, in real time.

    Sample k of a stream started at `t0` (monotonic seconds) is taken at t0 + k / rate. A
    chunk holding samples [sent, sent + chunk) is ready at its last sample's time, never
    earlier: that is what an armband notifying `chunk` samples per packet can do at best
    (the Myo: 2 samples per BLE packet, so packets every 10 ms at 200 Hz). After a late
    wake-up the chunks due by then leave together (`due`).
    """

    def __init__(self, rate_hz, chunk=MYO_SAMPLES_PER_PACKET, t0=0.0):
        """Set the rate (Hz), the samples per chunk (>= 1) and the time of sample 0."""
        rate_hz, chunk = float(rate_hz), int(chunk)
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            raise ValueError(f'sample rate must be > 0 (got {rate_hz})')
        if chunk < 1:
            raise ValueError(f'chunk size must be >= 1 (got {chunk})')
        self.rate, self.chunk, self.t0 = rate_hz, chunk, float(t0)

    def sample_time(self, k):
        """Return the time at which sample k was taken."""
        return self.t0 + k / self.rate

    def ready_at(self, sent):
        """Return the time the chunk starting at sample `sent` may leave."""
        return self.sample_time(sent + self.chunk - 1)

    def ready(self, sent, now):
        """Return how many whole chunks starting at `sent` may leave at `now`."""
        taken = int(np.floor((now - self.t0) * self.rate + 1e-9)) + 1    # samples 0..k taken
        return max(0, (taken - sent) // self.chunk)

    def due(self, sent, now, at_most=None):
        """Return how many samples from `sent` leave together in one message at `now`.

        Every whole chunk that is ready: one chunk on time, all those due after a late
        wake-up (a stalled process), so a stall sends one message instead of a burst of
        them; at most `at_most` samples (rounded down to whole chunks, at least one chunk).
        """
        n = self.ready(sent, now)
        if at_most is not None:
            n = min(n, max(1, int(at_most) // self.chunk))
        return n * self.chunk


def parse_script(text):
    """Parse 'rest:2,fist:1.5' into [('rest', 2.0), ('fist', 1.5)]; ValueError if bad."""
    out = []
    for item in str(text).split(','):
        item = item.strip()
        if not item:
            continue
        name, sep, secs = item.partition(':')
        name = name.strip().lower()
        if not sep:
            raise ValueError(f'bad script entry {item!r}: use gesture:seconds')
        if name not in KNOWN:
            raise ValueError(f'unknown gesture {name!r} in script (known: {", ".join(KNOWN)})')
        try:
            seconds = float(secs)
        except ValueError:
            raise ValueError(f'bad duration {secs!r} in script entry {item!r}') from None
        if not np.isfinite(seconds) or seconds <= 0:
            raise ValueError(f'duration must be > 0 in script entry {item!r}')
        out.append((name, seconds))
    if not out:
        raise ValueError('empty gesture script')
    return out


class _ScriptedSource:
    """Common part: a script rendered into a sample array, read in order, looping."""

    channels = 8

    def __init__(self, script, sample_rate_hz, loop):
        self.script = parse_script(script) if isinstance(script, str) else list(script)
        self.sample_rate_hz = float(sample_rate_hz)
        self.loop = bool(loop)
        self._pos = 0
        self.samples, self.labels = self._render()
        self.onsets = self._onsets()

    def _onsets(self):
        """[(sample index, gesture)] where each scripted segment starts."""
        out, pos = [], 0
        for name, seconds in self.script:
            out.append((pos, name))
            pos += int(round(seconds * self.sample_rate_hz))
        return out

    def _render(self):
        blocks, labels = [], []
        for name, seconds in self.script:
            n = int(round(seconds * self.sample_rate_hz))
            blocks.append(self._segment(name, n))
            labels += [name] * n
        return np.vstack(blocks), labels

    def read(self, n):
        """Return the next n samples (fewer, maybe none, at the end when not looping)."""
        total = len(self.samples)
        if not self.loop:
            out = self.samples[self._pos:self._pos + n]
            self._pos += len(out)
            return out
        idx = (self._pos + np.arange(n)) % total
        self._pos += n
        return self.samples[idx]

    @property
    def finished(self):
        """Tell whether a non-looping script has been read completely."""
        return not self.loop and self._pos >= len(self.samples)

    def close(self):
        """Nothing to release."""


class ReplaySource(_ScriptedSource):
    """Replays real recordings gesture by gesture following a script.

    Each segment takes consecutive samples from the recording of its gesture (in
    `repetition`, or cycling through all repetitions when None), continuing where the
    previous segment of the same gesture stopped, wrapping around at its end.
    """

    def __init__(self, data_dir, script, repetition=None, loop=True, skip_seconds=0.0):
        """Load the recordings of `data_dir`; `skip_seconds` skips each recording's start."""
        recs = load_recordings(data_dir)
        reps = sorted({r for r, _ in recs})
        if repetition is not None and int(repetition) not in reps:
            raise ValueError(f'repetition {repetition} not in the recordings ({reps})')
        self._recs = {}
        for (rep, gesture), data in sorted(recs.items()):
            if repetition is None or rep == int(repetition):
                skip = int(skip_seconds * SAMPLE_RATE_HZ)
                self._recs.setdefault(gesture, []).append(data[skip:])
        self._cursor = {}
        script = parse_script(script) if isinstance(script, str) else script
        missing = sorted({g for g, _ in script if g not in self._recs})
        if missing:
            raise ValueError(f'no recording of {", ".join(missing)} in {data_dir}')
        super().__init__(script, SAMPLE_RATE_HZ, loop)

    def _segment(self, name, n):
        recs = self._recs[name]
        rec_i, pos = self._cursor.get(name, (0, 0))
        out = []
        while n > 0:
            rec = recs[rec_i % len(recs)]
            take = min(n, len(rec) - pos)
            out.append(rec[pos:pos + take])
            n -= take
            pos += take
            if pos >= len(rec):
                rec_i, pos = rec_i + 1, 0
        self._cursor[name] = (rec_i, pos)
        return np.vstack(out)


#: Per-gesture activation (0..1) of the 8 electrodes of the synthetic armband.
SYNTHETIC_PATTERNS = {
    'rest': np.zeros(8),
    'fist': np.array([1.0, 0.3, 0.2, 0.6, 0.1, 0.1, 0.2, 0.25]),
    'spread': np.array([0.2, 0.6, 0.65, 0.3, 0.1, 0.1, 0.1, 0.35]),
    'wave_in': np.array([0.2, 0.9, 1.0, 0.4, 0.15, 0.15, 0.1, 0.05]),
    'wave_out': np.array([0.25, 0.1, 0.1, 0.05, 0.05, 0.3, 0.5, 0.9]),
    'tap': np.array([0.4, 0.4, 0.3, 0.3, 0.2, 0.2, 0.3, 0.3]),
}


class SyntheticSource(_ScriptedSource):
    """Seeded synthetic sEMG: band-limited noise shaped by a gesture's channel pattern.

    Signal = gain * pattern * coloured noise + baseline noise + mains hum (50 Hz, which
    aliases to fs/4 at 200 Hz), rounded and clipped to the Myo's int8 range. `rotation`
    shifts the pattern around the band (a rotated donning).
    """

    def __init__(self, script, seed=0, gain=25.0, noise=1.5, hum=1.0, hum_hz=50.0,
                 rotation=0, loop=True, sample_rate_hz=SAMPLE_RATE_HZ):
        """Configure the generator; the same seed gives the same samples."""
        self._rng = np.random.default_rng(int(seed))
        self.gain, self.noise, self.hum, self.hum_hz = gain, noise, hum, hum_hz
        self.rotation = int(rotation)
        self._t = 0
        super().__init__(script, sample_rate_hz, loop)

    def _segment(self, name, n):
        rng = self._rng
        pattern = np.roll(SYNTHETIC_PATTERNS[name], self.rotation)
        white = rng.standard_normal((n + 2, 8))
        coloured = white[2:] - 0.5 * white[1:-1] - 0.3 * white[:-2]   # high-pass-ish, like sEMG
        active = self.gain * pattern * coloured
        base = self.noise * rng.standard_normal((n, 8))
        t = (self._t + np.arange(n)) / self.sample_rate_hz
        self._t += n
        hum = self.hum * np.sin(2 * np.pi * self.hum_hz * t + 0.3)[:, None]
        return np.clip(np.round(active + base + hum), -128, 127)


class MyoSource:
    """A Thalmic Myo armband in raw EMG mode over BLE through the optional `pymyo` (bleak).

    Runs pymyo's asyncio client in a thread; `read(n)` returns what arrived (maybe fewer
    than n). The Myo sends two samples per notification on four characteristics with no
    sequence counter: repeated notifications (identical payload twice in a row) and missing
    samples (fewer than the nominal rate over time) are counted and reported through
    `report(kind, text)`.
    """

    channels = 8
    sample_rate_hz = SAMPLE_RATE_HZ
    labels = None
    finished = False

    def __init__(self, address='', report=None, timeout_s=10.0):
        """Connect to the armband at `address` (BLE MAC or name; '' = first Myo found)."""
        try:
            import pymyo  # noqa: F401
            from bleak import BleakScanner  # noqa: F401
        except ImportError:
            raise RuntimeError('the Myo source needs the optional package pymyo '
                               '(pip install pymyo): not installed') from None
        self.address = address
        self.report = report or (lambda kind, text: None)
        self.integrity = SampleIntegrity(self.sample_rate_hz, report=self.report)
        self._lock = threading.Condition()
        self._queue = []
        self._error = None
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s) or self._error:
            self._stop.set()
            raise RuntimeError(f'no Myo armband: {self._error or "connection timed out"}')

    def _run(self):
        import asyncio
        try:
            asyncio.run(self._main())
        except Exception as exc:  # noqa: BLE001 - any BLE failure becomes one message
            self._error = f'{type(exc).__name__}: {exc}'
            self._ready.set()

    async def _main(self):
        import asyncio
        from bleak import BleakScanner
        from pymyo import Myo
        from pymyo.types import EmgMode, SleepMode
        if self.address:
            device = await BleakScanner.find_device_by_address(self.address)
        else:
            device = await BleakScanner.find_device_by_filter(
                lambda d, ad: 'myo' in (d.name or '').lower())
        if device is None:
            raise RuntimeError(f'armband {self.address or "(any Myo)"} not found')
        async with Myo(device) as myo:
            def on_emg(emg):
                self.on_packet(emg, time.monotonic())

            if hasattr(getattr(myo, 'EMG', None), 'register'):
                myo.EMG.register(on_emg)                 # pymyo >= 2: Event objects
            else:
                myo.bind(Myo.Event.EMG)(on_emg)          # older pymyo: decorator
            await myo.set_sleep_mode(SleepMode.NEVER_SLEEP)
            await myo.set_mode(emg_mode=EmgMode.EMG)
            self._ready.set()
            while not self._stop.is_set():
                await asyncio.sleep(0.05)

    def on_packet(self, emg, arrival):
        """Take one notification (2 x 8 values, or 8 values) and queue its samples."""
        rows = np.asarray(emg, dtype=float).reshape(-1, self.channels)
        rows = self.integrity.packet(rows, arrival)
        if len(rows):
            with self._lock:
                self._queue.extend(rows)
                self._lock.notify_all()

    def wait(self, timeout):
        """Block until samples are queued or `timeout` seconds passed; True if any are."""
        with self._lock:
            return self._lock.wait_for(lambda: bool(self._queue), timeout)

    def read(self, n):
        """Return up to n queued samples (n, 8)."""
        with self._lock:
            out, self._queue = self._queue[:n], self._queue[n:]
        return np.array(out).reshape(-1, self.channels)

    def close(self):
        """Stop the BLE client."""
        self._stop.set()
        with self._lock:
            self._lock.notify_all()


class SampleIntegrity:
    """Detects repeated and missing samples of a stream without sequence numbers (BLE).

    A packet identical to the previous one is a repeat (dropped); the samples received
    over a window of `window_s` seconds are compared with the nominal rate and a deficit
    larger than `tolerance` is reported as missing samples.
    """

    def __init__(self, rate_hz, window_s=1.0, tolerance=0.05, report=None):
        """Set the nominal rate and the checking window."""
        self.rate_hz = float(rate_hz)
        self.window_s = float(window_s)
        self.tolerance = float(tolerance)
        self.report = report or (lambda kind, text: None)
        self.repeated = 0
        self.missing = 0
        self._last = None
        self._t0 = None
        self._count = 0

    def packet(self, rows, arrival):
        """Return the rows to keep from one packet."""
        rows = np.asarray(rows, dtype=float)
        if self._last is not None and rows.shape == self._last.shape and \
                np.array_equal(rows, self._last):
            self.repeated += len(rows)
            self.report('repeated', f'repeated EMG packet dropped ({self.repeated} so far)')
            return rows[:0]
        self._last = rows.copy()
        if self._t0 is None:
            self._t0 = arrival
        self._count += len(rows)
        elapsed = arrival - self._t0
        if elapsed >= self.window_s:
            expected = elapsed * self.rate_hz
            deficit = int(round(expected - self._count))
            if deficit > self.tolerance * expected:
                self.missing += deficit
                self.report('missing', f'{deficit} EMG samples missing in the last '
                            f'{elapsed:.1f} s ({self._count} of {expected:.0f})')
            self._t0, self._count = arrival, 0
        return rows
