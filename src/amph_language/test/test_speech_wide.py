"""The wide-beam retry of a path-less utterance (SpeechRecognizer wide_retry; off by default)."""

import pytest

from amph_language.nlu import Understander
from amph_language.speech import SpeechRecognizer, TAIL_VERIFY
from amph_language.synth import synthesise

WIDE = {'beam': 1e-60, 'wbeam': 1e-40}


@pytest.fixture(scope='module')
def rec():
    return SpeechRecognizer(keyword='hand', wide_retry=WIDE)


@pytest.fixture(scope='module')
def audio():
    # a tuning voice, clean, the first utterance of a fresh recogniser: neither the grammar
    # search nor its path-less retry (dither 60) finds any path (bench_language.py --set
    # tuning: the same utterance, path-less as shipped, found by the wide retry)
    return synthesise('hand, Do a lateral grasp', 'en-us-nyc', 145)


def test_off_by_default_and_the_spotter_is_not_run():
    shipped = SpeechRecognizer(keyword='hand')
    assert shipped.wide is None and not shipped.wide_from_keyword

    def spotted(_audio):
        raise AssertionError('the spotter ran with wide_retry off')
    shipped.keyword_near_start = spotted
    result = shipped.recognize(synthesise('hand, Do a lateral grasp', 'en-us-nyc', 145))
    assert not result.accepted and result.heard == '', result
    assert result.reason.startswith('nothing in the grammar') and not shipped.wide_tried


def test_the_wide_retry_finds_the_path_and_every_check_still_applies(
        rec, audio, monkeypatch):
    # with the shipped checks, the path the wide beams find (the right words) fits the
    # audio after the keyword too poorly for tail verification, so nothing is acted on
    assert rec.tail_verify == TAIL_VERIFY
    result = rec.recognize(audio)
    assert rec.wide_tried and rec.keyword_near_start(audio) is not None
    assert result.heard == 'hand do lateral grip', result
    assert not result.accepted and result.reason.startswith('not verified'), result
    assert result.tail_verify < TAIL_VERIFY
    # without tail verification the same path is acted on: the retry's result is the one
    # returned, checked like any command (keyword confirmation, alignment, verification)
    monkeypatch.setattr(rec, 'tail_verify', None)
    result = rec.recognize(audio)
    assert result.accepted and result.verify >= rec.verify_threshold, result
    assert result.keyword and abs(result.audio_s - audio.size / 16000) < 1e-9
    r = Understander().understand(result.text)
    assert (r.action, r.grasp) == ('grasp', 'lateral'), (result, r)


def test_no_wide_retry_without_the_keyword_near_the_start(rec, audio, monkeypatch):
    # the spotter looks at the first wide_kws_s seconds only: 0.1 s holds no keyword
    monkeypatch.setattr(rec, 'tail_verify', None)
    monkeypatch.setattr(rec, 'wide_kws_s', 0.1)
    assert rec.keyword_near_start(audio) is None
    result = rec.recognize(audio)
    assert not rec.wide_tried and result.heard == '' and not result.accepted, result
