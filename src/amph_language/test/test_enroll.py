"""Wearer enrollment: the MLLR transform file, its estimation, the enroll CLI, the recogniser."""

import json
import os

import numpy as np
import pytest
import soundfile

from amph_language import enroll_cli
from amph_language.dcg import load_corpus
from amph_language.enrollment import (AcousticModel, alignment_scores, deltas, Enroller,
                                      load_script, read_transform, Transform, TransformError,
                                      viterbi_chain, words_of)
from amph_language.grammar import load_grammar
from amph_language.jsgf import read_dictionary
from amph_language.speech import model_paths, RATE, SpeechRecognizer
from amph_language.synth import synthesise

VOICE = ('en-us+m1', 140)


@pytest.fixture(scope='module')
def model():
    return AcousticModel()


@pytest.fixture(scope='module')
def enrolled(tmp_path_factory):
    """Ten script sentences read by one voice, their Enroller and transform file."""
    script = load_script()[:10]
    audio = [synthesise(s, *VOICE) for s in script]
    est = Enroller()
    for a, s in zip(audio, script):
        est.add(a, s)
    transform = est.estimate()
    path = str(tmp_path_factory.mktemp('mllr') / 'voice.mllr')
    transform.write(path)
    return {'script': script, 'audio': audio, 'est': est, 'transform': transform,
            'path': path}


def test_transform_file_round_trips(tmp_path):
    rng = np.random.default_rng(3)
    A = [np.eye(13) + 0.05 * rng.standard_normal((13, 13)) for _ in range(3)]
    b = [rng.standard_normal(13) for _ in range(3)]
    h = [1.0 + 0.1 * rng.random(13) for _ in range(3)]
    path = str(tmp_path / 't.mllr')
    Transform(A, b, h).write(path)
    tokens = open(path).read().split()
    assert tokens[:3] == ['1', '3', '13'] and len(tokens) == 2 + 3 * (1 + 13 * 15)
    back = read_transform(path, [13, 13, 13])
    for f in range(3):
        np.testing.assert_allclose(back.A[f], A[f], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(back.b[f], b[f], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(back.h[f], h[f], rtol=1e-6)
    mu = rng.standard_normal((5, 13))
    np.testing.assert_allclose(back.apply(mu, 1), mu @ A[1].T + b[1], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize('content,needle', [
    (None, 'cannot read'), ('', 'ends early'), ('1 3 13 0.5', 'ends early'),
    ('1 x', 'not a number'), ('0 3', 'classes'),
])
def test_malformed_transform_files(tmp_path, content, needle):
    path = tmp_path / 'bad.mllr'
    if content is not None:
        path.write_text(content)
    with pytest.raises(TransformError) as err:
        read_transform(str(path), [13, 13, 13])
    assert needle in str(err.value) and '\n' not in str(err.value)


def test_transform_for_other_streams_or_with_nan_is_refused(tmp_path):
    path = str(tmp_path / 't.mllr')
    Transform.identity([39]).write(path)
    with pytest.raises(TransformError, match='streams'):
        read_transform(path, [13, 13, 13])
    t = Transform.identity()
    t.b[0][3] = np.nan
    t.write(path)
    with pytest.raises(TransformError, match='NaN'):
        read_transform(path)
    t = Transform.identity()
    t.h[2][0] = 0.0
    t.write(path)
    with pytest.raises(TransformError, match='variance'):
        read_transform(path)
    with open(path, 'a') as f:
        f.write('7\n')
    with pytest.raises(TransformError, match='after the end'):
        read_transform(path)


def synthetic_frames(model, rng, shift=None, A=None, n=40):
    """Frames drawn from each CI state's mixture with transformed means: feats, alignment."""
    feats, frames = [], []
    for p in model.phones:
        c = model.codebook[p]
        for j in range(3):
            w = np.exp(model.logw[p, j])                     # (stream, density)
            x = np.zeros((n, model.n_feat, model.dim))
            for f in range(model.n_feat):
                k = rng.choice(w.shape[1], size=n, p=w[f] / w[f].sum())
                mu = model.means[c, f, k]
                if A is not None:
                    mu = mu @ A[f].T
                if shift is not None:
                    mu = mu + shift[f]
                x[:, f] = mu + rng.standard_normal((n, model.dim)) * np.sqrt(
                    model.variances[c, f, k])
            frames.extend((len(feats) * n + t, p, j) for t in range(n))
            feats.append(x.reshape(n, -1))
    return np.concatenate(feats), frames


def test_estimation_recovers_a_known_bias(model):
    # model standard deviations are ~9 (variances ~88), so ~5000 frames leave ~0.13 of
    # sampling noise per dimension: shifts of up to 3 are recovered to within 0.6
    rng = np.random.default_rng(0)
    shift = [rng.uniform(-3.0, 3.0, model.dim) for _ in range(model.n_feat)]
    feats, frames = synthetic_frames(model, rng, shift=shift)
    est = Enroller(model=model)
    est.add_frames(feats, frames)
    bias = est.estimate(min_frames=10 ** 9, iterations=5)   # too few frames: bias only
    assert bias.mode == 'bias'
    full = est.estimate(min_frames=0, iterations=5, tau=0.0)
    assert full.mode == 'full'
    pulled = est.estimate(min_frames=0, iterations=5, tau=10.0)
    for f in range(model.n_feat):                   # tau pulls towards the identity
        assert 0.02 < np.max(np.abs(pulled.b[f])) < np.max(np.abs(full.b[f]))
    one_pass = est.estimate(min_frames=10 ** 9, iterations=1)
    err = [np.max(np.abs(t.b[f] - shift[f])) for t in (bias, full, one_pass)
           for f in range(model.n_feat)]
    assert max(err[:6]) < 0.6, err
    assert max(err[:3]) < max(err[6:]), err        # the EM passes get closer than one pass
    for f in range(model.n_feat):
        np.testing.assert_allclose(bias.A[f], np.eye(model.dim))
        assert np.max(np.abs(full.A[f] - np.eye(model.dim))) < 0.15
    # the model's own likelihood of the frames rises with either
    assert est.loglik(bias) > est.loglik() + 0.5 and est.loglik(full) > est.loglik() + 0.5
    # no shift: no bias beyond the sampling noise
    feats0, frames0 = synthetic_frames(model, rng)
    est0 = Enroller(model=model)
    est0.add_frames(feats0, frames0)
    b0 = est0.estimate(min_frames=10 ** 9)
    assert max(np.max(np.abs(b0.b[f])) for f in range(model.n_feat)) < 0.6


def test_estimation_recovers_a_known_scaling(model):
    rng = np.random.default_rng(1)
    A = [np.diag(rng.uniform(0.85, 1.15, model.dim)) for _ in range(model.n_feat)]
    feats, frames = synthetic_frames(model, rng, A=A, n=60)
    est = Enroller(model=model)
    est.add_frames(feats, frames)
    full = est.estimate(min_frames=0, tau=0.0, iterations=5)
    for f in range(model.n_feat):
        assert np.max(np.abs(np.diag(full.A[f]) - np.diag(A[f]))) < 0.1, (
            f, np.diag(full.A[f]) - np.diag(A[f]))


def test_nothing_aligned_cannot_be_estimated(model):
    est = Enroller(model=model)
    with pytest.raises(ValueError, match='no enrollment speech'):
        est.estimate()
    with pytest.raises(ValueError, match='not in the pronunciation dictionary'):
        est.add(synthesise('hello', *VOICE), 'qwzxv hello')


def test_viterbi_chain_and_deltas():
    scores = np.full((6, 3), -10.0)
    scores[[0, 1], 0] = 0.0
    scores[[2, 3, 4], 1] = 0.0
    scores[5, 2] = 0.0
    assert viterbi_chain(scores).tolist() == [0, 0, 1, 1, 1, 2]
    assert viterbi_chain(np.zeros((2, 3))) is None
    c = np.arange(8, dtype=float)[:, None] ** 2
    d = deltas(c)
    assert d.shape == (8, 3)
    assert d[4, 1] == c[6, 0] - c[2, 0]
    assert d[4, 2] == (c[7, 0] - c[3, 0]) - (c[5, 0] - c[1, 0])
    assert d[0, 1] == c[2, 0] - c[0, 0]             # first frame repeated before the start


def test_enrollment_raises_the_decoders_alignment_score(enrolled):
    est = enrolled['est']
    assert sum(u['aligned'] for u in est.utterances) >= 8 and est.frames > 1000
    assert enrolled['transform'].mode == 'full'
    assert est.loglik(enrolled['transform']) > est.loglik() + 1.0
    pairs = list(zip(enrolled['audio'], enrolled['script']))
    before = alignment_scores(pairs)
    after = alignment_scores(pairs, mllr=enrolled['path'])
    both = [(b, a) for b, a in zip(before, after) if b is not None and a is not None]
    assert len(both) >= 8
    assert sum(a > b for b, a in both) >= len(both) - 1, both
    assert sum(a - b for b, a in both) > 0


def test_recogniser_with_and_without_the_transform(enrolled, tmp_path):
    audio = synthesise('hand, perform a pinch grasp', *VOICE)
    plain = SpeechRecognizer(retry=())
    adapted = SpeechRecognizer(mllr=enrolled['path'])
    assert plain.mllr is None and adapted.mllr == os.path.abspath(enrolled['path'])
    for rec in (plain, adapted):
        r = rec.recognize(audio)
        assert r.accepted and 'pinch' in r.text, r
    # the file is really applied: a transform moving every mean far away hears nothing
    far = Transform.identity()
    for f in range(3):
        far.b[f] += 40.0
    far.write(str(tmp_path / 'far.mllr'))
    r = SpeechRecognizer(mllr=str(tmp_path / 'far.mllr'), retry=(),
                         check_alignment=False).recognize(audio)
    assert not r.accepted, r
    for bad in ('missing.mllr', 'bad.mllr'):
        (tmp_path / 'bad.mllr').write_text('1 3 13 1 2')
        with pytest.raises(TransformError):
            SpeechRecognizer(mllr=str(tmp_path / bad))


def test_script_is_disjoint_from_the_commands():
    script = load_script()
    assert 20 <= len(script) <= 30
    prons = read_dictionary(model_paths()[1])
    lexicon = set(load_grammar().lexicon)
    corpus = {' '.join(words_of(e.text)) for e in load_corpus()}
    for sentence in script:
        words = words_of(sentence)
        assert 6 <= len(words) <= 12, sentence
        assert all(w in prons for w in words), sentence
        assert set(words) & lexicon <= {'a', 'the'}, sentence     # determiners only
        assert ' '.join(words) not in corpus
    # phonetically rich: every CI speech phone of the model is read at least twice
    counts = {}
    for sentence in script:
        for w in words_of(sentence):
            for ph in prons[w][0].split():
                counts[ph] = counts.get(ph, 0) + 1
    speech = [p for p in AcousticModel().phones if p not in ('SIL', '+NSN+', '+SPN+')]
    assert all(counts.get(p, 0) >= 2 for p in speech), \
        sorted((counts.get(p, 0), p) for p in speech)[:5]


def test_cli_bad_inputs(tmp_path, capsys):
    script = tmp_path / 'script.txt'
    script.write_text('a brown dog chased the yellow ball\nthe old judge took his coffee\n')
    mono = synthesise('a brown dog chased the yellow ball', *VOICE)
    soundfile.write(tmp_path / 'a.wav', mono, RATE)
    soundfile.write(tmp_path / 'stereo.wav', np.stack([mono, mono], axis=1), RATE)
    soundfile.write(tmp_path / 'low.wav', mono[::2], 8000)
    (tmp_path / 'text.wav').write_text('not audio')
    (tmp_path / 'empty').mkdir()
    out = str(tmp_path / 'o.mllr')
    cases = [
        (['--wav', str(tmp_path / 'missing.wav')], 'no such file'),
        (['--wav', str(tmp_path / 'a.wav'), str(tmp_path / 'stereo.wav')], 'mono'),
        (['--wav', str(tmp_path / 'a.wav'), str(tmp_path / 'low.wav')], '8000 Hz'),
        (['--wav', str(tmp_path / 'a.wav'), str(tmp_path / 'text.wav')], 'cannot read'),
        (['--wav', str(tmp_path / 'a.wav')], '1 recordings for 2'),
        (['--wav', str(tmp_path / 'empty')], 'no .wav files'),
    ]
    for args, needle in cases:
        assert enroll_cli.main(args + ['--text', str(script), '--out', out]) == 2, args
        err = capsys.readouterr().err
        assert needle in err and err.count('\n') == 1, (args, err)
    assert enroll_cli.main(['--wav', str(tmp_path / 'a.wav'), '--text', str(tmp_path / 'no'),
                            '--out', out]) == 2
    assert 'cannot read script' in capsys.readouterr().err
    assert enroll_cli.main(['--wav', str(tmp_path / 'a.wav'), '--text', str(script),
                            '--out', str(tmp_path / 'nodir' / 'o.mllr')]) == 2
    assert 'no such folder' in capsys.readouterr().err
    assert not os.path.exists(out)


def test_cli_writes_a_transform_the_recogniser_loads(tmp_path, capsys):
    script = load_script()[:4]
    (tmp_path / 'script.txt').write_text('\n'.join(script) + '\n')
    folder = tmp_path / 'wavs'
    folder.mkdir()
    for i, s in enumerate(script):
        soundfile.write(folder / f'{i:02d}.wav', synthesise(s, *VOICE), RATE)
    out = str(tmp_path / 'wearer.mllr')
    assert enroll_cli.main(['--wav', str(folder), '--text', str(tmp_path / 'script.txt'),
                            '--out', out, '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['aligned'] >= 3 and report['alignment_score_gain'] > 0
    assert report['loglik_per_frame_after'] > report['loglik_per_frame_before']
    assert [r['file'] for r in report['recordings']] == sorted(
        str(folder / f) for f in os.listdir(folder))
    assert read_transform(out, [13, 13, 13]).veclens == [13, 13, 13]


def test_words_of():
    assert words_of("The cat's hat, a box.") == ["the", "cat's", 'hat', 'a', 'box']
    assert load_corpus()
