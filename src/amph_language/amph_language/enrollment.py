"""Wearer enrollment: a global mean MLLR transform of pocketsphinx's en-us model (no rclpy).

The wearer reads a short script once (data/enrollment.txt: phonetically rich sentences that
share no sentence and no content word with the commands); from those recordings a speaker
transform of the acoustic model's Gaussian means is estimated and written in sphinx's MLLR
text format, which pocketsphinx loads with its `mllr` option
(SpeechRecognizer(mllr=PATH), the speech node's parameter `mllr`).

    est = Enroller()
    for audio, text in zip(recordings, script):
        est.add(audio, text)                  # int16 mono 16 kHz, the words read
    transform = est.estimate()                # Transform: per stream A, b, h
    transform.write('wearer.mllr')

How (sphinxtrain is not available, so all of it is here, in NumPy):
- features: pocketsphinx's own front end (its C library's fe_* functions through ctypes,
  configured from a decoder's config: the model's feat.params, noise removal included),
  then batch CMN and 1s_c_d_dd deltas as feat.c computes them (three streams of 13);
- alignment: pocketsphinx's forced alignment gives the word segments (the two-pass state
  alignment of pocketsphinx 5.1.1 crashes), and a Viterbi pass inside each word gives the
  states, over the word's context-independent phones (3 states each; the CI senones'
  mixture weights, read from `sendump`, over the phone's codebook: PTM codebooks are the
  CI phones, so CD senones share them);
- statistics: each aligned frame's posterior over its codebook's 128 Gaussians per stream;
- transform: the closed-form row-by-row solution for diagonal covariances (Leggetter &
  Woodland 1995), mu' = A mu + b per stream, one global class, h = 1 (variances kept),
  pulled towards the identity by `tau` and replaced by a bias-only transform when there are
  fewer than `min_frames` aligned speech frames.
"""

import ctypes
import math
import os
import re
import struct
import tempfile

import numpy as np

from amph_language.speech import force_align, model_paths

#: The shipped enrollment script (package data).
SCRIPT = 'enrollment.txt'

#: Below this many aligned speech frames (10 ms each), only a bias is estimated.
MIN_FRAMES = 300

#: Pull of each transform row towards the identity, relative to the data's own weight
#: (each row's normal equations G w = k become (G + TAU diag G) w = k + TAU diag(G) w_id;
#: 0 = plain maximum likelihood). Chosen on the tuning voices (bench_language.py --set
#: tuning --enroll '{"tau": T}'): 0.01, 1, 3, 10, 30 gave trained/untrained success
#: 90.0/90.0, 93.6/90.4, 95.0/92.2, 91.4/93.9, 88.6/94.3 % and 5, 5, 4, 2, 3 wrong actions
#: (unadapted: 88.6/91.7 %, 1 wrong); 10 is the one with out-of-grammar actions at 0.
TAU = 10.0

#: EM passes of the estimation (posteriors recomputed with the adapted means).
ITERATIONS = 4

#: log of pocketsphinx's 8-bit mixture weight unit (logbase 1.0001, shifted by 10 bits).
_MIXW_UNIT = 1024.0 * math.log(1.0001)


class TransformError(ValueError):
    """A transform file that cannot be used; str() is a one-line reason."""


class EnrollmentError(ValueError):
    """Enrollment input that cannot be used; str() is a one-line reason."""


def load_script(path=None):
    """Return the sentences of an enrollment script (one a line, '#' comments)."""
    if path is None:
        from amph_language.grammar import data_path
        path = data_path(SCRIPT)
    try:
        with open(path, encoding='utf-8') as f:
            lines = [ln.split('#', 1)[0].strip() for ln in f]
    except OSError as exc:
        raise EnrollmentError(f'cannot read script {path}: {exc.strerror or exc}') from exc
    return [ln for ln in lines if ln]


def words_of(sentence):
    """Return the dictionary words of a sentence (lower case, punctuation dropped)."""
    return re.findall(r"[a-z']+", sentence.lower())


# --- transform file ------------------------------------------------------------------

class Transform:
    """A one-class MLLR transform: per stream A (n x n), b (n), h (n, variance scale)."""

    def __init__(self, A, b, h=None):
        """Build from per-stream lists; h defaults to ones (variances unchanged)."""
        self.A = [np.asarray(a, dtype=np.float64) for a in A]
        self.b = [np.asarray(v, dtype=np.float64) for v in b]
        self.h = ([np.ones_like(v) for v in self.b] if h is None
                  else [np.asarray(v, dtype=np.float64) for v in h])
        for a, v, s in zip(self.A, self.b, self.h):
            n = v.size
            if a.shape != (n, n) or s.shape != (n,):
                raise TransformError(f'inconsistent stream shapes {a.shape}, {v.shape}, '
                                     f'{s.shape}')

    @classmethod
    def identity(cls, veclens=(13, 13, 13)):
        """Return the transform that changes nothing."""
        return cls([np.eye(n) for n in veclens], [np.zeros(n) for n in veclens])

    @property
    def veclens(self):
        """Return the length of each stream."""
        return [v.size for v in self.b]

    def apply(self, mean, stream):
        """Return transformed means (..., n) of one stream: A mu + b."""
        return mean @ self.A[stream].T + self.b[stream]

    def text(self):
        """Return the transform in sphinx's MLLR text format (ps_mllr_read)."""
        out = ['1', str(len(self.b))]
        for a, v, s in zip(self.A, self.b, self.h):
            out.append(str(v.size))
            out.extend(' '.join(f'{x:.8g}' for x in row) for row in a)
            out.append(' '.join(f'{x:.8g}' for x in v))
            out.append(' '.join(f'{x:.8g}' for x in s))
        return '\n'.join(out) + '\n'

    def write(self, path):
        """Write the transform file (atomically: a partial file is never left)."""
        folder = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(dir=folder, prefix='.mllr_')
        with os.fdopen(fd, 'w') as f:
            f.write(self.text())
        os.replace(tmp, path)


def read_transform(path, veclens=None):
    """Read a sphinx MLLR file; TransformError (one line) when missing or malformed.

    Only one class is used (pocketsphinx applies class 0). veclens: the stream lengths the
    model needs (e.g. [13, 13, 13]); a file for other streams is refused.
    """
    try:
        with open(path) as f:
            tokens = f.read().split()
    except OSError as exc:
        raise TransformError(f'cannot read MLLR file {path}: {exc.strerror or exc}') from exc
    except UnicodeDecodeError:
        raise TransformError(f'MLLR file {path} is not text') from None
    pos = 0

    def take(n, kind=float):
        nonlocal pos
        if pos + n > len(tokens):
            raise TransformError(f'MLLR file {path} ends early (token {pos + n} of '
                                 f'{len(tokens)})')
        try:
            vals = [kind(t) for t in tokens[pos:pos + n]]
        except ValueError:
            raise TransformError(f'MLLR file {path}: not a number near token {pos}') from None
        pos += n
        if kind is float and not all(math.isfinite(v) for v in vals):
            raise TransformError(f'MLLR file {path} holds NaN or infinite values')
        return vals

    n_class, n_feat = take(2, int)
    if n_class < 1 or not 1 <= n_feat <= 8:
        raise TransformError(f'MLLR file {path}: {n_class} classes, {n_feat} streams')
    A, b, h = [], [], []
    for _ in range(n_feat):
        (n,) = take(1, int)
        if not 1 <= n <= 256:
            raise TransformError(f'MLLR file {path}: stream length {n}')
        for m in range(n_class):
            a = np.array(take(n * n)).reshape(n, n)
            v = np.array(take(n))
            s = np.array(take(n))
            if m == 0:
                A.append(a)
                b.append(v)
                h.append(s)
    if pos != len(tokens):
        raise TransformError(f'MLLR file {path}: {len(tokens) - pos} tokens after the end')
    t = Transform(A, b, h)
    if veclens is not None and list(t.veclens) != list(veclens):
        raise TransformError(f'MLLR file {path} has streams {t.veclens}, the model needs '
                             f'{list(veclens)}')
    if any(np.any(s <= 0) for s in t.h):
        raise TransformError(f'MLLR file {path}: a variance scale is not positive')
    return t


# --- the acoustic model's files --------------------------------------------------------

def read_s3(path):
    """Read a sphinx s3 Gaussian file (means/variances): (codebook, stream, density, dim)."""
    with open(path, 'rb') as f:
        data = f.read()
    end = data.find(b'endhdr\n')
    if not data.startswith(b's3') or end < 0:
        raise ValueError(f'{path}: not an s3 file')
    off = end + len(b'endhdr\n')
    order = '<' if struct.unpack('<I', data[off:off + 4])[0] == 0x11223344 else '>'
    off += 4
    n_cb, n_feat, n_den = struct.unpack(order + '3i', data[off:off + 12])
    off += 12
    veclen = struct.unpack(order + f'{n_feat}i', data[off:off + 4 * n_feat])
    off += 4 * n_feat
    (total,) = struct.unpack(order + 'i', data[off:off + 4])
    off += 4
    if len(set(veclen)) != 1 or total != n_cb * n_den * sum(veclen):
        raise ValueError(f'{path}: unexpected dimensions {n_cb} {n_feat} {n_den} {veclen}')
    vals = np.frombuffer(data, dtype=order + 'f4', count=total, offset=off)
    return vals.astype(np.float64).reshape(n_cb, n_feat, n_den, veclen[0])


def read_ci_senones(path):
    """Read a binary mdef (BMDF): (CI phone names, {phone: its 3 CI senone ids})."""
    with open(path, 'rb') as f:
        data = f.read()
    if data[:4] != b'BMDF':
        raise ValueError(f'{path}: not a binary mdef')
    (hdr_len,) = struct.unpack('<i', data[8:12])
    off = 12 + hdr_len
    n_ci, _n_phone, n_emit, _n_ci_sen, n_sen, _tmat, n_sseq, _ctx, _tree, _sil = \
        struct.unpack('<10i', data[off:off + 40])
    off += 40
    names = []
    for _ in range(n_ci):
        e = data.index(b'\0', off)
        names.append(data[off:e].decode())
        off = e + 1
    # the senone sequences end the file; CI phones come first in the phone table
    sseq = np.frombuffer(data, dtype='<i2', count=n_sseq * n_emit,
                         offset=len(data) - 2 * n_sseq * n_emit).reshape(n_sseq, n_emit)
    ci = {name: [int(s) for s in sseq[i]] for i, name in enumerate(names)}
    flat = [s for v in ci.values() for s in v]
    if sorted(flat) != list(range(n_ci * n_emit)) or sseq.max() >= n_sen:
        raise ValueError(f'{path}: unexpected senone table')
    return names, ci, n_sen


def read_sendump(path, n_sen):
    """Read PTM mixture weights (sendump): natural-log weights (stream, density, senone)."""
    with open(path, 'rb') as f:
        data = f.read()
    off = 0
    clusters = 0
    while True:
        (n,) = struct.unpack('<i', data[off:off + 4])
        off += 4
        if n == 0:
            break
        line = data[off:off + n].rstrip(b'\0').decode(errors='replace')
        off += n
        if line.startswith('cluster_count '):
            clusters = int(line.split()[1])
    if clusters:
        raise ValueError(f'{path}: clustered (4-bit) weights are not supported')
    rows, cols = struct.unpack('<2i', data[off:off + 8])
    off += 8
    n_feat = (len(data) - off) // (rows * cols)
    if cols != n_sen or n_feat * rows * cols != len(data) - off:
        raise ValueError(f'{path}: unexpected size')
    q = np.frombuffer(data, dtype=np.uint8, count=n_feat * rows * cols, offset=off)
    return -q.reshape(n_feat, rows, cols).astype(np.float64) * _MIXW_UNIT


class AcousticModel:
    """The parts of a PTM sphinx model enrollment needs (CI senones, codebooks)."""

    def __init__(self, hmm=None, varfloor=1e-4):
        """Read means, variances, CI senones and their mixture weights from `hmm`."""
        hmm = hmm or model_paths()[0]
        self.hmm = hmm
        self.means = read_s3(os.path.join(hmm, 'means'))
        self.variances = np.maximum(read_s3(os.path.join(hmm, 'variances')), varfloor)
        self.phones, self.ci_senones, n_sen = read_ci_senones(os.path.join(hmm, 'mdef'))
        if self.means.shape[0] != len(self.phones):
            raise ValueError('not a PTM model: one codebook per CI phone expected')
        logw = read_sendump(os.path.join(hmm, 'sendump'), n_sen)
        # per phone and state: (stream, density) log weights, normalised
        self.logw = {}
        for p, sens in self.ci_senones.items():
            for j, s in enumerate(sens):
                w = logw[:, :, s]
                self.logw[p, j] = w - _logsumexp(w, axis=1)[:, None]
        self.codebook = {p: i for i, p in enumerate(self.phones)}
        self.n_feat = self.means.shape[1]
        self.dim = self.means.shape[3]
        self._consts = -0.5 * (self.dim * math.log(2 * math.pi)
                               + np.log(self.variances).sum(axis=-1))

    def gauss_ll(self, x, phone, means=None):
        """Return per-stream Gaussian log likelihoods (frames, stream, density)."""
        c = self.codebook[phone]
        mu = self.means[c] if means is None else means[c]
        var = self.variances[c]
        xs = x.reshape(len(x), self.n_feat, 1, self.dim)
        d = ((xs - mu[None]) ** 2 / var[None]).sum(axis=-1)
        return self._consts[c][None] - 0.5 * d

    def state_ll(self, gll, phone, state):
        """Return a CI senone's log likelihood per frame from gauss_ll's output."""
        return _logsumexp(gll + self.logw[phone, state][None], axis=2).sum(axis=1)


def _logsumexp(a, axis):
    m = np.max(a, axis=axis, keepdims=True)
    return (m + np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True))).squeeze(axis)


# --- features: pocketsphinx's front end ------------------------------------------------

class FrontEnd:
    """pocketsphinx's MFCC front end (its C library through ctypes) + CMN + deltas."""

    def __init__(self, config_json):
        """Build from a decoder's config (Decoder.config.dumps(): feat.params applied)."""
        from pocketsphinx import _pocketsphinx
        p = ctypes.POINTER
        lib = ctypes.CDLL(_pocketsphinx.__file__)
        lib.ps_config_parse_json.restype = ctypes.c_void_p
        lib.ps_config_parse_json.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
        lib.ps_config_free.argtypes = [ctypes.c_void_p]
        lib.fe_init_auto_r.restype = ctypes.c_void_p
        lib.fe_init_auto_r.argtypes = [ctypes.c_void_p]
        lib.fe_free.argtypes = [ctypes.c_void_p]
        lib.fe_start_utt.argtypes = [ctypes.c_void_p]
        lib.fe_process_utt.argtypes = [ctypes.c_void_p, p(ctypes.c_int16), ctypes.c_size_t,
                                       p(p(p(ctypes.c_float))), p(ctypes.c_int32)]
        lib.fe_end_utt.argtypes = [ctypes.c_void_p, p(ctypes.c_float), p(ctypes.c_int32)]
        lib.ckd_free_2d.argtypes = [ctypes.c_void_p]
        self._lib = lib
        cfg = json_config = lib.ps_config_parse_json(None, config_json.encode())
        if not json_config:
            raise RuntimeError('pocketsphinx could not parse its own configuration')
        self._fe = lib.fe_init_auto_r(cfg)
        lib.ps_config_free(cfg)  # the front end holds its own reference
        if not self._fe:
            raise RuntimeError('pocketsphinx front end failed to start')
        import json
        self.ncep = int(json.loads(config_json).get('ceplen', 13))

    def cepstra(self, audio):
        """Return the MFCCs (frames, ncep) pocketsphinx computes for int16 audio."""
        p = ctypes.POINTER
        lib = self._lib
        buf = np.ascontiguousarray(audio, dtype=np.int16)
        lib.fe_start_utt(self._fe)
        block = p(p(ctypes.c_float))()
        n = ctypes.c_int32(0)
        if lib.fe_process_utt(self._fe, buf.ctypes.data_as(p(ctypes.c_int16)), buf.size,
                              ctypes.byref(block), ctypes.byref(n)) < 0:
            raise RuntimeError('pocketsphinx front end failed')
        out = (np.ctypeslib.as_array(block[0], shape=(n.value, self.ncep)).copy()
               if n.value else np.zeros((0, self.ncep), np.float32))
        if block:
            lib.ckd_free_2d(ctypes.cast(block, ctypes.c_void_p))
        last = np.zeros(self.ncep, np.float32)
        m = ctypes.c_int32(0)
        lib.fe_end_utt(self._fe, last.ctypes.data_as(p(ctypes.c_float)), ctypes.byref(m))
        if m.value:
            out = np.vstack([out, last[None]])
        return out.astype(np.float64)

    def features(self, audio):
        """Return 1s_c_d_dd feature frames, 3 x ncep each: batch CMN, then deltas."""
        c = self.cepstra(audio)
        return deltas(c - c.mean(axis=0))

    def __del__(self):
        """Free the C front end."""
        fe = getattr(self, '_fe', None)
        if fe:
            self._lib.fe_free(fe)
            self._fe = None


def deltas(c):
    """Return [c, c(t+2) - c(t-2), (c(t+3) - c(t-1)) - (c(t+1) - c(t-3))] per frame.

    The utterance's first and last frames are repeated beyond its ends (feat.c's padding).
    """
    if len(c) == 0:
        return np.zeros((0, 3 * c.shape[1]))
    p = np.concatenate([np.repeat(c[:1], 3, 0), c, np.repeat(c[-1:], 3, 0)])
    t = np.arange(len(c)) + 3
    d = p[t + 2] - p[t - 2]
    dd = (p[t + 3] - p[t - 1]) - (p[t + 1] - p[t - 3])
    return np.concatenate([c, d, dd], axis=1)


# --- alignment and statistics ----------------------------------------------------------

def viterbi_chain(scores):
    """Best left-to-right path through N states over T frames (each state >= 1 frame).

    scores: (T, N) log likelihoods; returns the state of each frame, or None if T < N.
    """
    T, N = scores.shape
    if T < N:
        return None
    delta = np.full(N, -np.inf)
    delta[0] = scores[0, 0]
    back = np.zeros((T, N), dtype=np.int8)
    for t in range(1, T):
        move = np.concatenate([[-np.inf], delta[:-1]])
        back[t] = move > delta
        delta = np.maximum(delta, move) + scores[t]
    path = np.zeros(T, dtype=np.int64)
    j = N - 1
    if not np.isfinite(delta[j]):
        return None
    for t in range(T - 1, -1, -1):
        path[t] = j
        j -= int(back[t, j])
    return path if j == 0 or path[0] == 0 else None


class Enroller:
    """Collects enrollment utterances and estimates the wearer's transform."""

    def __init__(self, model=None, dither=20.0, silence=False, dictionary=None):
        """Set up the aligner, the front end and the model.

        dither: the same fixed-seed noise the recogniser adds before decoding (so the
        features match what it will see). silence: also use silence frames (default: only
        speech frames estimate the transform). dictionary: CMU dictionary file (default the
        shipped cmudict-en-us.dict).
        """
        from pocketsphinx import Decoder
        from amph_language.jsgf import read_dictionary
        hmm, full_dict = model_paths()
        self.model = model or AcousticModel(hmm)
        self.dither = float(dither)
        self.silence = bool(silence)
        dictionary = dictionary or full_dict
        self.prons = read_dictionary(dictionary)
        self.aligner = Decoder(hmm=self.model.hmm, dict=dictionary, lm=None, loglevel='FATAL')
        self.frontend = FrontEnd(self.aligner.config.dumps())
        shape = self.model.means.shape
        self.occ = np.zeros(shape[:3])
        self.first = np.zeros(shape)
        self.frames = 0
        self.utterances = []    # per add(): dict of text, aligned, frames, reason
        self.aligned = []       # (features, [(phone, state) per frame]) of each utterance

    def _dithered(self, audio):
        if self.dither <= 0:
            return np.asarray(audio, dtype=np.int16)
        noise = np.random.default_rng(12345).normal(0.0, self.dither, audio.size)
        return np.clip(audio + np.round(noise), -32768, 32767).astype(np.int16)

    def word_segments(self, audio, text):
        """Force-align `text`: [(word, start frame, end frame)] incl. fillers, or None."""
        words = words_of(text)
        missing = [w for w in words if w not in self.prons]
        if missing:
            raise EnrollmentError(f'not in the pronunciation dictionary: {" ".join(missing)}')
        if force_align(self.aligner, audio, ' '.join(words)) is None:
            return None
        return [(s.word, s.start_frame, s.end_frame) for s in self.aligner.seg()]

    def phones_of(self, word):
        """Return the CI phones of a segment's word ('w(2)' = 2nd variant; fillers: SIL)."""
        if word in ('<sil>', '<s>', '</s>'):
            return ['SIL']
        if word.startswith(('<', '[', '+')):
            return None     # noise fillers: not adapted
        m = re.match(r'^(.*)\((\d+)\)$', word)
        base, k = (m.group(1), int(m.group(2)) - 1) if m else (word, 0)
        variants = self.prons.get(base, [])
        if k >= len(variants):
            return None
        return [ph for ph in variants[k].split() if ph in self.model.codebook]

    def align_states(self, feats, segments, means=None):
        """Return [(frame, phone, state)] of the speech (and silence if asked) frames."""
        out = []
        for word, s, e in segments:
            phones = self.phones_of(word)
            if not phones or (phones == ['SIL'] and not self.silence):
                continue
            e = min(e, len(feats) - 1)
            if e < s:
                continue
            x = feats[s:e + 1]
            states = [(p, j) for p in phones for j in range(3)]
            glls = {p: self.model.gauss_ll(x, p, means) for p in set(phones)}
            scores = np.stack([self.model.state_ll(glls[p], p, j) for p, j in states], axis=1)
            path = viterbi_chain(scores)
            if path is None:
                continue
            out.extend((s + t, *states[q]) for t, q in enumerate(path))
        return out

    def add(self, audio, text):
        """Align one enrollment utterance (int16 mono 16 kHz) and add its statistics.

        Returns the number of frames added (0 when the words do not align to the audio).
        """
        audio = self._dithered(np.asarray(audio, dtype=np.int16))
        info = {'text': text, 'aligned': False, 'frames': 0}
        self.utterances.append(info)
        segments = self.word_segments(audio, text)
        if not segments:
            info['reason'] = 'the words do not align to the audio'
            return 0
        feats = self.frontend.features(audio)
        frames = self.align_states(feats, segments)
        if not frames:
            info['reason'] = 'no state alignment'
            return 0
        self.add_frames(feats, frames)
        info.update(aligned=True, frames=len(frames))
        return len(frames)

    def add_frames(self, feats, frames):
        """Add aligned frames: features (T, 39) and [(frame, CI phone, state)]."""
        self.aligned.append((feats, frames))
        self._accumulate(feats, frames, self.occ, self.first)
        self.frames += len(frames)

    def _accumulate(self, feats, frames, occ, first, means=None):
        """Add Gaussian occupancies and first-order sums (posteriors under `means`)."""
        m = self.model
        by_state = {}
        for t, p, j in frames:
            by_state.setdefault((p, j), []).append(t)
        for (p, j), ts in by_state.items():
            x = feats[ts]
            gll = m.gauss_ll(x, p, means) + m.logw[p, j][None]
            post = np.exp(gll - _logsumexp(gll, axis=2)[:, :, None])   # (T, stream, dens)
            c = m.codebook[p]
            xs = x.reshape(len(ts), m.n_feat, m.dim)
            occ[c] += post.sum(axis=0)
            first[c] += np.einsum('tfk,tfd->fkd', post, xs)

    def adapted_means(self, transform):
        """Return the model's means (codebook, stream, density, dim) under `transform`."""
        m = self.model
        return np.stack([transform.apply(m.means[:, f], f) for f in range(m.n_feat)], axis=1)

    def estimate(self, tau=TAU, min_frames=MIN_FRAMES, iterations=ITERATIONS):
        """Return the transform of the frames added so far (see the module docstring).

        iterations: EM passes; each after the first recomputes the Gaussian posteriors
        with the means the previous pass adapted (the first pass alone underestimates a
        shift, the codebooks' 128 Gaussians overlap).
        """
        if self.frames == 0:
            raise EnrollmentError('no enrollment speech aligned: nothing to estimate from')
        t = self._solve(self.occ, self.first, tau, min_frames)
        for _ in range(max(1, int(iterations)) - 1):
            means = self.adapted_means(t)
            occ, first = np.zeros_like(self.occ), np.zeros_like(self.first)
            for feats, frames in self.aligned:
                self._accumulate(feats, frames, occ, first, means)
            t = self._solve(occ, first, tau, min_frames)
        return t

    def _solve(self, occ_all, first_all, tau, min_frames):
        """Solve the global mean MLLR (or bias) from occupancies and first moments."""
        m = self.model
        A, b = [], []
        bias_only = self.frames < min_frames
        for f in range(m.n_feat):
            occ = occ_all[:, f].reshape(-1)                         # (G,)
            mu = m.means[:, f].reshape(-1, m.dim)                   # (G, d)
            var = m.variances[:, f].reshape(-1, m.dim)
            first = first_all[:, f].reshape(-1, m.dim)              # sum gamma x
            xi = np.concatenate([np.ones((len(mu), 1)), mu], axis=1)  # (G, d + 1)
            Af, bf = np.eye(m.dim), np.zeros(m.dim)
            for i in range(m.dim):
                w = occ / var[:, i]
                if bias_only:
                    bf[i] = np.sum((first[:, i] - occ * mu[:, i]) / var[:, i]) / w.sum()
                    continue
                G = (xi * w[:, None]).T @ xi
                k = xi.T @ (first[:, i] / var[:, i])
                w0 = np.zeros(m.dim + 1)
                w0[i + 1] = 1.0
                reg = tau * np.diag(np.diag(G))
                row = np.linalg.solve(G + reg, k + reg @ w0)
                bf[i], Af[i] = row[0], row[1:]
            A.append(Af)
            b.append(bf)
        t = Transform(A, b)
        t.mode = 'bias' if bias_only else 'full'
        return t

    def loglik(self, transform=None):
        """Return the mean per-frame log likelihood of the aligned frames (own model)."""
        m = self.model
        means = None if transform is None else self.adapted_means(transform)
        total, n = 0.0, 0
        for feats, frames in self.aligned:
            for t, p, j in frames:
                gll = m.gauss_ll(feats[t:t + 1], p, means)
                total += float(m.state_ll(gll, p, j)[0])
                n += 1
        return total / max(n, 1)


def alignment_scores(pairs, mllr=None, dither=20.0):
    """Return pocketsphinx's forced-alignment log score of each (audio, text); None: no fit.

    Decoded by pocketsphinx itself (every senone scored, the transform file `mllr` loaded
    when given): the sum over the word segments of the log acoustic score. This checks that
    a transform file works in the decoder: on the enrollment audio the scores should rise.
    """
    from pocketsphinx import Decoder
    hmm, full_dict = model_paths()
    opts = {'mllr': os.path.abspath(mllr)} if mllr else {}
    d = Decoder(hmm=hmm, dict=full_dict, lm=None, loglevel='FATAL', compallsen=True, **opts)
    out = []
    for audio, text in pairs:
        audio = np.asarray(audio, dtype=np.int16)
        if dither > 0:
            noise = np.random.default_rng(12345).normal(0.0, dither, audio.size)
            audio = np.clip(audio + np.round(noise), -32768, 32767).astype(np.int16)
        words = words_of(text)
        try:
            d.set_align_text(' '.join(words))
        except RuntimeError:
            out.append(None)
            continue
        d.start_utt()
        d.process_raw(audio.tobytes(), no_search=False, full_utt=True)
        d.end_utt()
        hyp = d.hyp()
        if hyp is None or hyp.hypstr.split() != words:
            out.append(None)
            continue
        out.append(sum(math.log(max(s.ascore, 1e-300)) for s in d.seg()))
    return out
