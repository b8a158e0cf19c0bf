"""A missing audio file is named as missing, not as libsndfile's "System error."."""

import pytest

from amph_language.enroll_cli import load_recording
from amph_language.enrollment import EnrollmentError
from amph_language.speech import AudioError, load_wav


def test_transcribe_and_the_speech_node_say_no_such_file(tmp_path):
    path = str(tmp_path / 'missing.wav')
    with pytest.raises(AudioError) as err:
        load_wav(path)
    assert str(err.value) == f'cannot read audio file {path}: no such file'


def test_enroll_says_no_such_file(tmp_path):
    path = str(tmp_path / 'missing.wav')
    with pytest.raises(EnrollmentError) as err:
        load_recording(path)
    assert str(err.value) == f'cannot read audio file {path}: no such file'
