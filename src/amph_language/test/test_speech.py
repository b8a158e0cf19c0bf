"""Speech recognition of synthesised commands (espeak-ng), keyword, audio conversion."""

import numpy as np
import pytest
import soundfile

from amph_language.nlu import Understander
from amph_language.speech import (AudioError, Endpointer, load_wav, RATE,
                                  SpeechRecognizer, to_mono_16k)
from amph_language.synth import synthesise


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
        result = rec.recognize(audio)
        assert result.accepted is accepted, (heard, result)
        if not accepted:
            assert 'incomplete hypothesis' in result.reason and result.text == ''


def test_a_partial_path_is_decoded_again(monkeypatch):
    rec = SpeechRecognizer(keyword='hand', retry=({'dither': 60.0}, {'topn': 8}),
                           check_alignment=False)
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
    # nothing at all, or a path without the keyword: not retried (other speech stays out)
    for first in ['', 'open hand']:
        seen.clear()
        monkeypatch.setattr(rec, '_decode', decoding([first, 'hand open hand', 'hand stop']))
        assert not rec.recognize(audio).accepted and len(seen) == 1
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
    for heard in ['hand open hand', 'hand power down the hand', 'hand no a pinch grasp']:
        monkeypatch.setattr(rec, '_decode', lambda _audio, _decoder=None, h=heard: h)
        result = rec.recognize(audio)
        assert not result.accepted and result.text == '', (heard, result)
        assert result.reason.startswith('not aligned'), result.reason
