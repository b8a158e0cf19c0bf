"""Sources: gesture scripts, replay of real recordings, seeded synthetic data, Myo checks."""

import time

import numpy as np
import pytest

from amph_perception.emg import sources
from amph_perception.emg.dataset import default_data_dir, load_recordings


def test_parse_script():
    assert sources.parse_script('rest:2, fist:1.5') == [('rest', 2.0), ('fist', 1.5)]
    for bad in ('', 'rest', 'jump:1', 'fist:-1', 'fist:x', 'fist:nan'):
        with pytest.raises(ValueError):
            sources.parse_script(bad)


def test_replay_follows_the_script_with_real_samples():
    src = sources.ReplaySource(default_data_dir(), 'rest:1,fist:1.5,rest:0.5', repetition=1,
                               loop=False)
    assert src.samples.shape == (600, 8)
    assert src.labels[:200] == ['rest'] * 200 and src.labels[200:500] == ['fist'] * 300
    assert src.onsets == [(0, 'rest'), (200, 'fist'), (500, 'rest')]
    recs = load_recordings(default_data_dir())
    assert np.array_equal(src.samples[200:500], recs[(1, 'fist')][:300])
    # the second rest segment continues where the first stopped
    assert np.array_equal(src.samples[500:600], recs[(1, 'rest')][200:300])
    assert len(src.read(250)) == 250 and len(src.read(1000)) == 350 and src.finished


def test_replay_loops_and_rejects_bad_input(tmp_path):
    src = sources.ReplaySource(default_data_dir(), 'spread:1')
    first = src.read(150)
    second = src.read(150)
    assert np.array_equal(second[50:], first[:100])      # wrapped after 200 samples
    with pytest.raises(ValueError, match='repetition'):
        sources.ReplaySource(default_data_dir(), 'fist:1', repetition=9)
    with pytest.raises(ValueError, match='no R_'):
        sources.ReplaySource(str(tmp_path), 'fist:1')
    (tmp_path / 'R_0_C_0_EMG.csv').write_text('1,2,3\n4,5,6\n')
    with pytest.raises(ValueError, match='columns'):
        sources.ReplaySource(str(tmp_path), 'fist:1')


def test_synthetic_is_seeded_and_shaped():
    a = sources.SyntheticSource('rest:1,fist:1', seed=3, loop=False)
    b = sources.SyntheticSource('rest:1,fist:1', seed=3, loop=False)
    c = sources.SyntheticSource('rest:1,fist:1', seed=4, loop=False)
    assert np.array_equal(a.samples, b.samples) and not np.array_equal(a.samples, c.samples)
    assert a.samples.min() >= -128 and a.samples.max() <= 127
    assert np.all(a.samples == np.round(a.samples))
    rest, fist = np.abs(a.samples[:200]).mean(0), np.abs(a.samples[200:]).mean(0)
    assert fist[0] > 5 * rest[0]                          # the fist's strongest electrode
    hum = sources.SyntheticSource('rest:1', seed=3, noise=0.0, hum=20.0, loop=False).samples
    spectrum = np.abs(np.fft.rfft(hum[:, 0]))
    assert np.argmax(spectrum) == 50                      # 50 Hz of 200 Hz, 200 samples
    rotated = sources.SyntheticSource('fist:1', seed=3, rotation=2, loop=False).samples
    assert np.argmax(np.abs(rotated).mean(0)) == 2


def test_myo_without_pymyo_is_a_clear_error(monkeypatch):
    import builtins
    real_import = builtins.__import__

    def no_pymyo(name, *args, **kwargs):
        if name.startswith('pymyo'):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, '__import__', no_pymyo)
    with pytest.raises(RuntimeError, match='pymyo'):
        sources.MyoSource()


def test_sample_integrity_finds_repeats_and_losses():
    kinds = []
    chk = sources.SampleIntegrity(200.0, window_s=1.0, report=lambda k, t: kinds.append(k))
    rng = np.random.default_rng(0)
    kept = 0
    t = 0.0
    for i in range(100):                                  # 100 packets of 2 in 1 s: nominal
        pkt = rng.integers(-50, 50, (2, 8))
        kept += len(chk.packet(pkt, t))
        if i == 10:
            assert len(chk.packet(pkt, t)) == 0           # a repeated notification
        t += 0.01
    assert kept == 200 and chk.repeated == 2 and kinds == ['repeated']
    for i in range(80):                                   # then 30% of the packets lost
        chk.packet(rng.integers(-50, 50, (2, 8)), t)
        t += 0.01 / 0.7
    assert chk.missing > 30 and 'missing' in kinds


def _fake_ble(monkeypatch, found=True, packets=()):
    """Stand-ins for bleak and pymyo (no radio here): a Myo that sends `packets`."""
    import asyncio
    import sys
    import types

    bleak = types.ModuleType('bleak')

    class Scanner:
        @staticmethod
        async def find_device_by_filter(fn):
            return 'myo-device' if found else None

        @staticmethod
        async def find_device_by_address(address):
            return address if found else None

    bleak.BleakScanner = Scanner

    class Event:
        def __init__(self):
            self.callbacks = []

        def register(self, cb):
            self.callbacks.append(cb)
            return cb

    class Myo:
        def __init__(self, device):
            self.EMG = Event()

        async def __aenter__(self):
            return self

        async def __aexit__(self, *exc):
            return False

        async def set_sleep_mode(self, mode):
            pass

        async def set_mode(self, emg_mode=None):
            asyncio.get_running_loop().call_later(0.05, self._emit)

        def _emit(self):
            for pkt in packets:
                for cb in self.EMG.callbacks:
                    cb((tuple(pkt[:8]), tuple(pkt[8:])))

    pymyo = types.ModuleType('pymyo')
    pymyo.Myo = Myo
    ptypes = types.ModuleType('pymyo.types')
    ptypes.EmgMode = types.SimpleNamespace(EMG=2)
    ptypes.SleepMode = types.SimpleNamespace(NEVER_SLEEP=1)
    for name, mod in (('bleak', bleak), ('pymyo', pymyo), ('pymyo.types', ptypes)):
        monkeypatch.setitem(sys.modules, name, mod)


def test_myo_source_streams_packets_and_drops_repeats(monkeypatch):
    rng = np.random.default_rng(1)
    packets = [list(rng.integers(-100, 100, 16)) for _ in range(20)]
    packets.insert(5, packets[4])                         # a repeated BLE notification
    _fake_ble(monkeypatch, packets=packets)
    kinds = []
    src = sources.MyoSource(report=lambda k, t: kinds.append(k), timeout_s=5.0)
    try:
        rows = []
        deadline = time.monotonic() + 5.0
        while len(rows) < 40 and time.monotonic() < deadline:
            rows += list(src.read(100))
            time.sleep(0.02)
        rows = np.array(rows)
        assert rows.shape == (40, 8)                      # 20 packets x 2 samples
        assert np.array_equal(rows[:2], np.reshape(packets[0], (2, 8)))
        assert src.integrity.repeated == 2 and kinds == ['repeated']
    finally:
        src.close()


def test_myo_source_without_armband_is_a_clear_error(monkeypatch):
    _fake_ble(monkeypatch, found=False)
    with pytest.raises(RuntimeError, match='no Myo armband: .*not found'):
        sources.MyoSource(address='AA:BB', timeout_s=5.0)


def test_chunk_pacer_never_sends_a_sample_before_its_time():
    from amph_perception.emg.sources import ChunkPacer, MYO_SAMPLES_PER_PACKET
    assert MYO_SAMPLES_PER_PACKET == 2
    pacer = ChunkPacer(200.0, 2, t0=10.0)
    # samples 0 and 1 are taken at 10.000 and 10.005: their packet leaves at 10.005
    assert pacer.ready_at(0) == pytest.approx(10.005)
    assert pacer.ready(0, 10.0049) == 0
    assert pacer.ready(0, 10.005) == 1
    assert pacer.ready(2, 10.0149) == 0 and pacer.ready(2, 10.015) == 1
    # late: every whole chunk whose last sample has been taken, none beyond
    assert pacer.ready(0, 10.0999) == 10
    for now in np.linspace(10.0, 11.0, 333):
        n = pacer.ready(0, now)
        assert pacer.sample_time(2 * n - 1) <= now + 1e-9
    # one message: a chunk on time, every chunk due after a late wake-up, whole chunks, capped
    assert pacer.due(0, 10.0049) == 0 and pacer.due(0, 10.005) == 2
    assert pacer.due(0, 10.8) == 160 and pacer.due(40, 10.8) == 120
    assert pacer.due(0, 11.5, at_most=200) == 200 and pacer.due(0, 11.5, at_most=101) == 100
    assert pacer.due(0, 10.5, at_most=1) == 2
    with pytest.raises(ValueError):
        ChunkPacer(200.0, 0)
    with pytest.raises(ValueError):
        ChunkPacer(float('nan'), 2)
