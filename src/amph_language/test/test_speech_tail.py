"""The audio after the keyword is verified on its own; the open-vocabulary rival is an option."""

import pytest

from amph_language.nlu import Understander
from amph_language.speech import LM_OPTIONS, SpeechRecognizer, TAIL_VERIFY
from amph_language.synth import synthesise

#: An everyday sentence the recogniser before this round acted on (tuning voice en-us+m5 170,
#: clean, a fresh recogniser): "hand please the cylindrical grip", verification score above
#: VERIFY_THRESHOLD because the spoken "hand" fits its keyword well.
EVERYDAY = ('Hand, I think it is going to rain today', 'en-us+m5', 170)
COMMAND = ('hand, perform a pinch grasp', 'en-us+m5', 170)


@pytest.fixture(scope='module')
def nlu():
    return Understander()


@pytest.fixture(scope='module')
def audio():
    return {which: synthesise(*spoken) for which, spoken in
            (('everyday', EVERYDAY), ('command', COMMAND))}


def test_everyday_speech_the_old_default_acted_on_is_refused(nlu, audio):
    # the checks of speech around the command's words (test_speech_edges) off: the tail alone
    before = SpeechRecognizer(keyword='hand', tail_verify=None, max_word_speech_s=None)
    result = before.recognize(audio['everyday'])
    assert result.accepted and result.tail_verify is None, result
    assert nlu.understand(result.text).action is not None, result    # it would have acted
    rec = SpeechRecognizer(keyword='hand', max_word_speech_s=None)
    assert rec.tail_verify == TAIL_VERIFY is not None
    result = rec.recognize(audio['everyday'])
    assert not result.accepted and result.text == '', result
    assert result.reason.startswith('not verified') and 'after the keyword' in result.reason
    assert result.tail_verify < TAIL_VERIFY
    result = SpeechRecognizer(keyword='hand').recognize(audio['command'])
    assert result.accepted and result.tail_verify >= TAIL_VERIFY, result
    r = nlu.understand(result.text)
    assert (r.action, r.grasp) == ('grasp', 'pinch'), (result, r)


def test_the_open_vocabulary_rival_hears_other_words_in_everyday_speech(nlu, audio):
    rec = SpeechRecognizer(keyword='hand', tail_verify=None, lm_rival=-1e9)
    assert rec.lm_options == LM_OPTIONS
    everyday = rec.recognize(audio['everyday'])
    # the general English LM hears the sentence ("i think it is going ..."), not a grasp
    assert everyday.accepted and 'think' in everyday.lm_heard.split(), everyday
    assert not {'cylindrical', 'grip', 'grasp'} & set(everyday.lm_heard.split())
    command = rec.recognize(audio['command'])
    assert command.accepted and command.lm_rival > everyday.lm_rival, (command, everyday)
    # a threshold between the two refuses the sentence and keeps the command
    th = (command.lm_rival + everyday.lm_rival) / 2
    strict = SpeechRecognizer(keyword='hand', tail_verify=None, lm_rival=th)
    result = strict.recognize(audio['everyday'])
    assert not result.accepted and 'general English LM' in result.reason, result
    assert SpeechRecognizer(keyword='hand', tail_verify=None,
                            lm_rival=th).recognize(audio['command']).accepted


def test_off_means_no_extra_decode_and_bad_thresholds_fail_early():
    rec = SpeechRecognizer(keyword='hand', tail_verify=None)
    assert rec.lm_rival is None and rec._lm is None
    for bad in (float('nan'), float('inf')):
        with pytest.raises(ValueError, match='lm_rival'):
            SpeechRecognizer(keyword='hand', lm_rival=bad)
        with pytest.raises(ValueError, match='tail_verify'):
            SpeechRecognizer(keyword='hand', tail_verify=bad)
