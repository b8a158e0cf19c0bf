"""Speech recognition of synthesised commands (espeak-ng), keyword, audio conversion."""

import numpy as np
import pytest
import soundfile

from amph_language.nlu import Understander
from amph_language.speech import (AudioError, DECIDING, Endpointer, KWS_THRESHOLD, load_wav,
                                  MIN_KEYWORD_S, PRONUNCIATIONS, RATE, read_htk_lattice,
                                  RETRY_EMPTY, rivals, SpeechRecognizer, to_mono_16k,
                                  VERIFY_THRESHOLD, VOICE_HEADS)
from amph_language.synth import synthesise

#: The checks of speech around the command's words off (test_speech_edges tests them), for
#: tests of the checks before them.
NO_EDGES = dict(max_lead_speech_s=None, max_keyword_speech_s=None, max_trail_speech_s=None,
                max_word_speech_s=None)


@pytest.fixture(scope='module')
def rec():
    return SpeechRecognizer(keyword='hand')


@pytest.fixture(scope='module')
def nlu():
    return Understander()


@pytest.mark.parametrize('spoken,expected', [
    ('hand, perform a spherical grasp', ('grasp', 'spherical')),
    ('hand, open hand', ('open', None)),
    ('hand, perform a pinch grasp', ('grasp', 'pinch')),
])
def test_synthesised_command_is_understood(rec, nlu, spoken, expected):
    result = rec.recognize(synthesise(spoken, 'en-us', 160))
    assert result.accepted and result.keyword, result
    r = nlu.understand(result.text)
    assert (r.action, r.grasp) == expected, (result.text, r)
    assert result.decode_s < result.audio_s  # faster than real time even on a busy machine


def test_without_keyword_nothing_is_accepted(rec):
    for spoken in ['perform a spherical grasp', 'what time is it']:
        result = rec.recognize(synthesise(spoken, 'en-us', 160))
        assert not result.accepted and result.text == '', result
        assert result.reason


def test_no_keyword_mode():
    rec = SpeechRecognizer(keyword='')
    result = rec.recognize(synthesise('perform a spherical grasp', 'en-us', 160))
    assert result.accepted and 'spherical' in result.text


def test_stream_in_chunks_matches_whole(rec):
    audio = synthesise('hand, perform a spherical grasp', 'en-us', 160, pad_s=1.0)
    out = []
    for i in range(0, audio.size, 1600):
        out.extend(rec.stream(audio[i:i + 1600]))
    out.extend(rec.stream(np.zeros(RATE, np.int16), final=True))
    accepted = [r.text for r in out if r.accepted]
    assert len(accepted) == 1 and 'spherical' in accepted[0]


def test_wav_conversion(tmp_path, rec):
    audio = synthesise('hand, perform a spherical grasp', 'en-us', 160)
    stereo = np.stack([audio, audio], axis=1)
    soundfile.write(tmp_path / 'stereo.wav', stereo, RATE)
    from scipy.signal import resample_poly
    soundfile.write(tmp_path / 'rate44k.wav',
                    resample_poly(audio.astype(float), 441, 160).astype(np.int16), 44100)
    soundfile.write(tmp_path / 'rate8k.wav',
                    resample_poly(audio.astype(float), 1, 2).astype(np.int16), 8000)
    for name in ['stereo.wav', 'rate44k.wav']:
        loaded = load_wav(str(tmp_path / name))
        assert loaded.dtype == np.int16 and abs(loaded.size - audio.size) < 50
        assert 'spherical' in rec.recognize(loaded).text, name
    assert load_wav(str(tmp_path / 'rate8k.wav')).size == pytest.approx(audio.size, abs=50)


def test_bad_audio(tmp_path, rec):
    (tmp_path / 'text.wav').write_text('not audio at all')
    soundfile.write(tmp_path / 'empty.wav', np.zeros(0, np.int16), RATE)
    for name in ['text.wav', 'empty.wav', 'missing.wav']:
        with pytest.raises(AudioError):
            load_wav(str(tmp_path / name))
    with pytest.raises(AudioError):
        to_mono_16k(np.array([0.1, np.nan, 0.2]), RATE)
    with pytest.raises(AudioError):
        to_mono_16k(np.zeros((2, 2, 2)), RATE)
    with pytest.raises(AudioError):
        to_mono_16k(np.zeros(100), 100)
    assert not rec.recognize(np.zeros(100, np.int16)).accepted
    noise = np.random.default_rng(0).normal(0, 3000, RATE * 2).astype(np.int16)
    assert not rec.recognize(noise).accepted


def test_one_word_commands_by_voice_are_limited_to_stop(rec):
    assert '(stop);' in rec.jsgf and '(<VB>)' not in rec.jsgf
    result = rec.recognize(synthesise('hand, stop', 'en-us', 130))
    assert result.accepted and result.text == 'stop'


def test_partial_one_word_hypothesis_is_not_acted_on(rec, monkeypatch):
    # the grammar search can end outside a final state and return a partial path: "hand,
    # close hand" in noise came back as "hand open"; the parser accepts a bare verb, the
    # voice grammar does not, so the recogniser must drop it instead of opening the hand
    audio = synthesise('hand, close hand', 'en-us', 160)
    for heard, accepted in [('hand open', False), ('hand release', False), ('hand stop', True),
                            ('hand close hand', True)]:
        monkeypatch.setattr(rec, '_decode', lambda _audio, _decoder=None, h=heard: h)
        monkeypatch.setattr(rec, 'aligner', None)  # no alignment check of made-up paths
        monkeypatch.setattr(rec, 'min_keyword_s', 0.0)  # made-up paths have no segments
        monkeypatch.setattr(rec, 'kws_threshold', None)  # nor a keyword's audio
        monkeypatch.setattr(rec, 'verify_threshold', None)  # nor words of the audio
        monkeypatch.setattr(rec, 'tail_verify', None)
        result = rec.recognize(audio)
        assert result.accepted is accepted, (heard, result)
        if not accepted:
            assert 'incomplete hypothesis' in result.reason and result.text == ''


def test_a_partial_path_is_decoded_again(monkeypatch):
    rec = SpeechRecognizer(keyword='hand', retry=({'dither': 60.0}, {'topn': 8}),
                           check_alignment=False, min_keyword_s=0.0, kws_threshold=None)
    assert len(rec.retry) == 2 and rec.retry[0] == (60.0, rec.decoder)
    assert rec.retry[1][1] is not rec.decoder and rec.retry[1][1].config['topn'] == 8
    audio = synthesise('hand, perform a pinch grasp', 'en-us', 160)
    seen = []

    def decoding(answers):
        def decode(samples, decoder=None):
            seen.append((float(np.std(samples.astype(float) - audio)), decoder))
            return answers[len(seen) - 1]
        return decode

    # a partial path with the keyword: decoded again with more dither, then with topn 8
    monkeypatch.setattr(rec, '_decode', decoding(['hand perform a', 'hand perform the',
                                                  'hand perform a pinch grasp']))
    result = rec.recognize(audio)
    assert result.accepted and result.text == 'perform a pinch grasp'
    assert len(seen) == 3 and seen[1][0] > 2 * seen[0][0] > 0
    assert seen[1][1] is rec.decoder and seen[2][1] is rec.retry[1][1]
    # a path without the keyword: not retried (other speech stays out)
    seen.clear()
    monkeypatch.setattr(rec, '_decode', decoding(['open hand', 'hand open hand', 'hand stop']))
    assert not rec.recognize(audio).accepted and len(seen) == 1
    # nothing at all: decoded again with the first retry_empty retries only (default 1)
    assert rec.retry_empty == RETRY_EMPTY == 1
    for retry_empty, decodes in [(0, 1), (1, 2), (2, 3)]:
        seen.clear()
        monkeypatch.setattr(rec, 'retry_empty', retry_empty)
        monkeypatch.setattr(rec, '_decode', decoding(['', '', '']))
        assert not rec.recognize(audio).accepted and len(seen) == decodes
    seen.clear()
    monkeypatch.setattr(rec, 'retry', [])
    monkeypatch.setattr(rec, '_decode', decoding(['hand perform a', 'hand stop']))
    assert not rec.recognize(audio).accepted and len(seen) == 1


def test_stream_in_steady_noise_ends_every_utterance(rec):
    # pocketsphinx's VAD alone takes steady white noise of std 800 for speech: the three
    # commands came out as one utterance; the noise-adaptive gate must end each of them
    rng = np.random.default_rng(3)
    parts = [np.zeros(RATE, np.int16)]
    for spoken in ['hand, open hand', 'hand, perform a pinch grasp', 'hand, close the fingers']:
        parts += [synthesise(spoken, 'en-us', 160, pad_s=1.0), np.zeros(RATE, np.int16)]
    clean = np.concatenate(parts)
    noisy = np.clip(clean + rng.normal(0, 800, clean.size), -32768, 32767).astype(np.int16)
    out = []
    for i in range(0, noisy.size, 1600):
        out.extend(rec.stream(noisy[i:i + 1600]))
    out.extend(rec.stream(np.zeros(0, np.int16), final=True))
    assert len(out) == 3 and all(r.audio_s < 4.0 for r in out), [r.audio_s for r in out]
    assert sum(r.accepted for r in out) >= 2, [r.heard for r in out]


def test_endpointer_background_follows_the_noise():
    rng = np.random.default_rng(4)
    ep = Endpointer()
    frames = rng.normal(0, 800, ep.frame_samples * 200).astype(np.int16)
    starts = 0
    for k in range(200):
        was = ep.in_speech
        ep.process(frames[k * ep.frame_samples:(k + 1) * ep.frame_samples])
        starts += ep.in_speech and not was
    assert 700 < ep.background < 800 and not ep.in_speech and starts <= 1
    # a louder burst over that background is speech again
    tone = (3000 * np.sin(np.arange(ep.frame_samples) / 5.0)).astype(np.int16)
    assert ep.is_speech(np.clip(tone + frames[:ep.frame_samples], -32768, 32767).astype(np.int16))


def test_a_path_that_does_not_fit_the_audio_is_not_acted_on(rec, monkeypatch):
    audio = synthesise('hand, perform a spherical grasp', 'en-us', 160)
    assert rec.recognize(audio).accepted
    assert rec.aligns(rec._dithered(audio, rec.dither), 'hand perform a spherical grasp')
    # the search forced other words onto the grammar: the forced alignment fails (a coarse
    # check: close rivals such as 'hand do a hook grasp' do align to this audio)
    monkeypatch.setattr(rec, 'min_keyword_s', 0.0)  # made-up paths have no segments
    for heard in ['hand open hand', 'hand power down the hand', 'hand no a pinch grasp']:
        monkeypatch.setattr(rec, '_decode', lambda _audio, _decoder=None, h=heard: h)
        result = rec.recognize(audio)
        assert not result.accepted and result.text == '', (heard, result)
        assert result.reason.startswith('not aligned'), result.reason


def test_a_keyword_squeezed_into_a_few_frames_is_no_keyword(rec, monkeypatch):
    # the search forced "hand" onto the start of "perform a spherical grasp" (no keyword
    # said) in 0.11-0.14 s; a spoken "hand" lasts about 0.3 s or more
    audio = synthesise('hand, perform a spherical grasp', 'en-us', 175)
    # (its lattice has "cylindrical" beside "spherical" at 0.45: the check is not tested here)
    monkeypatch.setattr(rec, 'max_rival', None)
    assert rec.recognize(audio).accepted
    assert rec.keyword_seconds() >= MIN_KEYWORD_S > 0.1
    monkeypatch.setattr(rec, 'aligner', None)
    for kw_end, accepted in [(52, False), (75, True)]:
        segs = [('<sil>', 0, 40), ('hand', 41, kw_end), ('perform', kw_end + 1, 120),
                ('a', 121, 130), ('spherical', 131, 180), ('grasp', 181, 220)]

        def decode(_audio, _decoder=None, segs=segs):
            rec.last_seg = segs
            return 'hand perform a spherical grasp'
        monkeypatch.setattr(rec, '_decode', decode)
        result = rec.recognize(audio)
        assert rec.keyword_seconds() == pytest.approx((kw_end - 40) / 100.0)
        assert result.accepted is accepted and result.keyword is accepted, result
        if not accepted:
            assert result.reason.startswith('no keyword') and result.text == ''
    rec.last_seg = [('<sil>', 0, 40), ('open', 41, 90)]
    assert rec.keyword_seconds() == 0.0


def test_a_partial_path_ending_in_a_verb_is_not_acted_on(rec, monkeypatch):
    # "hand, pass me the salt" came back as the partial path "hand not fingers open": it
    # parses (S -> INTJ VP, VP -> VB), but the voice grammar has no bare "open"
    audio = synthesise('hand, pass me the salt', 'en-us', 160)
    monkeypatch.setattr(rec, 'aligner', None)
    monkeypatch.setattr(rec, 'min_keyword_s', 0.0)
    monkeypatch.setattr(rec, 'kws_threshold', None)
    monkeypatch.setattr(rec, 'verify_threshold', None)
    monkeypatch.setattr(rec, 'tail_verify', None)
    for name in NO_EDGES:       # the fake paths below have no word segments of their own
        monkeypatch.setattr(rec, name, None)
    for heard, accepted in [('hand not fingers open', False), ('hand please release', False),
                            ('hand no stop', True), ('hand power down', True),
                            ('hand no open the hand', True)]:
        monkeypatch.setattr(rec, '_decode', lambda _audio, _decoder=None, h=heard: h)
        result = rec.recognize(audio)
        assert result.accepted is accepted, (heard, result)
        if not accepted:
            assert 'ends in a verb' in result.reason


def test_retry_decoders_take_their_own_language_weight():
    rec = SpeechRecognizer(keyword='hand')
    assert [d.config['lw'] for _, d in rec.retry] == [10.0, 10.0, 6.5]
    assert rec.retry[2][1].config['wip'] == pytest.approx(0.65)
    assert rec.retry[1][1].config['topn'] == 8 and rec.decoder.config['lw'] == 10.0
    assert rec.retry[0][0] == 60.0 and rec.retry[0][1] is rec.decoder


def test_accept_refuses_a_command_and_the_utterance_is_retried(monkeypatch):
    asked = []

    def accept(text):
        asked.append(text)
        return False
    rec = SpeechRecognizer(keyword='hand', retry=({'dither': 60.0},), accept=accept)
    result = rec.recognize(synthesise('hand, perform a pinch grasp', 'en-us', 160))
    assert not result.accepted and result.text == '' and result.reason.startswith('not a command')
    assert len(asked) == 2 and all(t.endswith('pinch grasp') for t in asked), asked
    rec.accept = lambda text: 'pinch' in text
    assert rec.recognize(synthesise('hand, perform a pinch grasp', 'en-us', 160)).accepted


def test_retry_empty_decodes_a_path_less_utterance_again(monkeypatch):
    rec = SpeechRecognizer(keyword='hand', retry=({'dither': 60.0},), retry_empty=True,
                           check_alignment=False, min_keyword_s=0.0, kws_threshold=None)
    answers = iter(['', 'hand open hand'])
    monkeypatch.setattr(rec, '_decode', lambda _audio, _decoder=None: next(answers))
    result = rec.recognize(synthesise('hand, open hand', 'en-us', 160))
    assert result.accepted and result.text == 'open hand'


def test_voice_heads_and_pronunciations_options():
    rec = SpeechRecognizer(keyword='hand', heads=VOICE_HEADS, pronunciations=PRONUNCIATIONS,
                           retry=())
    assert '<NP> = (<DT> <JJ> (grasp | grip))' in rec.jsgf
    assert rec.extra_prons['grasp'] == ['G R AA S P']
    result = rec.recognize(synthesise('hand, perform a spherical grasp', 'en-us', 160))
    assert result.accepted and result.text.endswith('spherical grasp'), result
    result = rec.recognize(synthesise('hand, stop', 'en-us', 130))
    assert result.accepted and result.text == 'stop'


#: A lattice as pocketsphinx writes it (write_htk): "close" (0.7) or "open" (0.3) the hand.
LATTICE = """# Lattice generated by PocketSphinx
VERSION=1.0
start=5
end=0
N=6	L=6
I=0	t=1.60	W=!SENT_END	v=1
I=1	t=1.20	W=hand	v=1
I=2	t=1.20	W=hand	v=1
I=3	t=0.80	W=close	v=1
I=4	t=0.80	W=open	v=1
I=5	t=0.40	W=hand	v=1
J=0	S=5	E=3	a=-200.0	p=0.7
J=1	S=5	E=4	a=-200.0	p=0.3
J=2	S=3	E=1	a=-150.0	p=0.7
J=3	S=4	E=2	a=-160.0	p=0.3
J=4	S=1	E=0	a=-90.0	p=0.7
J=5	S=2	E=0	a=-90.0	p=0.3
"""


def test_rivals_sum_the_lattice_posteriors_of_other_commands_at_a_deciding_word():
    lattice = read_htk_lattice(LATTICE)
    assert lattice[0][3] == (0.8, 'close') and (3, 1, 0.7) in lattice[1]
    segs = [('<sil>', 0, 39), ('hand', 40, 79), ('close', 80, 119), ('hand', 120, 159)]
    [(word, own, value, rival)] = rivals(lattice, segs, skip=1)
    assert (word, value) == ('close', 'open')
    assert own == pytest.approx(0.7) and rival == pytest.approx(0.3)
    # "release" opens the hand as "open" does: it is no rival of "open"
    released = read_htk_lattice(LATTICE.replace('W=close', 'W=release'))
    assert rivals(released, [('open', 80, 119)]) == [('open', pytest.approx(1.0), '', 0.0)]
    # words that decide nothing ("hand", "the") have no rivals; no lattice, no rivals
    assert rivals(lattice, [('hand', 40, 79), ('the', 80, 119)]) == []
    assert rivals(({}, []), segs, skip=1) == [('close', 0.0, '', 0.0)]


@pytest.mark.parametrize('word', sorted(DECIDING))
def test_deciding_words_decide_what_the_nlu_does(nlu, word):
    sentence = {'power': 'power down the hand', 'down': 'power down the hand',
                'stop': 'stop the hand', 'open': 'open the hand', 'close': 'close the hand',
                'release': 'release the hand', 'three': 'perform a three finger grasp',
                'two': 'perform a two finger grasp'}.get(word, f'perform a {word} grasp')
    r = nlu.understand(sentence)
    assert DECIDING[word] in (r.action, r.grasp), (sentence, r)


def _rival_lattice(rec, value_word, rival_word, rival_p):
    """Build a lattice from the last path: `rival_word` beside `value_word` at rival_p."""
    segs = [s for s in rec.last_seg if not s[0].startswith(('<', '['))]
    lines, links = [], []
    for i, (w, s, e) in enumerate(segs):
        lines.append(f'I={i}\tt={s / 100:.2f}\tW={w}')
    end = len(segs)
    lines.append(f'I={end}\tt={(segs[-1][2] + 1) / 100:.2f}\tW=!SENT_END')
    for i in range(end):
        p = 1.0 - rival_p if segs[i][0] == value_word else 1.0
        links.append(f'J={i}\tS={i}\tE={i + 1}\tp={p}')
    k = [w for w, _, _ in segs].index(value_word)
    lines.append(f'I={end + 1}\tt={segs[k][1] / 100:.2f}\tW={rival_word}')
    links.append(f'J={end}\tS={end + 1}\tE={k + 1}\tp={rival_p}')
    return read_htk_lattice('\n'.join(lines + links))


def test_a_command_whose_deciding_word_has_a_strong_rival_is_not_acted_on(monkeypatch):
    rec = SpeechRecognizer(keyword='hand', max_rival=0.15, rival_retry=False)
    audio = synthesise('hand, close the hand', 'en-us', 160)
    # the real lattice of a clean command: no rival, acted on
    result = rec.recognize(audio)
    assert result.accepted and result.text.startswith('close'), result
    assert result.rival < 0.15
    text = result.text
    # "open" in the lattice beside "close" at posterior 0.4: no /speech/text, a reason
    monkeypatch.setattr(rec, 'lattice',
                        lambda _decoder=None: _rival_lattice(rec, 'close', 'open', 0.4))
    result = rec.recognize(audio)
    assert not result.accepted and result.text == '', result
    assert result.reason.startswith('low confidence') and "'open'" in result.reason
    assert result.rival == pytest.approx(0.4) and result.rival_value == 'open'
    # a weak rival (0.1), the same word said another way, a word deciding nothing: acted on
    for word, p in [('open', 0.1), ('close(2)', 0.4), ('fingers', 0.4)]:
        monkeypatch.setattr(rec, 'lattice', lambda _decoder=None, w=word, p=p:
                            _rival_lattice(rec, 'close', w, p))
        result = rec.recognize(audio)
        assert result.accepted and result.text == text, (word, result)
    # no check (max_rival None): the rival is reported, the command passes
    monkeypatch.setattr(rec, 'max_rival', None)
    monkeypatch.setattr(rec, 'lattice',
                        lambda _decoder=None: _rival_lattice(rec, 'close', 'open', 0.4))
    result = rec.recognize(audio)
    assert result.accepted and result.rival == pytest.approx(0.4)


def test_a_low_confidence_command_is_decoded_again(monkeypatch):
    rec = SpeechRecognizer(keyword='hand', max_rival=0.15, retry=({'dither': 60.0},))
    audio = synthesise('hand, close the hand', 'en-us', 160)
    calls = []

    def lattice(_decoder=None):
        calls.append(_decoder)
        return _rival_lattice(rec, 'close', 'open', 0.4 if len(calls) == 1 else 0.05)
    monkeypatch.setattr(rec, 'lattice', lattice)
    result = rec.recognize(audio)
    assert len(calls) == 2 and result.accepted and result.text.startswith('close'), result
    assert calls == [rec.decoder, rec.decoder] and result.rival == pytest.approx(0.05)


def test_rival_align_acts_when_the_words_outscore_the_rival(monkeypatch):
    rec = SpeechRecognizer(keyword='hand', max_rival=0.15, rival_retry=False, rival_align=True)
    audio = synthesise('hand, close the hand', 'en-us', 160)
    monkeypatch.setattr(rec, 'lattice',
                        lambda _decoder=None: _rival_lattice(rec, 'close', 'open', 0.4))
    heard = rec._dithered(audio, rec.dither)
    path = rec.recognize(audio).heard
    assert path.startswith('hand close')
    said = rec.alignment_score(heard, path)
    assert said > rec.alignment_score(heard, path.replace('close', 'open'))
    result = rec.recognize(audio)   # "close" aligns better than "open": acted on
    assert result.accepted and result.text.startswith('close'), result
    # the spoken words lose to the rival: turned away
    monkeypatch.setattr(rec, 'alignment_score',
                        lambda _audio, text: 1.0 if 'open' in text else 0.5)
    result = rec.recognize(audio)
    assert not result.accepted and result.reason.startswith('low confidence'), result


def test_keyword_spotter_turns_ordinary_speech_away_and_passes_a_command():
    # espeak-ng en-us at 130 wpm: the grammar search forces 'hand' onto the start of this
    # sentence and the recogniser as it was (no spotter, min_keyword_s 0.2) acts on it (a
    # grasp); pocketsphinx's keyphrase search finds no 'hand' in that keyword's audio
    spoken = synthesise("The meeting was moved to three o'clock on Friday", 'en-us', 130)
    plain = SpeechRecognizer(keyword='hand', kws_threshold=None, min_keyword_s=0.2,
                             verify_threshold=None, heads=None, retry_empty=0,
                             tail_verify=None, **NO_EDGES)
    assert plain.recognize(spoken).accepted
    rec = SpeechRecognizer(keyword='hand', min_keyword_s=0.2, verify_threshold=None,
                           heads=None, retry_empty=0, tail_verify=None, **NO_EDGES)
    assert rec.kws_threshold == KWS_THRESHOLD is not None
    result = rec.recognize(spoken)
    assert not result.accepted and not result.keyword
    assert result.reason.startswith('keyword not confirmed'), result
    assert not rec.keyword_fires(spoken, threshold=1e-40)
    assert not SpeechRecognizer(keyword='hand').recognize(spoken).accepted   # the defaults
    for command in (synthesise('hand, open hand', 'en-us', 160),
                    synthesise('hand open hand', 'en-us', 160)):   # with and without a pause
        result = rec.recognize(command)
        assert result.accepted and result.text == 'open hand', result
        assert rec.keyword_fires(command)


def test_keyword_spotter_also_guards_arming(monkeypatch):
    # a path of the keyword alone arms the recogniser only when the spotter confirms it
    rec = SpeechRecognizer(keyword='hand', kws_threshold=1e-30, retry=(), min_keyword_s=0.0)
    monkeypatch.setattr(rec, '_decode', lambda _audio, _decoder=None: 'hand')
    audio = synthesise('hand', 'en-us', 160)
    monkeypatch.setattr(rec, 'keyword_fires', lambda _audio: True)
    assert rec.recognize(audio, at=0.0).reason.startswith('keyword alone')
    assert rec._armed_until is not None
    rec._armed_until = None
    monkeypatch.setattr(rec, 'keyword_fires', lambda _audio: False)
    result = rec.recognize(audio, at=10.0)
    assert result.reason.startswith('keyword not confirmed'), result
    assert rec._armed_until is None


def test_verification_turns_ordinary_speech_with_a_spoken_hand_away(rec, nlu):
    # espeak-ng en-us 160, clean: the keyword is really there ("... a hand ..."), the spotter
    # confirms it, and the grammar search forces the rest onto "release two grip fingers"
    # (open): the recogniser without verification acts on it (as the shipped one did in the
    # held-out bench, every noun in its grammar); its words fit the audio far worse than a
    # phone loop does
    spoken = synthesise('Give me a hand with these heavy boxes please', 'en-us', 160)
    plain = SpeechRecognizer(keyword='hand', verify_threshold=None, heads=None, retry_empty=0,
                             tail_verify=None, **NO_EDGES)
    heard = plain.recognize(spoken)
    assert heard.accepted and heard.verify is None, heard
    assert nlu.understand(heard.text).action is not None, heard
    off_score = plain.verification_score(text=heard.heard)
    assert off_score is not None and off_score < VERIFY_THRESHOLD
    assert rec.verify_threshold == VERIFY_THRESHOLD is not None
    assert not rec.recognize(spoken).accepted                      # the defaults
    checked = SpeechRecognizer(keyword='hand', heads=None, retry_empty=0, **NO_EDGES)
    result = checked.recognize(spoken)
    assert not result.accepted and result.text == '', result
    assert result.reason.startswith('not verified'), result
    assert result.verify is not None and result.verify < VERIFY_THRESHOLD
    for command, expected in (('hand, open hand', ('open', None)),
                              ('hand, perform a pinch grasp', ('grasp', 'pinch'))):
        result = rec.recognize(synthesise(command, 'en-us', 160))
        assert result.accepted and result.verify >= VERIFY_THRESHOLD, result
        r = nlu.understand(result.text)
        assert (r.action, r.grasp) == expected, (result, r)


def test_verification_runs_only_on_a_command_about_to_be_acted_on(rec, monkeypatch):
    def refuse(*_args, **_kwargs):
        raise AssertionError('verification of an utterance that would not act')

    monkeypatch.setattr(rec, 'verification_score', refuse)
    for spoken in ('what time is it', 'perform a spherical grasp'):   # no keyword
        result = rec.recognize(synthesise(spoken, 'en-us', 160))
        assert not result.accepted and result.verify is None, result


def test_verification_refuses_a_threshold_that_is_not_a_number():
    for bad in (float('nan'), float('inf')):
        with pytest.raises(ValueError, match='verify_threshold'):
            SpeechRecognizer(keyword='hand', verify_threshold=bad)
