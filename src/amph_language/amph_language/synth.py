"""Speech synthesis with espeak-ng (Debian package) for tests and benchmarks (no rclpy)."""

import io
import shutil
import subprocess

import numpy as np

from amph_language.speech import RATE, to_mono_16k


def espeak_available():
    """Return True when the espeak-ng program is installed."""
    return shutil.which('espeak-ng') is not None


def synthesise(text, voice='en-us', speed=160, pitch=50, pad_s=0.4):
    """Return int16 mono 16 kHz audio of `text` spoken by espeak-ng, with silence around it."""
    import soundfile
    if not espeak_available():
        raise RuntimeError('espeak-ng is not installed (apt install espeak-ng; see '
                           'scripts/setup.sh)')
    wav = subprocess.run(['espeak-ng', '-v', voice, '-s', str(int(speed)), '-p', str(int(pitch)),
                          '--stdout', text], capture_output=True, check=True, timeout=30).stdout
    data, rate = soundfile.read(io.BytesIO(wav), dtype='int16')
    audio = to_mono_16k(data, rate)
    pad = np.zeros(int(pad_s * RATE), dtype=np.int16)
    return np.concatenate([pad, audio, pad])
