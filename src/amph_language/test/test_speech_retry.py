"""Path-less utterances are decoded again (RETRY_EMPTY), and verification guards the retry."""

import pytest

from amph_language.nlu import Understander
from amph_language.speech import RETRY_EMPTY, SpeechRecognizer, VERIFY_THRESHOLD, VOICE_HEADS
from amph_language.synth import synthesise


@pytest.fixture(scope='module')
def nlu():
    return Understander()


def test_a_path_less_command_is_decoded_again_and_acted_on(nlu):
    # a tuning voice, clean, the first utterance of a fresh recogniser (the cepstral mean
    # carries over between utterances): the grammar search prunes every path, and the
    # recogniser before this round (no retry of a path-less utterance, every noun) heard
    # nothing; the default decodes it again with the first retry (dither 60)
    audio = synthesise('hand, Stop hand', 'en-us+f2', 165)
    before = SpeechRecognizer(keyword='hand', retry_empty=0, heads=None)
    result = before.recognize(audio)
    assert not result.accepted and result.heard == '', result
    assert result.reason.startswith('nothing in the grammar')
    rec = SpeechRecognizer(keyword='hand')
    assert rec.retry_empty == RETRY_EMPTY == 1 and RETRY_EMPTY < len(rec.retry)
    result = rec.recognize(audio)
    assert result.accepted and result.verify >= VERIFY_THRESHOLD, result
    r = nlu.understand(result.text)
    assert (r.action, r.grasp) == ('stop', None), (result, r)


def test_a_command_a_retry_forces_onto_everyday_speech_is_refused(nlu, monkeypatch):
    # espeak-ng en-us+f2 165, clean: no path on the first decode; in the tuning bench the
    # path-less retry (retry_empty=True) then forced "hand not the one that pinch grip" onto
    # it, a pinch grasp nobody asked for: its words fit the audio far worse than a phone
    # loop does. The first decode is real, the retry's path is that one.
    audio = synthesise('I left my keys on the kitchen counter this morning', 'en-us+f2', 165)
    forced = 'hand not the one that pinch grip'
    assert nlu.understand(forced.split(' ', 1)[1]).grasp == 'pinch'

    def run(rec):
        real, calls = rec._decode, []

        def decode(samples, decoder=None):
            calls.append(decoder)
            return real(samples, decoder) if len(calls) == 1 else forced
        monkeypatch.setattr(rec, '_decode', decode)
        monkeypatch.setattr(rec, 'min_keyword_s', 0.0)   # the made-up path has no segments
        monkeypatch.setattr(rec, 'kws_threshold', None)  # nor a keyword's audio
        result = rec.recognize(audio)
        assert len(calls) == 2 and calls[1] is rec.retry[0][1], calls   # retried once
        return result

    plain = SpeechRecognizer(keyword='hand', verify_threshold=None, tail_verify=None)
    result = run(plain)
    assert result.accepted and result.text == forced.split(' ', 1)[1], result
    rec = SpeechRecognizer(keyword='hand')
    assert rec.verify_threshold == VERIFY_THRESHOLD and rec.retry_empty >= 1
    result = run(rec)
    assert not result.accepted and result.text == '', result
    assert result.reason.startswith('not verified') and result.verify < VERIFY_THRESHOLD


def test_voice_heads_are_the_default_and_every_noun_stays_reachable():
    rec = SpeechRecognizer(keyword='hand', retry=())
    assert '<NP> = (<DT> <JJ> (grasp | grip))' in rec.jsgf
    assert '(<ADJP> (grasp | grip))' in rec.jsgf
    wide = SpeechRecognizer(keyword='hand', retry=(), heads=None)
    assert '<NP> = (<DT> <JJ> <NN>)' in wide.jsgf
    assert VOICE_HEADS['NP -> DT JJ NN'] == {2: ('grasp', 'grip')}


def test_corrections_option_spells_out_what_comes_before_a_command(nlu):
    from amph_language.parser import CykParser
    from amph_language.speech import restrict_first, VOICE_CORRECTIONS
    rec = SpeechRecognizer(keyword='hand', corrections=VOICE_CORRECTIONS, retry=())
    [rule] = [line for line in rec.jsgf.splitlines() if line.startswith('<S> = ')]
    assert rule == ('<S> = ((no | please | not that one) <VP>) | '
                    '((no | not that one) <NP>);'), rule
    assert '(<INTJ> <NP>)' in SpeechRecognizer(keyword='hand', retry=()).jsgf   # option off
    parser = CykParser(rec.grammar)
    for phrases, rest in ((VOICE_CORRECTIONS['S -> INTJ VP'], 'use a tripod grasp'),
                          (VOICE_CORRECTIONS['S -> INTJ NP'], 'a tripod grasp')):
        for phrase in phrases:
            parser.parse(f'{phrase} {rest}'.split())   # the parser still accepts every one
    result = rec.recognize(synthesise('hand, not that one, use a cylindrical grasp', 'en-us',
                                      160))
    assert result.accepted and nlu.understand(result.text).grasp == 'cylindrical', result
    with pytest.raises(ValueError, match='no alternative'):
        restrict_first(rec.jsgf, {'S -> UH NP': ('no',)})
    with pytest.raises(ValueError, match='cannot restrict'):
        restrict_first(rec.jsgf, {'S -> INTJ NP': ()})
