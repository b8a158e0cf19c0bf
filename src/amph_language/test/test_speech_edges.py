"""Speech around or inside the command's words: the wearer was not asking the hand."""

import numpy as np
import pytest

from amph_language.nlu import Understander
from amph_language.speech import (edge_speech, phone_counts, RATE, SpeechRecognizer,
                                  speech_frames, word_speech)
from amph_language.synth import synthesise

#: Utterances the recogniser without these checks (and without utterance verification, which
#: refuses some of them too) acts on, each refused by one check; tuning voices, clean. The
#: first is said to someone else ("hand open hand" after "Could you give me a").
BEFORE = ('Could you give me a hand, open hand', 'en-us+m1', 140)
AFTER = ('hand, open hand, and then we can go to the park', 'en-us+m1', 140)
DRAWN_OUT = ('Hand, I think it is going to rain today', 'en-us+m1', 140)
COMMANDS = ((('hand, perform a pinch grasp', 'en-us+m1', 140), ('grasp', 'pinch')),
            (('hand, no, a tripod grasp', 'en-us+f2', 165), ('grasp', 'tripod')))
ON = dict(max_lead_speech_s=0.2, max_keyword_speech_s=0.65, max_trail_speech_s=0.5,
          max_word_speech_s=0.18)


def _audio(pieces, rng):
    """Concatenate (seconds, noise std) pieces of Gaussian noise (std 0 = digital silence)."""
    return np.concatenate([np.round(rng.normal(0.0, std, int(s * RATE))) if std else
                           np.zeros(int(s * RATE)) for s, std in pieces]).astype(np.int16)


@pytest.mark.parametrize('background', [0, 300])
def test_speech_frames_and_edges_count_the_loud_frames_before_in_and_after(background):
    rng = np.random.default_rng(1)
    bursts = [(0.5, 0), (0.3, 3000), (0.2, 0), (0.2, 3000), (0.3, 0), (0.25, 3000), (0.5, 0)]
    audio = _audio(bursts, rng)
    if background:
        audio = np.clip(audio + np.round(rng.normal(0.0, background, audio.size)),
                        -32768, 32767).astype(np.int16)
    frames = speech_frames(audio)
    assert frames.size == audio.size // (RATE // 100)
    assert abs(int(frames.sum()) - 75) <= 2            # the three bursts, 0.75 s
    assert not frames[:50].any() and frames[50:80].all()
    # the same audio 20 dB quieter: the same frames (relative to the utterance)
    assert (speech_frames((audio / 10).astype(np.int16)) == frames).sum() >= frames.size - 2
    # a path whose "keyword" spans the middle burst: the first burst before it, the last after
    path = [('<sil>', 0, 99), ('hand', 100, 129), ('<sil>', 130, 224), ('</s>', 224, 224)]
    lead, keyword, trail = edge_speech(path, frames)
    assert lead == pytest.approx(0.30, abs=0.02) and trail == pytest.approx(0.25, abs=0.02)
    assert keyword == pytest.approx(0.20, abs=0.02)
    # the keyword stretched over the first burst too: its speech is in the keyword now
    lead, keyword, _ = edge_speech([('hand', 0, 129), ('<sil>', 130, 224)], frames)
    assert lead == 0.0 and keyword == pytest.approx(0.50, abs=0.02)
    assert edge_speech([('<sil>', 0, 224)], frames) == (None, None, None)


def test_word_speech_is_per_phone_and_skips_the_keyword_and_interjections():
    frames = np.zeros(300, dtype=bool)
    frames[0:40] = frames[50:90] = frames[100:110] = frames[120:200] = True
    path = [('hand', 0, 45), ('no', 46, 95), ('the(2)', 96, 115), ('grasp', 116, 205)]
    phones = {'hand': 4, 'no': 2, 'the(2)': 2, 'grasp': 5}
    per, word = word_speech(path, frames, phones, skip=1, exclude=('no',))
    assert word == 'grasp' and per == pytest.approx(0.80 / 5)
    per, word = word_speech(path, frames, phones, skip=1)
    assert word == 'no' and per == pytest.approx(0.40 / 2)
    assert word_speech(path[:1], frames, phones, skip=0) == (pytest.approx(0.10), 'hand')
    assert word_speech(path[:1], frames, phones, skip=1) == (None, '')


def test_phone_counts_are_per_dictionary_word_and_variant():
    text = 'hand HH AE N D\nhand(2) HH AE N\nthe DH AH\nthe(2) DH IY\n\n'
    assert phone_counts(text) == {'hand': 4, 'hand(2)': 3, 'the': 2, 'the(2)': 2}


@pytest.fixture(scope='module')
def nlu():
    return Understander()


@pytest.fixture(scope='module')
def recognisers():
    # utterance verification off in both: each check is seen on its own
    return (SpeechRecognizer(keyword='hand', verify_threshold=None, tail_verify=None,
                             **{name: None for name in ON}),
            SpeechRecognizer(keyword='hand', verify_threshold=None, tail_verify=None, **ON))


@pytest.mark.parametrize('spoken, reason, field', [
    (BEFORE, 'keyword not at the start', 'lead_speech_s'),
    (AFTER, 'speech after the command', 'trail_speech_s'),
    (DRAWN_OUT, 'word drawn out', 'word_speech_s')])
def test_everyday_speech_the_checks_refuse_was_acted_on_without_them(nlu, recognisers,
                                                                     spoken, reason, field):
    bare, checked = recognisers
    audio = synthesise(*spoken)
    before = bare.recognize(audio)
    assert before.accepted and nlu.understand(before.text).action is not None, before
    result = checked.recognize(audio)
    assert not result.accepted and result.text == '', result
    assert result.reason.startswith(reason), result
    limit = ON['max_' + field]
    assert getattr(result, field) > limit >= 0          # the measure that refused it
    assert getattr(before, field) == pytest.approx(getattr(result, field))  # filled when off


def test_commands_pass_every_check(nlu, recognisers):
    _, checked = recognisers
    # the word-duration check's phone counts: every pronunciation the search decodes with
    assert checked._phones == phone_counts(checked._dictionary)
    assert checked._phones['the(2)'] == 2 and checked._phones['grasp'] == 5
    checked.spotter(1e-20)   # building another decoder leaves them as they are
    assert checked._phones == phone_counts(checked._dictionary)
    for spoken, expected in COMMANDS:
        result = checked.recognize(synthesise(*spoken))
        assert result.accepted, result
        assert result.lead_speech_s <= ON['max_lead_speech_s']
        assert result.keyword_speech_s <= ON['max_keyword_speech_s']
        assert result.trail_speech_s <= ON['max_trail_speech_s']
        assert result.word_speech_s <= ON['max_word_speech_s']
        r = nlu.understand(result.text)
        assert (r.action, r.grasp) == expected, (result, r)


def test_bad_thresholds_fail_early():
    for name in ON:
        with pytest.raises(ValueError, match=name):
            SpeechRecognizer(keyword='hand', **{name: float('nan')})


def test_the_checks_are_on_by_default_and_come_before_verification():
    from amph_language.speech import (MAX_KEYWORD_SPEECH_S, MAX_LEAD_SPEECH_S,
                                      MAX_TRAIL_SPEECH_S, MAX_WORD_SPEECH_S)
    rec = SpeechRecognizer(keyword='hand')
    assert (rec.max_lead_speech_s, rec.max_keyword_speech_s, rec.max_trail_speech_s,
            rec.max_word_speech_s) == (MAX_LEAD_SPEECH_S, MAX_KEYWORD_SPEECH_S,
                                       MAX_TRAIL_SPEECH_S, MAX_WORD_SPEECH_S) == tuple(
                                           ON.values())
    result = rec.recognize(synthesise(*DRAWN_OUT))
    assert not result.accepted and result.reason.startswith('word drawn out'), result
    assert result.verify is None            # refused before the phone loop was decoded
