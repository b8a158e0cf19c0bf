"""Speech recognition with pocketsphinx, constrained by the parser's own grammar (no rclpy).

    rec = SpeechRecognizer(keyword='hand')
    audio = load_wav('command.wav')            # -> int16 mono 16 kHz, converted if needed
    rec.recognize(audio).text                  # 'perform a pinch grasp'

The decoder uses pocketsphinx's shipped en-us acoustic model, a JSGF grammar generated from
data/grammar.cfg + data/lexicon.txt and pronunciations copied from the shipped
cmudict-en-us.dict. A command must follow the keyword ("hand, perform a pinch grasp"): the
grammar starts with the keyword, so utterances whose best path does not begin with it are
ignored (pocketsphinx's own keyword spotter found a short keyword such as "hand" in only
about half of the synthesised utterances, so the grammar does the spotting). A keyword said
alone arms the recogniser for the next utterance. Partial hypotheses (the search ended
outside a final state) are rejected by parsing them and by the voice grammar's one-word
rule, and so are paths that end in a verb the voice grammar allows no bare use of. A
keyword path shorter than MIN_KEYWORD_S counts as no keyword (the search squeezes a keyword
it forces onto other speech into a few frames), and the keyword of a path is confirmed by
pocketsphinx's own keyphrase search (KWS_THRESHOLD) on the audio up to just after it: the
grammar search forces the keyword onto the start of any speech, ordinary sentences too
(the spotter alone, on whole utterances, missed "hand" too often: the grammar still finds
it). A partial path after the keyword is decoded again with stronger dither, with more
Gaussians per frame, then with pocketsphinx's default language weight and insertion
penalty (RETRY); an utterance without any path is decoded again with the first of them
(RETRY_EMPTY). The voice grammar names a grasp type's noun (grasp, grip) and a number's
(finger) (VOICE_HEADS). This was chosen on espeak-ng voices disjoint from the benchmark's
held-out ones (bench/bench_language.py --set tuning).
A command whose deciding word (grasp type, open/close, stop, power down: DECIDING) has a
rival in the decode's word lattice (another command word at the same time, of posterior
>= MAX_RIVAL) is not acted on: it is decoded again like a partial path, and turned away
("low confidence") if the rival stays. A command about to be acted on is verified
(VERIFY_THRESHOLD): its words' forced-alignment score over the utterance, per frame, against
an unconstrained phone loop's (pocketsphinx's allphone search) on the same audio; ordinary
speech that the grammar search forced onto a command, a spoken "hand" in it too, fits its
words worse than it fits a phone loop; the audio after the keyword is then verified alone
the same way (TAIL_VERIFY). An open-vocabulary rival (the shipped general English LM on that
audio, lm_rival) is an option, off. Last, the speech around and inside the command's words
is checked (speech_frames, a level gate relative to the utterance): speech before the
keyword, more in the keyword's segment than a spoken keyword holds, speech after the last
word, or a word holding far more speech per phone than spoken ones mean the grammar search
forced the words of an everyday sentence onto a command (MAX_LEAD_SPEECH_S,
MAX_KEYWORD_SPEECH_S, MAX_TRAIL_SPEECH_S, MAX_WORD_SPEECH_S). Streams are cut into
utterances by Endpointer, whose speech gate adapts to the background noise level. No
network, no downloads.
"""

from dataclasses import dataclass
import math
import os
import re
import tempfile
import time

import numpy as np

from amph_language.grammar import load_grammar
from amph_language.jsgf import (grasp_corrections as narrow_corrections, make_dictionary,
                                make_jsgf, read_dictionary)

RATE = 16000

#: Further decodes of a partial path (chosen on the tuning voices, bench_language.py):
#: stronger dither, more Gaussians per frame, then pocketsphinx's default lw/wip.
RETRY = ({'dither': 60.0}, {'topn': 8}, {'lw': 6.5, 'wip': 0.65})

#: An utterance in which the search found no path at all is decoded again with the first
#: RETRY_EMPTY decoders of RETRY (SpeechRecognizer retry_empty; 0 = never), chosen on the
#: tuning voices with utterance verification and VOICE_HEADS on (bench_language.py --set
#: tuning): the first (dither 60) gave 6 more right commands of 370 (17 path-less -> 10),
#: no wrong, out-of-grammar or new other-speech action; two or all three gave 6 / 8 more,
#: decoded everyday speech at 8.0x / 6.8x real time against 10.8x (thread CPU), and all
#: three acted on one more everyday sentence (see the package README).
RETRY_EMPTY = 1

#: The keyword spotter must find the keyword within the first WIDE_KWS_S seconds of a
#: path-less utterance for the wide-beam retry (SpeechRecognizer wide_retry, off) to run.
WIDE_KWS_S = 1.0

#: A keyword shorter than this (seconds) was forced onto other speech (tuning voices: 0.2
#: until the other-speech sets; 0.28 kept every command and turned away 11 of the 16
#: enrollment-script sentences acted on with 0.2; a spoken "hand" lasted >= 0.32 s).
MIN_KEYWORD_S = 0.28

#: Head words the voice grammar allows where the parser's grammar allows any noun (see
#: make_jsgf's heads): a grasp type names a grasp or grip, a number a finger count, and
#: "one" only follows a determiner ("that one"). The default (SpeechRecognizer heads) since
#: utterance verification guards: before it, one new wrong action (bench_language.py --set
#: tuning); with it, 3 more right commands and 4 fewer everyday sentences acted on.
VOICE_HEADS = {
    'NP -> DT JJ NN': {2: ('grasp', 'grip')}, 'NP -> JJ NN': {1: ('grasp', 'grip')},
    'NP -> DT ADJP NN': {2: ('grasp', 'grip')}, 'NP -> ADJP NN': {1: ('grasp', 'grip')},
    'ADJP -> CD NN': {1: ('finger',)}, 'NP -> DT NN': {1: ('hand', 'fingers', 'one')},
    'NP -> NN': {0: ('hand', 'fingers')},
}

#: What may come before a verb phrase or a bare noun phrase by voice (SpeechRecognizer
#: corrections): the parser's INTJ is "no", "please" or "not" + any noun phrase, and the
#: grammar search forced everyday speech onto the odd ones ("Hand, I think it is going to
#: rain today" heard as "hand not finger the cylindrical grip" and "hand please the
#: cylindrical grip"). Every such sentence of the corpus begins with one of these.
VOICE_CORRECTIONS = {'S -> INTJ VP': ('no', 'please', 'not that one'),
                     'S -> INTJ NP': ('no', 'not that one')}

#: The words that decide the command, and what each decides: a word deciding another value
#: in the same place of the lattice is a rival command ("open" and "release" both open the
#: hand, "three finger" is a tripod: no rivals). test_speech checks these against the NLU.
DECIDING = {
    'open': 'open', 'release': 'open', 'close': 'close', 'stop': 'stop',
    'power': 'power_down', 'down': 'power_down', 'spherical': 'spherical',
    'cylindrical': 'cylindrical', 'hook': 'hook', 'lateral': 'lateral', 'pinch': 'pinch',
    'tripod': 'tripod', 'three': 'tripod', 'two': 'pinch',
}

#: A command whose deciding word has a lattice rival of this posterior or more is not acted
#: on (SpeechRecognizer max_rival; chosen on the tuning voices, bench_language.py).
MAX_RIVAL = 0.15

#: Keyword confirmation (SpeechRecognizer kws_threshold): audio after the keyword's end that
#: the keyword spotter also hears (seconds), the default threshold (None = no check) and the
#: thresholds bench_language.py --kws-sweep measures on (see the package README).
KWS_MARGIN_S = 0.2
KWS_THRESHOLD = 1e-35
KWS_THRESHOLDS = (1e-40, 1e-35, 1e-30, 1e-25, 1e-20)

#: Utterance verification (SpeechRecognizer verify_threshold): a command is acted on only
#: when its words' forced alignment scores at least this much per 10 ms frame above the
#: phone loop's decode of the same audio (see verification_score; None = no check), chosen
#: on the tuning voices among VERIFY_THRESHOLDS (bench_language.py --set tuning
#: --verify-sweep). VERIFY_DS: the phone loop scores every VERIFY_DS-th frame's senones
#: (pocketsphinx ds): a coarser loop, 3x cheaper, separated commands from other speech as
#: well as the full one there (see the package README). The default, for the hand must not act
#: unasked: held out it turned away 14 of the 21 everyday sentences acted on (of 200), all 6
#: enrollment-script ones and 1 of 2 wrong in-grammar actions, for 3 right commands lost
#: (untrained 89.1 -> 87.8 %) and about 9 % more decoding CPU (12.7x -> 11.6x real time at
#: load 1.7, interleaved).
VERIFY_THRESHOLD = 1.5
VERIFY_DS = 3
VERIFY_THRESHOLDS = (-2.0, 0.0, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0)

#: Open-vocabulary rival (SpeechRecognizer lm_rival, tail_verify; both off by default): the
#: audio after the keyword of a command about to be acted on is decoded with pocketsphinx's
#: shipped general English trigram LM (en-us.lm.bin, cmudict-en-us.dict) with these narrow
#: beams and no second pass (LM_OPTIONS), and the command's words force-aligned to the same
#: audio; lm_rival is the minimum (alignment - LM path) log score per 10 ms frame,
#: tail_verify the minimum (alignment - phone loop) per frame on that audio only (the
#: keyword, which always fits, left out). Measured on the tuning voices: see the package
#: README ("Open-vocabulary rival").
#: TAIL_VERIFY: the default tail_verify (None = off), chosen on the tuning voices (lowest
#: right command 3.90; everyday sentences acted on 5 -> 2 of 200, 0 of 342 right commands
#: lost, thread CPU 12.3x against 13.2x real time); held out it cost 6 right commands of 370
#: for 1 wrong action and 3 of 6 everyday actions removed (bench_language.py --rival-sweep).
TAIL_VERIFY = 3.0
LM_OPTIONS = {'fwdflat': False, 'bestpath': False, 'beam': 1e-35, 'wbeam': 1e-25,
              'pbeam': 1e-35, 'topn': 2}

#: Speech around a command's words (SpeechRecognizer max_lead_speech_s, max_keyword_speech_s,
#: max_trail_speech_s, max_word_speech_s):
#: a 10 ms frame of the utterance is speech when its RMS level is at least EDGE_FACTOR times
#: the utterance's background (its EDGE_QUANTILE-th percentile frame level) and at least
#: EDGE_PEAK times its loud level (the 95th percentile), see speech_frames. The grammar
#: search absorbs the words of an everyday sentence around the ones it forces onto a command
#: into the silence before the keyword ("Give me a" of "Give me a hand with ...") or after
#: the command's last word; lead_speech_s / trail_speech_s count those speech frames.
#: keyword_speech_s counts those in the keyword's own segment ("My hand hurts after carrying"
#: under one "hand"), word_speech_s the speech per phone of the most drawn-out command word
#: ("the" over "it is going"). The defaults (MAX_*), chosen on the tuning voices (bench_language
#: .py --set tuning --edge-sweep, on a run with them off): right commands reached at most 0.12
#: s before the keyword, 0.53 s in it, 0.34 s after the last word and 0.125 s per phone (but
#: "no", "please"); the two everyday sentences acted on there had 0.87 s in the keyword and
#: 0.235 s per phone. Everyday sentences acted on 2 -> 0 of 200, no right command lost (see
#: the package README). EDGE_THRESHOLDS: what --edge-sweep prints the trade of.
EDGE_FACTOR = 2.0
EDGE_QUANTILE = 10.0
EDGE_PEAK = 0.1
MAX_LEAD_SPEECH_S = 0.2
MAX_KEYWORD_SPEECH_S = 0.65
MAX_TRAIL_SPEECH_S = 0.5
MAX_WORD_SPEECH_S = 0.18
EDGE_THRESHOLDS = {'lead_speech_s': (0.1, 0.15, 0.2, 0.3, 0.4),
                   'keyword_speech_s': (0.55, 0.6, 0.65, 0.7, 0.8),
                   'trail_speech_s': (0.3, 0.4, 0.5, 0.6),
                   'word_speech_s': (0.14, 0.16, 0.18, 0.2, 0.22)}

#: File (in data/) of pronunciation variants the shipped en-us dictionary lacks.
PRONUNCIATIONS = 'pronunciations.txt'

#: An utterance of the keyword alone arms the recogniser for this long (seconds of audio).
ARM_SECONDS = 5.0


class AudioError(ValueError):
    """Audio that cannot be used; str() is a one-line reason."""


def model_paths():
    """Return (acoustic model dir, dictionary file) of pocketsphinx's shipped en-us model."""
    import pocketsphinx
    base = pocketsphinx.get_model_path()
    return os.path.join(base, 'en-us', 'en-us'), os.path.join(base, 'en-us',
                                                              'cmudict-en-us.dict')


def model_streams(hmm=None):
    """Return the feature stream lengths of the acoustic model (feat.params -svspec)."""
    hmm = hmm or model_paths()[0]
    spec = None
    with open(os.path.join(hmm, 'feat.params')) as f:
        for line in f:
            parts = line.split()
            if len(parts) == 2 and parts[0] == '-svspec':
                spec = parts[1]
    if spec is None:
        return [39]
    out = []
    for stream in spec.split('/'):
        n = 0
        for part in stream.split(','):
            a, _, b = part.partition('-')
            n += int(b or a) - int(a) + 1
        out.append(n)
    return out


def to_mono_16k(samples, rate):
    """Return int16 mono 16 kHz audio from an array (frames[, channels]) at `rate` Hz.

    Float input is taken as -1..1. Stereo is averaged; other rates are resampled (polyphase).
    """
    from scipy.signal import resample_poly
    a = np.asarray(samples)
    if a.ndim == 2:
        a = a.astype(np.float64).mean(axis=1)
    elif a.ndim != 1:
        raise AudioError(f'audio must be 1-D or (frames, channels), got shape {a.shape}')
    if a.size == 0:
        raise AudioError('no audio samples')
    if not np.issubdtype(a.dtype, np.integer):
        a = np.asarray(a, dtype=np.float64)
        if not np.all(np.isfinite(a)):
            raise AudioError('audio holds NaN or infinite samples')
        if np.max(np.abs(a)) <= 1.0:
            a = a * 32767.0
    rate = int(rate)
    if rate < 4000 or rate > 192000:
        raise AudioError(f'unusable sample rate {rate} Hz (need 4000..192000)')
    if rate != RATE:
        g = np.gcd(rate, RATE)
        a = resample_poly(np.asarray(a, dtype=np.float64), RATE // g, rate // g)
    return np.clip(np.round(a), -32768, 32767).astype(np.int16)


def load_wav(path):
    """Read an audio file (WAV, FLAC, ...) as int16 mono 16 kHz; AudioError on bad files."""
    import soundfile
    if not os.path.isfile(path):   # libsndfile says only "System error." for a missing file
        raise AudioError(f'cannot read audio file {path}: no such file')
    try:
        data, rate = soundfile.read(path, dtype='float64', always_2d=True)
    except (RuntimeError, OSError, soundfile.LibsndfileError) as exc:
        raise AudioError(f'cannot read audio file {path}: {exc}') from exc
    if data.shape[0] == 0:
        raise AudioError(f'{path}: no audio samples')
    return to_mono_16k(data if data.shape[1] > 1 else data[:, 0], rate)


def add_noise(audio, snr_db, rng=None, kind='white'):
    """Return int16 `audio` with white or pink noise added at `snr_db` (signal = its speech)."""
    rng = rng if rng is not None else np.random.default_rng(0)
    x = audio.astype(np.float64)
    active = np.abs(x) > 0.05 * np.max(np.abs(x)) if x.size else x
    power = np.mean(x[active] ** 2) if np.any(active) else 1.0
    noise = rng.standard_normal(x.size)
    if kind == 'pink':
        spectrum = np.fft.rfft(noise)
        f = np.arange(spectrum.size)
        f[0] = 1
        noise = np.fft.irfft(spectrum / np.sqrt(f), n=x.size)
    noise *= np.sqrt(power / 10.0 ** (snr_db / 10.0) / np.mean(noise ** 2))
    return np.clip(np.round(x + noise), -32768, 32767).astype(np.int16)


def restrict_first(jsgf, rules):
    """Return `jsgf` (make_jsgf's text) with the first symbol of some rules spelt out.

    rules: {'LHS -> A B': phrases}: in the rule of LHS, the alternative "<A> <B>" becomes
    "(phrase | ...) <B>", each phrase a sequence of words (VOICE_CORRECTIONS). ValueError
    when the grammar has no such alternative or a phrase holds no words.
    """
    lines = jsgf.splitlines()
    for rule, phrases in rules.items():
        lhs, rhs = (part.split() for part in rule.split('->'))
        alt = '(' + ' '.join(f'<{_jsgf_name(s)}>' for s in rhs) + ')'
        if len(lhs) != 1 or not phrases or not all(p.split() for p in phrases):
            raise ValueError(f'cannot restrict {rule!r} to {phrases!r}')
        head = f'<{_jsgf_name(lhs[0])}> = '
        at = [i for i, line in enumerate(lines) if line.startswith(head)
              and (f' {alt} ' in line or f' {alt};' in line or f'= {alt}' in line)]
        if not at:
            raise ValueError(f'no alternative {rule!r} in the grammar')
        words = ' | '.join(' '.join(p.split()) for p in phrases)
        rest = ' '.join(f'<{_jsgf_name(s)}>' for s in rhs[1:])
        spelt = f'({words})' + (f' {rest}' if rest else '')
        lines[at[0]] = lines[at[0]].replace(alt, f'({spelt})', 1)
    return '\n'.join(lines) + '\n'


def _jsgf_name(symbol):
    return re.sub(r'[^A-Za-z0-9_]', '_', symbol)


def force_align(d, audio, text, cmn=None):
    """Force-align `text` (words) to int16 `audio` with the aligning Decoder `d`.

    cmn: a cepstral mean to start from. Returns the hypothesis, or None when the words do
    not fit (unknown to the aligner, or the alignment ends elsewhere); d.seg() then holds
    the word segments.
    """
    if cmn:
        d.set_cmn(cmn)
    try:
        d.set_align_text(text)
    except RuntimeError:
        return None
    d.start_utt()
    d.process_raw(audio.tobytes(), no_search=False, full_utt=True)
    d.end_utt()
    hyp = d.hyp()
    return hyp if hyp is not None and hyp.hypstr.split() == text.split() else None


def speech_frames(audio, factor=EDGE_FACTOR, quantile=EDGE_QUANTILE, peak=EDGE_PEAK):
    """Return a bool per 10 ms frame (160 samples) of int16 `audio`: is it speech-loud.

    A frame is speech when its RMS level is at least `factor` times the background (the
    `quantile`-th percentile of the utterance's frame levels) and at least `peak` times the
    utterance's loud level (its 95th percentile): relative to the utterance itself, so the
    microphone's gain does not matter, and in steady noise the background rises with it.
    """
    x = np.asarray(audio, dtype=np.float64)
    n = x.size // (RATE // 100)
    if n == 0:
        return np.zeros(0, dtype=bool)
    levels = np.sqrt(np.mean(x[:n * (RATE // 100)].reshape(n, -1) ** 2, axis=1))
    floor = float(np.percentile(levels, quantile))
    loud = float(np.percentile(levels, 95.0))
    return levels >= max(factor * floor, peak * loud, 1.0)


def edge_speech(segments, frames):
    """Return seconds of speech before the path's first word, in it and after its last word.

    segments: the path's (word, start frame, end frame) at 100 frames a second, fillers
    ("<sil>", "[NOISE]") included; frames: speech_frames of the same audio. The first word
    is the keyword when the path has one. (None, None, None) when the path has no word.
    """
    words = [(s, e) for w, s, e in segments if not w.startswith(('<', '['))]
    if not words:
        return None, None, None
    (first, first_end), last = words[0], words[-1][1]
    frames = np.asarray(frames, dtype=bool)
    return (float(np.sum(frames[:max(0, first)])) / 100.0,
            float(np.sum(frames[max(0, first):first_end + 1])) / 100.0,
            float(np.sum(frames[last + 1:])) / 100.0)


def word_speech(segments, frames, phones, skip=1, exclude=()):
    """Return (seconds of speech per phone, word) of the path's most drawn-out word.

    segments, frames: as edge_speech; phones: {dictionary word as in the segments, e.g.
    'the(2)': number of phones}; the first `skip` words (the keyword) and the words of
    `exclude` (interjections, drawn out before a comma: "no, a tripod grasp") are not
    counted. (None, '') when no word is left.
    """
    frames = np.asarray(frames, dtype=bool)
    words = [(w, s, e) for w, s, e in segments if not w.startswith(('<', '['))][skip:]
    best = (None, '')
    for w, s, e in words:
        if _base_word(w) in exclude or not phones.get(w):
            continue
        per = float(np.sum(frames[max(0, s):e + 1])) / 100.0 / phones[w]
        if best[0] is None or per > best[0]:
            best = (per, _base_word(w))
    return best


def phone_counts(dictionary):
    """Return {dictionary word, e.g. 'the(2)': number of phones} of a dictionary's text."""
    counts = {}
    for line in dictionary.splitlines():
        parts = line.split()
        if len(parts) > 1:
            counts[parts[0]] = len(parts) - 1
    return counts


@dataclass
class SpeechResult:
    """What the recogniser heard in one utterance."""

    text: str = ''                # the command (keyword removed); '' when nothing accepted
    heard: str = ''               # the raw grammar hypothesis
    keyword: bool = False         # the keyword was spotted at the start
    accepted: bool = False        # text is a command to pass on
    reason: str = ''              # why not accepted
    audio_s: float = 0.0
    decode_s: float = 0.0
    rival: float = 0.0            # the largest lattice posterior of a rival deciding word
    rival_value: str = ''         # what that rival decides ('' when none)
    verify: float = None          # the verification score (None: not computed)
    lm_heard: str = None          # the open-vocabulary LM's words after the keyword (lm_rival)
    lm_rival: float = None        # (command alignment - LM path) per frame (None: not computed)
    tail_verify: float = None     # (command alignment - phone loop) per frame after the keyword
    lead_speech_s: float = None   # speech before the path's first word (s; edge_speech)
    keyword_speech_s: float = None  # speech in the path's first word, the keyword (s)
    word_speech_s: float = None   # speech per phone of the most drawn-out command word (s)
    trail_speech_s: float = None  # speech after the path's last word (s)

    def to_dict(self):
        """Return the fields as a dict."""
        return dict(self.__dict__)


def read_htk_lattice(text):
    """Parse pocketsphinx's HTK SLF lattice text: ({node: (start s, word)}, [(from, to, p)]).

    p is the link's posterior probability (pocketsphinx's forward-backward over the lattice
    at its acoustic scale `ascale`); a link carries the word of its `from` node, from that
    node's time to the `to` node's time.
    """
    nodes, links = {}, []
    for line in text.splitlines():
        if line.startswith(('I=', 'J=')):
            f = dict(kv.split('=', 1) for kv in line.split() if '=' in kv)
            if line.startswith('I='):
                nodes[int(f['I'])] = (float(f['t']), f.get('W', '!NULL'))
            else:
                links.append((int(f['S']), int(f['E']), float(f.get('p', 0.0))))
    return nodes, links


def _base_word(word):
    return re.sub(r'\(\d+\)$', '', word)


def rivals(lattice, segments, deciding=None, skip=0):
    """Return, per deciding word of the path, (word, its value's posterior, rival, rival's).

    lattice: read_htk_lattice's (nodes, links); segments: the path's (word, start frame,
    end frame) at 100 frames a second; the first `skip` words (the keyword) are not
    commands. At the middle of each deciding word's segment, the posteriors of the lattice
    links covering that time are summed per decided value (deciding: word -> value, default
    DECIDING); the rival is the other value with the largest sum.
    """
    deciding = DECIDING if deciding is None else deciding
    nodes, links = lattice
    words = [(w, s, e) for w, s, e in segments if not w.startswith(('<', '['))][skip:]
    out = []
    for w, s, e in words:
        value = deciding.get(_base_word(w))
        if value is None:
            continue
        mid = (s + e + 1) / 200.0
        mass = {}
        for a, b, p in links:
            t0, word = nodes[a]
            t1 = nodes[b][0]
            other = deciding.get(_base_word(word))
            if other is not None and t0 <= mid < t1:
                mass[other] = mass.get(other, 0.0) + p
        rival = max(((p, v) for v, p in mass.items() if v != value), default=(0.0, ''))
        out.append((_base_word(w), mass.get(value, 0.0), rival[1], rival[0]))
    return out


def _finite_or_none(value, name):
    """Return float(value), None for None; ValueError for a non-finite number."""
    if value is None:
        return None
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{name} must be a finite number or None, not {value}')
    return value


class SpeechRecognizer:
    """Grammar-constrained pocketsphinx decoder; a command must follow the keyword."""

    def __init__(self, keyword='hand', grammar=None, dither=20.0, wip=0.01, lw=10.0,
                 garbage=None, bare=('stop',), retry=RETRY, check_alignment=True,
                 retry_empty=RETRY_EMPTY, accept=None, pronunciations=None,
                 min_keyword_s=MIN_KEYWORD_S, heads=VOICE_HEADS, max_rival=MAX_RIVAL,
                 rival_retry=True, rival_align=False,
                 mllr=None, mllr_check=True, kws_threshold=KWS_THRESHOLD,
                 kws_margin_s=KWS_MARGIN_S, verify_threshold=VERIFY_THRESHOLD,
                 verify_ds=VERIFY_DS, corrections=None, grasp_corrections=False,
                 lm_rival=None, tail_verify=TAIL_VERIFY,
                 lm_options=None, max_lead_speech_s=MAX_LEAD_SPEECH_S,
                 max_trail_speech_s=MAX_TRAIL_SPEECH_S,
                 max_keyword_speech_s=MAX_KEYWORD_SPEECH_S,
                 max_word_speech_s=MAX_WORD_SPEECH_S, wide_retry=None,
                 wide_from_keyword=False, wide_kws_s=WIDE_KWS_S, **options):
        """Build the decoder; `keyword=''` listens without a keyword.

        dither: standard deviation (in 16-bit steps) of the fixed-seed noise added before
        decoding: digital silence (synthesised or zero-padded audio) upsets the recogniser's
        features, real microphones have such a floor anyway. retry: further decodes of an
        utterance whose best path began with the keyword but gave no command (a partial
        path), each a dict of 'dither' and/or pocketsphinx options (() = decode once; see
        recognize). wip, lw: pocketsphinx word
        insertion penalty and language weight (tuned on synthesised commands, see
        bench/bench_language.py). garbage: optional list of out-of-grammar filler words that
        compete with the commands, so that other speech is rejected (None = none).
        bare: the only words accepted as one-word commands by voice (default: "stop"; None
        = all verbs; see make_jsgf): other speech was often forced onto "open" or "release".
        check_alignment: a command is only accepted when its words can be force-aligned to
        the audio (see aligns); False skips the check.
        retry_empty: also retry when the search found no path at all (with the keyword
        required, other speech then still needs the keyword's path to be accepted); True =
        with every decoder of `retry`, a number n = with the first n of them only, 0 or
        False = never (the default before utterance verification). RETRY_EMPTY (1) was
        chosen on the tuning voices with verification on.
        accept: optional callable(text) -> bool, e.g. whether the NLU grounds the text to a
        command; text it refuses is not accepted and the utterance is retried like a
        partial path (None = every parsed hypothesis is accepted).
        min_keyword_s: the keyword's word segment(s) must last at least this long (seconds),
        else the path counts as one without the keyword: a keyword the search forced onto
        other speech was often squeezed into its minimum length (0.11-0.14 s where a
        spoken "hand" took 0.3-0.45 s; bench_language.py --set tuning). 0 = no check.
        MIN_KEYWORD_S 0.28 (was 0.2) was chosen on the tuning voices with the ordinary
        sentences of bench_language.py --kws-sweep (OTHER_SPEECH, the enrollment script).
        heads: restrict the voice grammar's nouns (default VOICE_HEADS, see make_jsgf;
        None = every noun the parser's grammar allows, the default before utterance
        verification).
        max_rival: a command whose deciding word (DECIDING: grasp type, open/close, stop,
        power down) has a rival in the lattice (a word deciding something else at the same
        time, see rivals) of posterior >= max_rival is not acted on (reason "low
        confidence"); None = no such check (SpeechResult.rival is filled either way).
        MAX_RIVAL (0.15) was chosen on the tuning voices: 3 of 4 wrong commands removed,
        5 right ones lost (bench_language.py --set tuning).
        rival_retry: such a command is decoded again with `retry` like a partial path
        (False: rejected at once).
        rival_align: before turning such a command away, force-align its words and the
        words with the rival in place of the deciding word (a word of the rival's value and
        of the same part of speech), scoring every senone of every frame so that the two
        scores compare; the command is acted on when its own words score higher. Measured
        on the tuning voices and not adopted: it let all 4 wrong commands through.
        mllr: path of the wearer's speaker transform (sphinx MLLR text format, written by
        `ros2 run amph_language enroll`, see enrollment.py); every decoder loads it. A
        missing or malformed file raises enrollment.TransformError (one-line reason) before
        any decoder is built. None or '' = the model as shipped.
        mllr_check: the alignment check's decoders (check_alignment, rival_align) load the
        transform too (False: they score with the shipped model).
        kws_threshold: confirm the keyword the grammar search found with pocketsphinx's own
        keyphrase search (the keyword's phones scored against a phone loop, firing above
        this threshold) on the audio from the start to kws_margin_s after the keyword's
        segment; a command (or a keyword said alone) is acted on only when it fires there
        (reason "keyword not confirmed" otherwise). The grammar search forces the keyword
        onto the start of any speech. None = no such check. KWS_THRESHOLD (1e-35) was
        chosen on the tuning voices among KWS_THRESHOLDS (bench_language.py --set tuning
        --kws-sweep): no right command lost there, 1e-30 lost 17; see the package README.
        verify_threshold: the last check of a command about to be acted on (utterance
        verification): the forced alignment of the path's words to the whole utterance (the
        alignment check's decode) is scored against pocketsphinx's phone loop (allphone
        search, context-independent phones, uniform phone probabilities, every verify_ds-th
        frame's senones scored) on the same audio; the difference of their log path scores
        per 10 ms frame (pocketsphinx's log units, see verification_score) must be at least
        verify_threshold, else nothing is acted on (reason "not verified"; no retry).
        Ordinary speech the grammar search forced onto a command scores low, with a spoken
        "hand" in it too. None = no such check. VERIFY_THRESHOLD was chosen on the tuning
        voices (bench_language.py --set tuning --verify-sweep); see the package README.
        corrections: what the voice grammar allows before a verb phrase or a bare noun
        phrase, e.g. VOICE_CORRECTIONS ({'S -> INTJ NP': ('no', 'not that one'), ...}, see
        restrict_first); None = every interjection the parser's grammar allows.
        grasp_corrections: a correction without a verb must name a grasp ("no, a pinch
        grasp"; jsgf.grasp_corrections), so "no fingers" or "please the hand", which parse
        but mean nothing, are not heard. Off (measured on the tuning voices: 4 more right
        commands of 370, but "stop the hand" in white noise, which the search had put on the
        meaningless "hand no the hand", became "hand open down", a wrong action; with "down"
        only after "power" too, "hand open the hand"): a meaningless path is a safe miss.
        lm_rival: an open-vocabulary rival for a command about to be acted on (after
        verify_threshold): the audio after the keyword is decoded with pocketsphinx's general
        English LM (lm_options, default LM_OPTIONS) and the command's words are force-aligned
        to it; the command is acted on only when the alignment's log score per 10 ms frame is
        at least lm_rival above the LM path's (reason "not verified" otherwise, no retry).
        None = no such decode (the default; measured, see the package README).
        tail_verify: likewise, but against the phone loop (as verify_threshold) on the audio
        after the keyword only: the spoken "hand" of "Hand, I think it is going to rain
        today" fits the keyword well and lifts the whole utterance's verification score, the
        rest fits "please the cylindrical grip" worse than a phone loop. TAIL_VERIFY (3.0)
        by default, chosen on the tuning voices; None = no such check (the default before).
        Both fill SpeechResult's lm_rival / tail_verify when on (a very low threshold
        measures without turning anything away).
        max_lead_speech_s, max_trail_speech_s: a command is acted on only when the audio
        before its path's first word (the keyword) holds at most max_lead_speech_s seconds
        of speech-loud frames (speech_frames; reason "keyword not at the start") and the
        audio after its last word at most max_trail_speech_s (reason "speech after the
        command"); no retry. The grammar search absorbs the rest of an everyday sentence
        into the silence around the words it forced onto a command ("Give me a" before the
        "hand" of "Give me a hand with these heavy boxes please").
        max_keyword_speech_s: likewise, at most this much speech in the keyword's own
        segment (reason "keyword not at the start"): the search stretched the keyword over
        "My hand hurts after carrying" (0.87 s of speech; a spoken "hand" holds 0.2-0.55).
        max_word_speech_s: likewise, no word of the command after the keyword (but an
        interjection: "no", "please") may hold more than this many seconds of speech per
        phone of its pronunciation (reason "word drawn out"): "Hand, I think it is going to
        rain today" heard as "hand please the cylindrical grip" has a "the" over "it is
        going" (0.47 s of speech, 0.235 s per phone; in right commands at most 0.125).
        SpeechResult's lead_speech_s / keyword_speech_s / trail_speech_s / word_speech_s are
        filled for every command that reaches the check (after the alignment check),
        whether on or not. None = no such check. The defaults (MAX_LEAD_SPEECH_S 0.2,
        MAX_KEYWORD_SPEECH_S 0.65, MAX_TRAIL_SPEECH_S 0.5, MAX_WORD_SPEECH_S 0.18) were chosen
        on the tuning voices (bench_language.py --set tuning --edge-sweep).
        pronunciations: a CMU-style file of extra pronunciation variants of grammar words
        (added to the shipped dictionary's): a path, or a name in data/ such as PRONUNCIATIONS;
        None = the shipped ones only.
        wide_retry: one more decode, with wider beams, of an utterance in which neither the
        search nor its `retry_empty` retries found any path, but only when the keyword
        spotter (threshold kws_threshold, KWS_THRESHOLD when that is None) finds the keyword
        in the utterance's first wide_kws_s seconds, so that speech without the keyword near
        the start costs one short spotter pass and nothing more; a dict of pocketsphinx
        options and/or 'dither', e.g. {'beam': 1e-55, 'wbeam': 1e-35} (None = off, the
        default). What it finds goes through every check a command does (keyword
        confirmation, rivals, alignment, edges, verification, tail verification); a partial
        path it finds is not retried. wide_from_keyword: decode (and check) only the audio
        from 0.1 s before the spotted keyword's start. Measured on the tuning voices and not
        adopted (22 Dec 2026, bench_language.py --set tuning beside the shipped recogniser:
        342 of 370 right, 10 path-less): beams 1e-55/1e-35, 1e-60/1e-40 (also from the
        keyword, with pbeam 1e-60, with lw 6.5 / wip 0.65) and 1e-70/1e-50 (pbeam 1e-70)
        found a path for 2-10 of the 10, all partial, not verified or of low confidence: no
        right command more (342 each, 0 wrong, 0 out-of-grammar), but all but 1e-60 with lw
        6.5 acted on one more everyday sentence ("My hand hurts after carrying the shopping
        bags" -> "hand not that hand open down", en-gb, white noise; 1e-70 with lw 6.5: "Give
        me a hand ..." -> hook grasp), and everyday speech decoded
        21-30 % slower in thread CPU (1e-70 or lw 6.5: 2.8-2.9x the CPU): the spotter also
        fires on many sentences without "hand". bench_speech_speed.py, interleaved: 9.1x
        real time against the shipped 9.97x.
        Further keyword arguments are pocketsphinx options (beam=1e-60, ...).
        """
        from amph_language.parser import CykParser
        self.grammar = grammar or load_grammar()
        self.parser = CykParser(self.grammar)
        self.keyword = (keyword or '').strip().lower()
        self.dither = float(dither)
        self.bare = None if bare is None else tuple(bare)
        self.garbage = [w for w in (garbage or ()) if w not in self.grammar.lexicon
                        and w != self.keyword]
        self._armed_until = None
        hmm, full_dict = model_paths()
        self.mllr = None
        if mllr:
            from amph_language.enrollment import read_transform
            read_transform(mllr, model_streams(hmm))   # TransformError: one-line reason
            self.mllr = os.path.abspath(mllr)
        words = set(self.grammar.words()) | set(self.keyword.split()) | set(self.garbage)
        self.jsgf = make_jsgf(self.grammar, self.keyword, required=True,
                              garbage=self.garbage, bare=bare, heads=heads)
        if corrections:
            self.jsgf = restrict_first(self.jsgf, corrections)
        self.grasp_corrections = bool(grasp_corrections)
        if self.grasp_corrections:
            self.jsgf = narrow_corrections(self.jsgf)
        self.last_seg = []
        self.last_cmn = None
        self._last_text = ''

        self.extra_prons = None
        if pronunciations:
            from amph_language.grammar import data_path
            path = (pronunciations if os.path.sep in pronunciations
                    else data_path(pronunciations))
            self.extra_prons = read_dictionary(path)
        self.retry_empty = (len(tuple(retry or ())) if retry_empty is True
                            else int(retry_empty or 0))
        self.min_keyword_s = float(min_keyword_s)
        self.accept = accept
        self.max_rival = None if max_rival is None else float(max_rival)
        self.rival_retry = bool(rival_retry)
        self._lattice_dir = tempfile.TemporaryDirectory(prefix='amph_lattice_')
        self.mllr_check = bool(mllr_check)
        self._hmm_dict = (hmm, full_dict)
        self._spotters = {}
        self.kws_margin_s = float(kws_margin_s)
        self.kws_threshold = None if kws_threshold is None else float(kws_threshold)
        if self.kws_threshold is not None and self.keyword:
            self.spotter(self.kws_threshold)   # built now: a bad threshold fails here
        # the pronunciations of every word the grammar search, the retries and the alignment
        # checks decode with (ValueError naming the words the shipped dictionary lacks)
        self._dictionary = make_dictionary(words, full_dict, self.extra_prons)
        self._phones = phone_counts(self._dictionary)   # 'the(2)' -> number of phones
        self.aligner = (self._make_decoder(hmm, self._dictionary, search=False,
                                           adapted=self.mllr_check)
                        if check_alignment else None)
        self.verify_threshold = None if verify_threshold is None else float(verify_threshold)
        if self.verify_threshold is not None and not math.isfinite(self.verify_threshold):
            raise ValueError(f'verify_threshold must be a finite number or None, not '
                             f'{verify_threshold}')
        self.verify_ds = int(verify_ds)
        self._phone_loop = None
        self._verify_aligner = self.aligner
        self.last_align_score = None    # log score of the last alignment check's path
        self._last_heard = None         # the (dithered) audio of the last decode
        if self.verify_threshold is not None:
            self.phone_loop()           # built now: bad options fail here
        self.lm_rival = _finite_or_none(lm_rival, 'lm_rival')
        self.tail_verify = _finite_or_none(tail_verify, 'tail_verify')
        self.lm_options = dict(LM_OPTIONS if lm_options is None else lm_options)
        self.max_lead_speech_s = _finite_or_none(max_lead_speech_s, 'max_lead_speech_s')
        self.max_trail_speech_s = _finite_or_none(max_trail_speech_s, 'max_trail_speech_s')
        self.max_keyword_speech_s = _finite_or_none(max_keyword_speech_s,
                                                    'max_keyword_speech_s')
        self.max_word_speech_s = _finite_or_none(max_word_speech_s, 'max_word_speech_s')
        self._interjections = tuple(w for w, tags in self.grammar.lexicon.items()
                                    if 'UH' in tags)
        self._lm = None
        if self.lm_rival is not None:
            self.lm_decoder()           # built now: bad options fail here
        self.rival_aligner = (self._make_decoder(hmm, self._dictionary, search=False,
                                                 adapted=self.mllr_check, compallsen=True)
                              if rival_align else None)
        self.decoder = self._make_decoder(hmm, self._dictionary, wip=float(wip), lw=float(lw),
                                          **options)
        self.retry = []
        for extra in retry or ():
            extra = dict(extra)
            dither = float(extra.pop('dither', self.dither))
            decoder = (self._make_decoder(hmm, self._dictionary,
                                          **{**options, 'wip': float(wip), 'lw': float(lw),
                                             **extra}) if extra else self.decoder)
            self.retry.append((dither, decoder))
        self.wide = None
        if wide_retry:
            extra = dict(wide_retry)
            dither = float(extra.pop('dither', self.dither))
            self.wide = (dither, self._make_decoder(
                hmm, self._dictionary, **{**options, 'wip': float(wip), 'lw': float(lw),
                                          **extra}))
        self.wide_from_keyword = bool(wide_from_keyword)
        self.wide_kws_s = float(wide_kws_s)
        self.wide_tried = False     # whether the last recognize ran the wide retry

    def _dictionary_of(self, words):
        """Return the dictionary text of `words` (shipped and extra pronunciations)."""
        return make_dictionary(words, self._hmm_dict[1], self.extra_prons)

    def _make_decoder(self, hmm, dictionary, search=True, adapted=True, **options):
        """Return a decoder of the model `hmm` and the `dictionary` text.

        search: with the command grammar's search active; adapted: with the wearer's
        transform (when there is one); further keyword arguments are pocketsphinx options.
        """
        from pocketsphinx import Config, Decoder
        with tempfile.NamedTemporaryFile('w', suffix='.dict', delete=False) as f:
            f.write(dictionary)
            dict_file = f.name
        try:
            if self.mllr and adapted:
                options = {**options, 'mllr': self.mllr}
            decoder = Decoder(Config(hmm=hmm, dict=dict_file, lm=None, loglevel='FATAL',
                                     **options))
        finally:
            os.unlink(dict_file)
        if search:
            decoder.add_jsgf_string('command', self.jsgf)
            decoder.activate_search('command')
        return decoder

    def spotter(self, threshold):
        """Return a keyphrase-search decoder of the keyword at `threshold` (cached)."""
        threshold = float(threshold)
        if threshold not in self._spotters:
            self._spotters[threshold] = self._make_decoder(
                self._hmm_dict[0], self._dictionary_of(set(self.keyword.split())),
                search=False, keyphrase=self.keyword, kws_threshold=threshold)
        return self._spotters[threshold]

    def lm_decoder(self):
        """Return the open-vocabulary rival's decoder (shipped general English LM; built once)."""
        if self._lm is None:
            from pocketsphinx import Config, Decoder
            hmm, full_dict = self._hmm_dict
            lm = os.path.join(os.path.dirname(hmm), 'en-us.lm.bin')
            options = dict(self.lm_options)
            if self.mllr:
                options['mllr'] = self.mllr
            self._lm = Decoder(Config(hmm=hmm, lm=lm, dict=full_dict, loglevel='FATAL',
                                      **options))
        return self._lm

    def tail_scores(self, text=None):
        """Return (LM words, lm_rival score, tail_verify score) for the last decode's tail.

        The tail is the last decode's audio (as dithered for the search) after the keyword's
        last frame (all of it without a keyword); `text` (default the last path's words
        after the keyword) is force-aligned to it with the alignment check's decoder and its
        log score per 10 ms frame compared with the LM decoder's best path (lm_rival on) and
        with the phone loop's (tail_verify on). A score is None when not computed, when the
        words do not align or the tail is shorter than 0.1 s.
        """
        audio = self._last_heard
        if audio is None:
            return None, None, None
        end = self.keyword_end() if self.keyword else -1
        if text is None:
            words = [w for w in self._last_text.split()]
            text = ' '.join(words[len(self.keyword.split()):] if end is not None else words)
        tail = np.ascontiguousarray(audio[(end + 1) * (RATE // 100):] if end is not None
                                    else audio, dtype=np.int16)
        if tail.size < RATE // 10 or not text:
            return None, None, None
        if self._verify_aligner is None:
            self._verify_aligner = self._make_decoder(
                self._hmm_dict[0], self._dictionary, search=False, adapted=self.mllr_check)
        own = self._log_score(self._force_align(self._verify_aligner, tail, text))
        frames = max(1.0, tail.size / (RATE / 100.0))
        heard = lm_score = loop_score = None
        if self.lm_rival is not None:
            hyp = self._search(self.lm_decoder(), tail)
            heard = hyp.hypstr if hyp is not None else ''
            lm = self._log_score(hyp)
            if own is not None and lm is not None:
                lm_score = (own - lm) / frames
        if self.tail_verify is not None:
            loop = self._log_score(self._search(self.phone_loop(), tail))
            if own is not None and loop is not None:
                loop_score = (own - loop) / frames
        return heard, lm_score, loop_score

    def _search(self, d, audio):
        """Decode `audio` with `d` from the search's cepstral mean; its hypothesis."""
        if self.last_cmn:
            d.set_cmn(self.last_cmn)
        d.start_utt()
        d.process_raw(audio.tobytes(), no_search=False, full_utt=True)
        d.end_utt()
        return d.hyp()

    def _check_edges(self, audio, result):
        """Fill result's lead/trail speech; turn the command away when either is too long.

        `audio` is the utterance as given to recognize; the path is the last decode's.
        """
        frames = speech_frames(audio)
        result.lead_speech_s, result.keyword_speech_s, result.trail_speech_s = edge_speech(
            self.last_seg, frames)
        words = result.heard.split()
        what = ('keyword not at the start' if self.keyword and result.keyword
                else 'speech before the command')
        checks = (
            (self.max_lead_speech_s, result.lead_speech_s, True,
             lambda v, lim: f'{what}: {v:.2f} s of speech before {words[0]!r} in '
                            f'{result.heard!r} (> {lim:g} s)'),
            (self.max_keyword_speech_s, result.keyword_speech_s, result.keyword,
             lambda v, lim: f'keyword not at the start: {v:.2f} s of speech in the keyword '
                            f'{words[0]!r} of {result.heard!r} (> {lim:g} s: more than the '
                            'keyword was said)'),
            (self.max_trail_speech_s, result.trail_speech_s, True,
             lambda v, lim: f'speech after the command: {v:.2f} s of speech after '
                            f'{words[-1]!r} in {result.heard!r} (> {lim:g} s)'))
        for limit, value, applies, reason in checks:
            if limit is not None and applies and value is not None and value > limit:
                result.accepted, result.text = False, ''
                result.reason = reason(value, limit)
                break
        result.word_speech_s, word = word_speech(
            self.last_seg, frames, self._phones,
            skip=1 if result.keyword else 0, exclude=self._interjections)
        if (result.accepted and self.max_word_speech_s is not None
                and result.word_speech_s is not None
                and result.word_speech_s > self.max_word_speech_s):
            result.accepted, result.text = False, ''
            result.reason = (f'word drawn out: {word!r} in {result.heard!r} holds '
                             f'{result.word_speech_s:.3f} s of speech per phone (> '
                             f'{self.max_word_speech_s:g} s: the search stretched it over '
                             'other words)')

    def _rival_check(self, result):
        """Turn the command away when the open-vocabulary rival (or tail loop) fits better."""
        result.lm_heard, result.lm_rival, result.tail_verify = self.tail_scores(
            ' '.join(result.heard.split()[len(self.keyword.split()):] if result.keyword
                     else result.heard.split()))
        for name, score, th in (('the general English LM', result.lm_rival, self.lm_rival),
                                ('the phone loop after the keyword', result.tail_verify,
                                 self.tail_verify)):
            if th is None or (score is not None and score >= th):
                continue
            result.accepted, result.text = False, ''
            shown = 'no alignment' if score is None else f'{score:.2f}'
            extra = f' (it heard {result.lm_heard!r})' if result.lm_heard else ''
            result.reason = (f'not verified: {result.heard!r} scores {shown} per frame '
                             f'against {name}{extra} (< {th:g})')
            return

    def phone_loop(self):
        """Return the verification's phone-loop decoder (allphone search; built once)."""
        if self._phone_loop is None:
            d = self._make_decoder(self._hmm_dict[0],
                                   self._dictionary_of(set(self.keyword.split()) or {'a'}),
                                   search=False, ds=self.verify_ds)
            d.add_allphone_file('phones', None)
            d.activate_search('phones')
            self._phone_loop = d
        return self._phone_loop

    @staticmethod
    def _log_score(hyp):
        """Return a hypothesis' path score in pocketsphinx's log units (base 1.0001)."""
        if hyp is None or not hyp.score > 0:
            return None
        return math.log(hyp.score) / math.log(1.0001)

    def verification_score(self, audio=None, text=None):
        """Return the path's words' score per 10 ms frame against the phone loop's, or None.

        (log score of `text` force-aligned to `audio` - log score of the phone loop's best
        path on `audio`) / frames, both with the cepstral mean the search ended with; None
        when the words do not align. Defaults: the last decode's audio (as dithered for the
        search) and, when the alignment check just aligned this text, its score (no second
        alignment). Both scores are relative to each frame's best active senone, as
        pocketsphinx normalises them: a command's words lose little against the loop,
        other speech forced onto them loses much more (bench_language.py --verify-sweep).
        """
        text = self._last_text if text is None else text
        own = None
        if audio is None:
            audio = self._last_heard
            if audio is None or not text:
                return None
            if text == self._last_text:
                own = self.last_align_score     # the alignment check's own decode
        audio = np.ascontiguousarray(audio, dtype=np.int16)
        if own is None:
            if self._verify_aligner is None:
                self._verify_aligner = self._make_decoder(
                    self._hmm_dict[0], self._dictionary, search=False, adapted=self.mllr_check)
            own = self._log_score(self._force_align(self._verify_aligner, audio, text))
        if own is None:
            return None
        d = self.phone_loop()
        if self.last_cmn:
            d.set_cmn(self.last_cmn)
        d.start_utt()
        d.process_raw(audio.tobytes(), no_search=False, full_utt=True)
        d.end_utt()
        loop = self._log_score(d.hyp())
        if loop is None:
            return None
        return (own - loop) / max(1.0, audio.size / (RATE / 100.0))

    def _verify(self, result):
        """Turn the command away when its verification score is below verify_threshold."""
        result.verify = self.verification_score(text=result.heard)
        if result.verify is not None and result.verify >= self.verify_threshold:
            return
        result.accepted, result.text = False, ''
        score = 'no alignment' if result.verify is None else f'{result.verify:.2f}'
        result.reason = (f'not verified: {result.heard!r} scores {score} per frame against '
                         f'the phone loop (< {self.verify_threshold:g})')

    def keyword_end(self):
        """Return the last frame of the keyword in the last decode's path, else None."""
        kw = self.keyword.split()
        segs = [(w, s, e) for w, s, e in self.last_seg if not w.startswith(('<', '['))]
        if not kw or [_base_word(w) for w, _, _ in segs[:len(kw)]] != kw:
            return None
        return segs[len(kw) - 1][2]

    def keyword_fires(self, audio, threshold=None, end=None):
        """Return whether the keyword spotter finds the keyword in the keyword's audio.

        The audio is `audio` (int16, the utterance as given to recognize) from its start to
        kws_margin_s after frame `end` (default the keyword's end in the last decode's path),
        dithered as the search's; threshold: the spotter's (default kws_threshold).
        """
        threshold = self.kws_threshold if threshold is None else threshold
        end = self.keyword_end() if end is None else end
        if end is None or threshold is None:
            return False
        stop = (end + 1) * (RATE // 100) + int(self.kws_margin_s * RATE)
        return self._spot(audio[:stop], threshold) is not None

    def _spot(self, audio, threshold):
        """Run the keyword spotter at `threshold` on int16 `audio`, dithered as the search's.

        Returns the spotter (its seg() holds the keyword's segments) when it found the
        keyword, else None.
        """
        heard = self._dithered(np.ascontiguousarray(audio, dtype=np.int16), self.dither)
        d = self.spotter(threshold)
        d.start_utt()
        d.process_raw(heard.tobytes(), no_search=False, full_utt=True)
        d.end_utt()
        hyp = d.hyp()
        return d if hyp is not None and self.keyword in hyp.hypstr.split() else None

    def _confirm_keyword(self, audio, result):
        """Turn the command (or arming) away when the keyword spotter does not confirm it."""
        if (self.kws_threshold is None or not result.keyword
                or not (result.accepted or result.reason.startswith('keyword alone'))):
            return
        if self.keyword_fires(audio):
            return
        if result.reason.startswith('keyword alone'):
            self._armed_until = None
        result.accepted, result.text, result.keyword = False, '', False
        result.reason = (f'keyword not confirmed: the keyword spotter (threshold '
                         f'{self.kws_threshold:g}) did not find {self.keyword!r} where the '
                         f'path {result.heard!r} has it')

    def _decode(self, audio, decoder=None):
        d = decoder or self.decoder
        d.start_utt()
        d.process_raw(audio.tobytes(), no_search=False, full_utt=True)
        d.end_utt()
        hyp = d.hyp()
        self._decoded = d  # whose lattice belongs to this hypothesis (see lattice)
        self.last_cmn = d.get_cmn(False)  # the cepstral mean the search ended with
        # (word, start frame, end frame) of the last decode, 100 frames a second
        self.last_seg = [(g.word, g.start_frame, g.end_frame) for g in (d.seg() or [])]
        return hyp.hypstr if hyp else ''

    def recognize(self, audio, at=None):
        """Decode one utterance (int16 mono 16 kHz) and return a SpeechResult.

        `at` is the utterance's time in the stream (seconds): a keyword said on its own
        arms the recogniser for the next utterance within ARM_SECONDS. None for one file.
        An utterance whose best path began with the keyword but gave no command (a partial
        path) is decoded again with each of `retry` (stronger dither, more Gaussians
        per frame, then lw 6.5 / wip 0.65): the grammar search is brittle; a miss is safe
        to retry, only an accepted command is acted on. Paths without the keyword are not
        retried (that would let other speech through); an utterance without any path is
        decoded again with the first `retry_empty` of them (what they find is verified like
        any command).
        """
        audio = np.ascontiguousarray(audio, dtype=np.int16)
        t0 = time.perf_counter()
        result = SpeechResult(audio_s=audio.size / RATE)
        if audio.size < RATE // 10:
            result.reason = 'too short (< 0.1 s)'
            return result
        self.wide_tried = False
        for i, (dither, decoder) in enumerate([(self.dither, self.decoder)] + self.retry):
            result = self._attempt(audio, dither, decoder, at, t0)
            if (result.accepted or (not result.heard and i >= self.retry_empty)
                    or result.reason.startswith('keyword')
                    or result.reason.startswith('not aligned')
                    or result.reason.startswith('not verified')
                    or result.reason.startswith(('speech before', 'speech after',
                                                 'word drawn out'))
                    or (result.reason.startswith('low confidence') and not self.rival_retry)
                    or (self.keyword and not result.keyword and result.heard)):
                break
        if self.wide is not None and not result.heard and self.keyword:
            start = self.keyword_near_start(audio)
            if start is not None:
                self.wide_tried = True
                whole = result.audio_s
                if self.wide_from_keyword:
                    audio = audio[max(0, start - RATE // 10):]
                result = self._attempt(audio, *self.wide, at, t0)
                result.audio_s = whole
        return result

    def keyword_near_start(self, audio):
        """Return the keyword's first sample if the spotter finds it early, else None.

        The spotter is the keyword confirmation's (kws_threshold, KWS_THRESHOLD when off) on
        `audio` (int16) from its start to wide_kws_s seconds, dithered as the search's.
        """
        threshold = KWS_THRESHOLD if self.kws_threshold is None else self.kws_threshold
        d = self._spot(audio[:int(self.wide_kws_s * RATE)], threshold)
        if d is None:
            return None
        starts = [g.start_frame for g in (d.seg() or [])
                  if _base_word(g.word) == self.keyword.split()[0]]
        return min(starts) * (RATE // 100) if starts else 0

    def _attempt(self, audio, dither, decoder, at, t0):
        """Decode `audio` once with `decoder` at `dither`; a SpeechResult after every check."""
        result = SpeechResult(audio_s=audio.size / RATE)
        heard = self._dithered(audio, dither)
        self._last_heard, self.last_align_score = heard, None
        self._decoded = None
        self._interpret(self._decode(heard, decoder), result, at)
        self._confirm_keyword(audio, result)
        if result.accepted and self.accept is not None and not self.accept(result.text):
            result.accepted, result.text = False, ''
            result.reason = f'not a command: {result.heard!r}'
        if result.accepted:
            self._check_rivals(decoder, result, heard)
        if result.accepted and self.aligner is not None and not self.aligns(
                heard, result.heard):
            result.accepted, result.text = False, ''
            result.reason = f'not aligned: {result.heard!r} does not fit the audio'
        if result.accepted:
            self._check_edges(audio, result)
        if result.accepted and self.verify_threshold is not None:
            self._verify(result)
        if result.accepted and (self.lm_rival is not None
                                or self.tail_verify is not None):
            self._rival_check(result)
        result.decode_s = time.perf_counter() - t0
        return result

    def lattice(self, decoder=None):
        """Return the last decode's word lattice as read_htk_lattice's (nodes, links).

        Empty when the last hypothesis did not come from `decoder` (default the primary).
        """
        d = decoder or self.decoder
        if getattr(self, '_decoded', None) is not d:
            return {}, []
        path = os.path.join(self._lattice_dir.name, 'last.slf')
        try:
            d.get_lattice().write_htk(path)
        except (RuntimeError, AttributeError, TypeError):  # no lattice (no path at all)
            return {}, []
        with open(path) as f:
            return read_htk_lattice(f.read())

    def alignment_score(self, audio, text):
        """Return the forced-alignment score of `text` on `audio` (all senones), else None."""
        hyp = self._force_align(self.rival_aligner, audio, text)
        return None if hyp is None else hyp.score

    def _outscores(self, audio, heard, word, value):
        """Return whether `heard` aligns better than with each rival word for `word`."""
        tags = set(self.grammar.lexicon.get(word, ()))
        others = [w for w, v in DECIDING.items() if v == value
                  and tags & set(self.grammar.lexicon.get(w, ()))]
        if not others:
            return False
        words = heard.split()
        i = max(k for k, w in enumerate(words) if w == word)
        own = self.alignment_score(audio, heard)
        if own is None:
            return False
        for other in others:
            score = self.alignment_score(audio, ' '.join(words[:i] + [other] + words[i + 1:]))
            if score is not None and score >= own:
                return False
        return True

    def _check_rivals(self, decoder, result, audio=None):
        """Fill result.rival from the lattice; refuse the command when the rival is too strong.

        The lattice is the one of the decode that produced `result` (call before the next).
        """
        found = rivals(self.lattice(decoder), self.last_seg, skip=len(self.keyword.split())
                       if result.keyword else 0)
        if not found:
            return
        word, own, value, rival = max(found, key=lambda r: r[3])
        result.rival, result.rival_value = rival, value
        if self.max_rival is not None and rival >= self.max_rival:
            if (self.rival_aligner is not None
                    and self._outscores(audio, result.heard, word, value)):
                return
            result.accepted, result.text = False, ''
            result.reason = (f'low confidence: {word!r} in {result.heard!r} (posterior '
                             f'{own:.2f}) has a rival deciding {value!r} ({rival:.2f} >= '
                             f'{self.max_rival:.2f})')

    @staticmethod
    def _dithered(audio, dither):
        if dither <= 0:
            return audio
        noise = np.random.default_rng(12345).normal(0.0, dither, audio.size)
        return np.clip(audio + np.round(noise), -32768, 32767).astype(np.int16)

    def _interpret(self, hyp, result, at):
        """Fill `result` from the grammar hypothesis `hyp` (keyword, arming, partial paths)."""
        result.heard = hyp
        words = [w for w in hyp.split() if w not in self.garbage]
        armed = at is not None and self._armed_until is not None and at <= self._armed_until
        if self.keyword:
            kw = self.keyword.split()
            if (words[:len(kw)] == kw and hyp.split()[:len(kw)] == kw
                    and self.keyword_seconds() >= self.min_keyword_s):
                result.keyword = True
                words = words[len(kw):]
                if not words and at is not None:
                    self._armed_until = at + result.audio_s + ARM_SECONDS
                    result.reason = 'keyword alone: listening for the command'
                    return
            elif not armed:
                result.reason = (f'no keyword {self.keyword!r} before the command'
                                 if words else 'nothing in the grammar was recognised')
                return
        if not words or any(w in self.garbage for w in hyp.split()):
            result.reason = 'nothing in the grammar was recognised'
            return
        try:
            self.parser.parse(words)
        except Exception as exc:  # noqa: BLE001 - ParseFailure: a partial hypothesis
            result.reason = f'incomplete hypothesis {" ".join(words)!r}: {exc}'
            return
        if (len(words) > 1 and self.bare is not None and words[-1] not in self.bare
                and set(self.grammar.lexicon.get(words[-1], ())) == {'VB'}):
            # only a bare verb ends in a verb, and the voice grammar has none but `bare`:
            # the search ended outside a final state ("hand not fingers open")
            result.reason = (f'incomplete hypothesis {" ".join(words)!r}: ends in a verb '
                             'the voice grammar does not allow bare')
            return
        if len(words) == 1 and self.bare is not None and words[0] not in self.bare:
            # the voice grammar has no such one-word command: the search ended outside a
            # final state ("hand, close hand" heard as the partial "hand open"), which the
            # parser alone (it accepts every bare verb) would let through
            result.reason = f'incomplete hypothesis {words[0]!r}: not a one-word voice command'
            return
        self._armed_until = None
        result.text = ' '.join(words)
        result.accepted = True

    def keyword_seconds(self):
        """Return how long the keyword lasted in the last decode (its word segments), else 0."""
        kw = self.keyword.split()
        segs = [(w, s, e) for w, s, e in self.last_seg if not w.startswith(('<', '['))]
        names = [re.sub(r'\(\d+\)$', '', w) for w, _, _ in segs[:len(kw)]]
        if not kw or names != kw:
            return 0.0
        return (segs[len(kw) - 1][2] - segs[0][1] + 1) / 100.0

    def aligns(self, audio, text):
        """Return whether the words `text` can be force-aligned to the whole `audio`.

        The grammar search always returns its best path, even when other speech was forced
        onto the grammar; a forced alignment of that path with pocketsphinx's default beam
        fails (it is pruned away) when the words do not fit the audio. On the tuning voices
        this rejected "hand, pass me the salt" heard as "hand use the lateral grip" and
        nothing else (bench_language.py --set tuning). Scores of such alignments are not
        compared: each frame's scores are normalised by its best active senone, so they
        differ between texts.
        """
        hyp = self._force_align(self.aligner, audio, text)
        self._last_text = text
        self.last_align_score = self._log_score(hyp)
        return hyp is not None

    def _force_align(self, d, audio, text):
        """Force-align `text` to `audio` with aligner `d`; the hypothesis, or None if no fit."""
        # Start from the cepstral mean the search ended with.
        return force_align(d, audio, text, cmn=self.last_cmn)

    def transcribe(self, audio):
        """Decode a whole recording: every speech segment, accepted commands in order."""
        return [r for r in self.stream(audio, final=True)]

    def stream(self, samples, final=False):
        """Feed int16 mono 16 kHz samples; return SpeechResults of utterances that ended."""
        if not hasattr(self, '_ep'):
            self._ep = Endpointer()
            self._pending = np.zeros(0, dtype=np.int16)
            self._speech = []
            self._speech_start = 0.0
        ep = self._ep
        n = ep.frame_samples
        buf = np.concatenate([self._pending, np.asarray(samples, dtype=np.int16)])
        out = []
        i = 0
        while i + n <= buf.size:
            frame = buf[i:i + n]
            i += n
            prev = ep.in_speech
            speech = ep.process(frame)
            if speech is not None:
                if not prev:
                    self._speech = []
                    self._speech_start = ep.speech_start
                self._speech.append(speech)
                if not ep.in_speech:
                    out.append(self._finish())
        self._pending = buf[i:]
        if final:
            if ep.in_speech:
                self._speech.append(self._pending)
                out.append(self._finish())
            del self._ep
        return out

    def _finish(self):
        audio = np.concatenate(self._speech) if self._speech else np.zeros(0, np.int16)
        self._speech = []
        return self.recognize(audio, at=self._speech_start)


class Endpointer:
    """Utterance endpointing of a 16 kHz stream: pocketsphinx's VAD plus a noise-adaptive gate.

    pocketsphinx's Endpointer alone (its WebRTC-style VAD, "loose" mode) takes steady
    background noise for speech: in white noise of standard deviation 800 (16-bit steps) an
    utterance never ended and a minute of commands came out as one. Here a frame is speech
    only when the VAD says so AND its level exceeds `factor` times the background level (the
    `quantile` of the frame levels of the last `history_s` seconds, at least `min_level`).
    An utterance starts when `ratio` of the frames in `window` seconds are speech and ends
    when `ratio` of the frames in `end_window` seconds are not (0.6 s: in noise the gate
    drops quiet sounds inside words); the window's frames before the start are kept.
    Measured (12 commands, 3 espeak-ng voices, in a stream with white noise of std 0 / 100 /
    400 / 800 / 1600): 12 / 12 / 12 / 11 / 7 accepted, pocketsphinx's Endpointer 11 / 11 /
    10 / 2 / 1. The price: an utterance ends 0.6 s after the speech, not 0.3 s.
    """

    def __init__(self, window=0.3, ratio=0.9, vad_mode=0, factor=1.5, quantile=10.0,
                 history_s=6.0, min_level=20.0, end_window=0.6):
        """Build the endpointer (30 ms frames)."""
        from collections import deque
        from pocketsphinx import Vad
        self.vad = Vad(vad_mode, RATE, 0.03)
        self.frame_samples = self.vad.frame_bytes // 2
        self.frame_s = self.frame_samples / RATE
        self.n = max(2, int(round(window / self.frame_s)))
        self.need = max(1, min(self.n, int(round(ratio * self.n))))
        self.n_end = max(2, int(round((end_window or window) / self.frame_s)))
        self.need_end = max(1, min(self.n_end, int(round(ratio * self.n_end))))
        self.factor = float(factor)
        self.quantile = float(quantile)
        self.min_level = float(min_level)
        self._flags = deque(maxlen=max(self.n, self.n_end))
        self._frames = deque(maxlen=self.n)
        self._levels = deque(maxlen=max(10, int(history_s / self.frame_s)))
        self._count = 0
        self.in_speech = False
        self.speech_start = 0.0
        self.speech_end = 0.0

    @property
    def background(self):
        """Return the current background level (RMS of a frame, 16-bit steps)."""
        if not self._levels:
            return self.min_level
        return max(self.min_level, float(np.percentile(self._levels, self.quantile)))

    def is_speech(self, frame):
        """Return whether one frame (frame_samples int16) is speech; updates the background."""
        level = float(np.sqrt(np.mean(frame.astype(np.float64) ** 2)))
        gate = len(self._levels) < 10 or level > self.factor * self.background
        self._levels.append(level)
        return bool(gate and self.vad.is_speech(frame.tobytes()))

    def process(self, frame):
        """Take one frame; return the samples that belong to an utterance, else None.

        On the start of an utterance the returned samples include the window before it; on
        its end in_speech turns False and the returned samples are its last frame.
        """
        frame = np.ascontiguousarray(frame, dtype=np.int16)
        self._flags.append(self.is_speech(frame))
        self._frames.append(frame)
        self._count += 1
        t = self._count * self.frame_s
        if not self.in_speech:
            if sum(list(self._flags)[-self.n:]) >= self.need:
                self.in_speech = True
                self.speech_start = t - len(self._frames) * self.frame_s
                out = np.concatenate(list(self._frames))
                self._flags.clear()
                self._frames.clear()
                return out
            return None
        recent = list(self._flags)[-self.n_end:]
        if len(recent) - sum(recent) >= self.need_end:
            self.in_speech = False
            self.speech_end = t
            self._flags.clear()
            self._frames.clear()
        return frame
