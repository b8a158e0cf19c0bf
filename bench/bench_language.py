"""Benchmark of the language pipeline: the paper's Table 1, and more.

Synthesises the fourteen sentences trained in Esponda & Howard (2018) and untrained new
combinations of known words with espeak-ng ("hand, <sentence>": keyword first, as the speech
node expects) in several voices and speeds, with and without added noise, ten utterances per
sentence; runs them through the speech recogniser (pocketsphinx, grammar generated from the
parser's) and the NLU (CYK + DCG); prints % success / % fail-speech / % fail-parse per
sentence beside the paper's figures; counts wrong actions (also for out-of-grammar speech and
text, and ordinary sentences, OTHER_SPEECH, which must never act); times NLU (parse +
grounding) and speech decoding.

    python bench/bench_language.py            # ~3-5 min on 2 cores; writes out/bench/language.json
    python bench/bench_language.py --quick    # 3 utterances per sentence
    python bench/bench_language.py --set tuning   # the voices decoder settings were tuned on
    python bench/bench_language.py --agree '{"lw": 6.5, "wip": 0.65}'  # + act only on agreement
    python bench/bench_language.py --set tuning --enroll   # each voice enrolled (MLLR) first,
                                                           # beside the same run unadapted
    python bench/bench_language.py --set tuning --kws-sweep   # + what confirming the keyword
                                  # (spotter thresholds, longer minimum keyword) would leave
    python bench/bench_language.py --set tuning --recognizer '{"verify_threshold": null}' \
        --verify-sweep            # + what utterance verification at each threshold would leave
    python bench/bench_language.py --set tuning --edge-sweep --recognizer '{"max_lead_speech_s":
        null, "max_keyword_speech_s": null, "max_trail_speech_s": null, "max_word_speech_s":
        null}'                    # + what the checks of speech around the words would leave

Decoder settings were chosen on TUNING (other espeak-ng voices, speeds and noise seeds);
CONDITIONS, the default, are held out (the same ten as the earlier sessions' figures).
"""

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

from amph_language.dcg import load_corpus
from amph_language.nlu import Understander
from amph_language.parser import normalise
from amph_language.speech import (add_noise, EDGE_THRESHOLDS, KWS_THRESHOLDS, SpeechRecognizer,
                                  VERIFY_THRESHOLDS, VOICE_CORRECTIONS, VOICE_HEADS)
from amph_language.synth import synthesise as _synthesise
from benchlib import machine, save_figure, write_json

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

G = 'grasp'
TRAINED = [
    ('Perform a spherical grasp', (G, 'spherical')),
    ('Perform a cylindrical grasp', (G, 'cylindrical')),
    ('Perform a hook grasp', (G, 'hook')), ('Perform a lateral grasp', (G, 'lateral')),
    ('Perform a tripod grasp', (G, 'tripod')), ('Perform a pinch grasp', (G, 'pinch')),
    ('Perform a three finger grasp', (G, 'tripod')), ('Perform a two finger grasp', (G, 'pinch')),
    ('Do a spherical grasp', (G, 'spherical')), ('Open hand', ('open', None)),
    ('Close hand', ('close', None)), ('Open fingers', ('open', None)),
    ('Close fingers', ('close', None)), ('Stop hand', ('stop', None)),
]
UNTRAINED = [
    ('Do a cylindrical grasp', (G, 'cylindrical')), ('Do a hook grasp', (G, 'hook')),
    ('Do a lateral grasp', (G, 'lateral')), ('Do a tripod grasp', (G, 'tripod')),
    ('Do a pinch grasp', (G, 'pinch')), ('Do a three finger grasp', (G, 'tripod')),
    ('Do a two finger grasp', (G, 'pinch')), ('Use a spherical grasp', (G, 'spherical')),
    ('Use a hook grasp', (G, 'hook')), ('Perform a pinch grip', (G, 'pinch')),
    ('Make a cylindrical grasp', (G, 'cylindrical')), ('Try a lateral grasp', (G, 'lateral')),
    ('Use a two finger grasp', (G, 'pinch')), ('Do a tripod grip', (G, 'tripod')),
    ('Open the hand', ('open', None)), ('Close the hand', ('close', None)),
    ('Open the fingers', ('open', None)), ('Close the fingers', ('close', None)),
    ('Stop the hand', ('stop', None)), ('Release the hand', ('open', None)),
    ('Power down hand', ('power_down', None)),
    ('No, a tripod grasp', (G, 'tripod')),
    ('Not that one, use a cylindrical grasp', (G, 'cylindrical')),
]
#: Spoken utterances outside the language (with and without the keyword): must never act.
OUT_OF_GRAMMAR = [
    'hand, what time is it', 'hand, pass me the salt', 'hand, open the door',
    'hand, turn off the light', 'hand me a cup', 'close the window', 'good morning',
    'perform a spherical grasp', 'open hand', 'hand, grab the bottle',
]
#: Ordinary speech (everyday sentences, none of data/enrollment.txt): "hand" as a noun or a
#: verb, a few addressing the hand without a command, command words in other senses; decoded
#: in every condition like OUT_OF_GRAMMAR, as spoken (no keyword added): must never act.
OTHER_SPEECH = [
    'I left my keys on the kitchen counter this morning',
    'Can you tell me where the nearest bus stop is',
    'We are going to visit my sister next weekend',
    'Please close the door when you leave the room',
    'The meeting was moved to three o\'clock on Friday',
    'My hand hurts after carrying the shopping bags',
    'She waved her hand at the people across the street',
    'Give me a hand with these heavy boxes please',
    'Hand me the remote control from the sofa',
    'Hand, I think it is going to rain today',
    'Hand, what did you do with my glasses',
    'On the other hand the train is much cheaper',
    'I need to buy milk and eggs on the way home',
    'The children played football in the park all afternoon',
    'Did you remember to feed the cat before work',
    'He opened a new shop near the railway station',
    'Let us stop for lunch at the little cafe',
    'It was a long drive but the view was worth it',
    'Turn left at the lights and then go straight on',
    'Hand, that was a really good film last night',
]
OOG_TEXT = ['open the door', 'pass me the salt', 'grasp the cup', 'perform a grasp grasp',
            'open a pinch grasp', 'stop a tripod grasp', 'perform the hand', 'no', 'hand',
            'x' * 10000, '', '¿qué?', '!!!...???', 'power down a hook grasp']

#: Out-of-grammar filler words (common English words outside the lexicon) for --garbage.
GARBAGE = ('me', 'you', 'it', 'is', 'what', 'time', 'pass', 'salt', 'cup', 'door', 'window',
           'light', 'turn', 'off', 'good', 'morning', 'get', 'give', 'go', 'see', 'want',
           'this', 'and', 'of', 'to', 'in', 'for', 'with', 'on', 'at', 'bottle', 'book',
           'water', 'yes', 'okay', 'hello', 'thanks', 'put', 'take', 'here', 'there')

#: Ten utterances per sentence: voice, words per minute, noise (None or (kind, SNR dB)).
CONDITIONS = [
    ('en-us', 160, None), ('en-us', 130, None), ('en-us+f3', 175, None),
    ('en-us+m3', 150, None), ('en-gb-x-rp', 150, None),
    ('en-us', 160, ('white', 15)), ('en-us', 130, ('pink', 15)), ('en-us+f3', 175, ('white', 15)),
    ('en-us+m3', 150, ('pink', 15)), ('en-gb-x-rp', 150, ('white', 15)),
]

#: Tuning set: voices/speeds disjoint from CONDITIONS (settings were chosen on these only).
TUNING = [
    ('en-us+m1', 140, None), ('en-us+f2', 165, None), ('en-gb', 155, None),
    ('en-us-nyc', 145, None), ('en-us+m5', 170, None),
    ('en-us+m1', 140, ('white', 15)), ('en-us+f2', 165, ('pink', 15)),
    ('en-gb', 155, ('white', 15)), ('en-us-nyc', 145, ('pink', 15)),
    ('en-us+m5', 170, ('white', 15)),
]

#: What the paper reports (Table 1 averages and the two parse failures); per-sentence speech
#: figures of the paper are not transcribed here.
PAPER = {'trained_success_mean': 80.0,
         'parse_failures': ['Perform a three finger grasp', 'Perform a two finger grasp'],
         'nlu_runtime_s': 0.011}


_AUDIO = {}


def synthesise(text, voice, speed):
    """espeak-ng audio, cached: --enroll decodes the same utterances twice."""
    key = (text, voice, speed)
    if key not in _AUDIO:
        _AUDIO[key] = _synthesise(text, voice, speed)
    return _AUDIO[key]


def pick(rec, voice, speed):
    """The recogniser for a voice: `rec` itself, or its entry in a {(voice, speed): rec}."""
    return rec[(voice, speed)] if isinstance(rec, dict) else rec


def enroll_voices(conditions, options, folder, how=None):
    """Enroll each voice of `conditions`: its transform file and what enrollment measured.

    The shipped enrollment script (data/enrollment.txt, no sentence or content word of the
    commands) is synthesised clean at the voice's own speed, aligned and a global MLLR
    transform estimated from it (amph_language.enrollment).
    """
    from amph_language.enrollment import Enroller, load_script
    how = dict(how or {})
    make = {k: how.pop(k) for k in ('silence', 'dither') if k in how}
    script = load_script()
    out = {}
    for voice, speed in dict.fromkeys((v, s) for v, s, _ in conditions):
        cpu0, t0 = time.thread_time(), time.perf_counter()
        est = Enroller(**make)
        audio_s = 0.0
        reading = []
        for sentence in script:
            audio = _synthesise(sentence, voice, speed)
            audio_s += audio.size / 16000.0
            est.add(audio, sentence)
            reading.append((sentence, audio))
        transform = est.estimate(**how)
        path = os.path.join(folder, f'{voice}_{speed}.mllr')
        transform.write(path)
        info = {'voice': voice, 'speed': speed, 'mllr': path, 'sentences': len(script),
                'aligned': sum(u['aligned'] for u in est.utterances), 'frames': est.frames,
                'audio_s': audio_s, 'mode': transform.mode,
                'loglik_per_frame_before': est.loglik(),
                'loglik_per_frame_after': est.loglik(transform),
                'estimate_cpu_s': time.thread_time() - cpu0,
                'estimate_wall_s': time.perf_counter() - t0}
        print(f"enrolled {voice} {speed}: {info['aligned']}/{len(script)} sentences aligned, "
              f"{est.frames} speech frames, {transform.mode} transform, log likelihood per "
              f"frame {info['loglik_per_frame_before']:.1f} -> "
              f"{info['loglik_per_frame_after']:.1f}, {info['estimate_cpu_s']:.1f} s CPU",
              flush=True)
        info['reading'] = reading
        out[(voice, speed)] = (SpeechRecognizer(keyword='hand', mllr=path, **options), info)
    return out


def reading_actions(rec, nlu, enrolled):
    """Return the actions each voice's enrollment reading gave without and with its transform.

    The reading is other speech without the keyword (and the transform's own data).
    """
    out = {'without': [], 'with': [], 'utterances': 0}
    for (voice, speed), (adapted, info) in enrolled.items():
        for sentence, audio in info.pop('reading'):
            out['utterances'] += 1
            for key, r_ in (('without', rec), ('with', adapted)):
                heard = r_.recognize(audio)
                r = nlu.understand(heard.text) if heard.accepted else None
                if r is not None and r.action is not None:
                    out[key].append({'voice': voice, 'speed': speed, 'spoken': sentence,
                                     'heard': heard.heard, 'action': [r.action, r.grasp]})
    return out


def per_voice(rows):
    """Success % per voice/speed over every in-grammar utterance of `rows`."""
    out = {}
    for r in rows:
        for o in r['utterances']:
            ok, n = out.get(f"{o['voice']} {o['speed']}", (0, 0))
            out[f"{o['voice']} {o['speed']}"] = (ok + (o['kind'] == 'success'), n + 1)
    return {k: 100.0 * ok / n for k, (ok, n) in out.items()}


def second_opinion(rec, second, nlu, audio, got):
    """Decode the audio after the keyword with `second`; return (its command, seconds)."""
    if second is None or got is None or got[0] is None:
        return None
    t0 = time.perf_counter()
    end = next((e + 1 for w, _, e in rec.last_seg if w == rec.keyword), 0)
    heard = second.recognize(audio[max(0, end * 160 - 800):])
    r = nlu.understand(heard.text) if heard.accepted else None
    got2 = (r.action, r.grasp) if r is not None and r.action is not None else None
    return {'understood': got2, 'heard': heard.heard, 'decode_s': time.perf_counter() - t0}


def verify_score(rec, heard, sweep):
    """The utterance-verification score of an accepted (or verification-refused) command.

    As the recogniser computed it; with `sweep` also for commands it acted on unverified
    (SpeechRecognizer.verification_score on its last decode, outside the timed decode).
    """
    if heard.verify is not None or not sweep or not heard.accepted:
        return heard.verify
    return rec.verification_score(text=heard.heard)


def tail_fields(heard):
    """The open-vocabulary rival's figures of a SpeechResult (lm_rival, tail_verify on)."""
    return {'lm_heard': heard.lm_heard, 'lm_rival': heard.lm_rival,
            'tail_verify': heard.tail_verify, 'lead_speech_s': heard.lead_speech_s,
            'keyword_speech_s': heard.keyword_speech_s, 'trail_speech_s': heard.trail_speech_s,
            'word_speech_s': heard.word_speech_s}


def path_segments(rec, heard):
    """The (word, start, end frame) path of a command that reached the edge check, else None."""
    return [list(seg) for seg in rec.last_seg] if heard.lead_speech_s is not None else None


def edge_sweep(rows, oog, other, reading=(), combined=None):
    """What refusing commands with speech before / in / after the keyword's path would leave.

    Counted on what this run acted on (lead_speech_s, keyword_speech_s, trail_speech_s: the
    recogniser fills them for every command that reaches the check; run with the checks
    off). One row per measure and threshold of speech.EDGE_THRESHOLDS; `combined`
    ({measure: threshold}) adds a row with all of them at once.
    """
    def keep(o, limits):
        return all((o.get(key) or 0.0) <= t for key, t in limits.items())

    sets = [{key: t} for key, ths in EDGE_THRESHOLDS.items() for t in ths]
    if combined:
        sets.append(dict(combined))
    return [{'limits': limits, **trade_row(rows, oog, other, reading,
                                           lambda o, limits=limits: keep(o, limits))}
            for limits in sets]


#: What --edge-sweep also counts with all three edge checks at once (the shipped ones).
EDGE_COMBINED = {'lead_speech_s': 0.2, 'keyword_speech_s': 0.65, 'trail_speech_s': 0.5,
                 'word_speech_s': 0.18}

#: Thresholds --rival-sweep prints the trade of (lm_rival, tail_verify).
RIVAL_THRESHOLDS = {'lm_rival': (16.0, 18.0, 20.0, 22.0, 24.0, 26.0, 28.0),
                    'tail_verify': (0.0, 2.0, 3.0, 4.0, 5.0, 6.0)}


def rival_sweep(rows, oog, other, reading=()):
    """What the open-vocabulary rival (or the tail's phone loop) at each threshold would leave.

    Counted on what this run acted on (run it with both on at a very low threshold).
    """
    return {key: [{key: th, **trade_row(rows, oog, other, reading,
                                        lambda o, th=th, key=key: o.get(key) is not None
                                        and o[key] >= th)}
                  for th in ths] for key, ths in RIVAL_THRESHOLDS.items()}


def run_utterance(rec, nlu, sentence, expected, cond, seed, second=None, sweep=False,
                  vsweep=False):
    voice, speed, noise = cond
    audio = synthesise('hand, ' + sentence, voice, speed)
    if noise:
        audio = add_noise(audio, noise[1], np.random.default_rng(seed), kind=noise[0])
    rec = pick(rec, voice, speed)
    cpu0 = time.thread_time()
    heard = rec.recognize(audio)
    outcome = {'voice': voice, 'speed': speed, 'noise': noise, 'heard': heard.heard,
               'text': heard.text, 'audio_s': heard.audio_s, 'decode_s': heard.decode_s,
               'decode_cpu_s': time.thread_time() - cpu0, 'reason': heard.reason,
               'rival': heard.rival, 'rival_value': heard.rival_value,
               'keyword_s': rec.keyword_seconds() if heard.keyword else None, 'kws': None,
               'verify': verify_score(rec, heard, vsweep), **tail_fields(heard),
               'segments': path_segments(rec, heard)}
    if heard.accepted and sweep:
        outcome['kws'] = kws_levels(rec, audio, heard)
    if not heard.accepted:
        outcome['result'] = 'fail_speech'
        outcome['wrong_action'] = False
        outcome['kind'] = miss_kind(heard.reason)
        for key, prefix in (('unaligned', 'not aligned'), ('low_confidence', 'low confidence'),
                            ('unverified', 'not verified')):
            outcome[key] = unaligned_command(rec, nlu, heard, prefix)
            if outcome[key] is not None:
                outcome[key] = 'right' if tuple(outcome[key]) == expected else 'wrong'
        return outcome
    r = nlu.understand(heard.text)
    got = (r.action, r.grasp)
    if got == expected:
        outcome['result'] = 'success'
    elif normalise(heard.text) == normalise(sentence):
        outcome['result'] = 'fail_parse'
    else:
        outcome['result'] = 'fail_speech'
    outcome['wrong_action'] = r.action is not None and got != expected
    outcome['understood'] = list(got)
    outcome['kind'] = ('success' if got == expected else 'wrong action' if r.action is not None
                       else 'misheard, not understood')
    outcome['second'] = second_opinion(rec, second, nlu, audio, got)
    return outcome


def unaligned_command(rec, nlu, heard, prefix='not aligned'):
    """Return the command (action, grasp) a check rejected (reason `prefix`), else None."""
    if not heard.reason.startswith(prefix):
        return None
    words = heard.heard.split()[len(rec.keyword.split()):]
    r = nlu.understand(' '.join(words))
    return [r.action, r.grasp] if r.action is not None else None


def miss_kind(reason):
    """Classify why the recogniser passed nothing on (for the diagnosis)."""
    if reason.startswith('not aligned'):
        return 'not aligned'
    if reason.startswith('low confidence'):
        return 'low confidence'
    if reason.startswith('not verified'):
        return 'not verified'
    if reason.startswith(('keyword not at the start', 'speech before')):
        return 'speech before the command'
    if reason.startswith('speech after'):
        return 'speech after the command'
    if reason.startswith('word drawn out'):
        return 'word drawn out'
    if reason.startswith('no keyword'):
        return 'no keyword'
    if reason.startswith('incomplete'):
        return 'partial hypothesis'
    if reason.startswith('nothing'):
        return 'nothing recognised'
    return 'other: ' + reason[:30]


def diagnosis(rows):
    """Print and return failure kinds and per-condition success (all in-grammar utterances)."""
    from collections import Counter
    kinds = Counter(o['kind'] for r in rows for o in r['utterances'])
    per_cond = {}
    for r in rows:
        for o in r['utterances']:
            noise = f"{o['noise'][0]} {o['noise'][1]} dB" if o['noise'] else 'clean'
            key = f"{o['voice']} {o['speed']} {noise}"
            ok, n = per_cond.get(key, (0, 0))
            per_cond[key] = (ok + (o['kind'] == 'success'), n + 1)
    print('outcomes: ' + ', '.join(f'{k} {v}' for k, v in kinds.most_common()))
    for key, (ok, n) in per_cond.items():
        print(f'   {key:32s} {100.0 * ok / n:5.1f}% success ({n})')
    return {'kinds': dict(kinds), 'per_condition_success_pct':
            {k: 100.0 * ok / n for k, (ok, n) in per_cond.items()}}


def table(rec, nlu, sentences, conditions, label, second=None, sweep=False, vsweep=False):
    rows = []
    for k, (sentence, expected) in enumerate(sentences):
        outs = [run_utterance(rec, nlu, sentence, expected, c, 1000 * k + i, second, sweep,
                              vsweep)
                for i, c in enumerate(conditions)]
        n = len(outs)
        text = nlu.understand(sentence)
        rows.append({
            'sentence': sentence, 'set': label, 'n': n,
            'success': 100.0 * sum(o['result'] == 'success' for o in outs) / n,
            'fail_speech': 100.0 * sum(o['result'] == 'fail_speech' for o in outs) / n,
            'fail_parse': 100.0 * sum(o['result'] == 'fail_parse' for o in outs) / n,
            'wrong_actions': sum(o['wrong_action'] for o in outs),
            'text_ok': (text.action, text.grasp) == expected,
            'utterances': outs})
        r = rows[-1]
        paper = ''
        if label == 'trained':
            paper = 'parse fail' if sentence in PAPER['parse_failures'] else 'in 80% mean'
        print(f"{sentence:40s} {r['success']:6.0f} {r['fail_speech']:6.0f} "
              f"{r['fail_parse']:6.0f} {r['wrong_actions']:6d}   {paper}", flush=True)
    return rows


def agreement_summary(rows, oog):
    """Figures when a command is acted on only if the second decoder understood the same."""
    def agreed(o):
        sec = o.get('second')
        return sec is not None and sec['understood'] is not None and \
            list(sec['understood']) == list(o.get('understood') or o.get('action') or [])

    out = {}
    for which in ('trained', 'untrained'):
        outs = [o for r in rows if r['set'] == which for o in r['utterances']]
        out[f'{which}_success_pct'] = 100.0 * sum(
            o['kind'] == 'success' and agreed(o) for o in outs) / len(outs)
    outs = [o for r in rows for o in r['utterances']]
    out['wrong_actions_in_grammar'] = sum(o['wrong_action'] and agreed(o) for o in outs)
    out['wrong_actions_before'] = sum(o['wrong_action'] for o in outs)
    out['right_rejected'] = sum(o['kind'] == 'success' and not agreed(o) for o in outs)
    out['oog_speech_actions'] = sum(1 for o in oog if o['action'] and agreed(o))
    audio = sum(o['audio_s'] for o in outs)
    decode = sum(o['decode_s'] + (o.get('second') or {}).get('decode_s', 0.0) for o in outs)
    out['speech_x_real_time'] = audio / decode
    return out


def rival_trade(rows, oog, thresholds=(0.05, 0.1, 0.15, 0.2, 0.25, 0.3)):
    """What rejecting (no retry) commands whose lattice rival is >= each threshold would do.

    Counted on the commands this run acted on or turned away for low confidence (their
    `rival`, SpeechResult.rival): right commands lost, wrong ones left, success per set.
    """
    def command(o):
        if o.get('low_confidence'):
            return o['low_confidence']
        return o['kind'] if o['kind'] in ('success', 'wrong action') else None

    out = []
    for th in thresholds:
        row = {'max_rival': th}
        for which in ('trained', 'untrained'):
            outs = [o for r in rows if r['set'] == which for o in r['utterances']]
            row[f'{which}_success_pct'] = 100.0 * sum(
                command(o) in ('success', 'right') and o['rival'] < th for o in outs) / len(outs)
        outs = [o for r in rows for o in r['utterances']]
        row['right_lost'] = sum(command(o) in ('success', 'right') and o['rival'] >= th
                                for o in outs)
        row['wrong_left'] = sum(command(o) in ('wrong action', 'wrong') and o['rival'] < th
                                for o in outs)
        row['oog_speech_actions'] = sum(1 for o in oog if (o['action'] or o['low_confidence'])
                                        and o['rival'] < th)
        out.append(row)
    return out


def plot_table1(data, path, xlabel, title, success_label='success'):
    """Draw the paper's Table 1 as bars: % success / fail-speech / fail-parse per sentence.

    `data` holds 'sentences' (rows with sentence, set, success, fail_speech, fail_parse) and
    'paper' (trained_success_mean); the bench and experiments/exp2_language.py both use it.
    """
    rows = data['sentences']
    if not rows:
        return
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(12, max(6.0, 0.22 * len(rows) + 1.5)))
    y = np.arange(len(rows))
    succ = [r['success'] for r in rows]
    speech = [r['fail_speech'] for r in rows]
    parse = [r['fail_parse'] for r in rows]
    ax.barh(y, succ, color='tab:green', label=success_label)
    ax.barh(y, speech, left=succ, color='tab:orange', label='fail: speech')
    ax.barh(y, parse, left=np.add(succ, speech), color='tab:red', label='fail: parse')
    ax.set_yticks(y, [('* ' if r['set'] == 'trained' else '') + r['sentence'] for r in rows],
                  fontsize=7)
    ax.invert_yaxis()
    ax.axvline(data['paper']['trained_success_mean'], color='k', ls='--', lw=1,
               label='paper: 80% mean success (trained)')
    ax.set_xlabel(xlabel)
    ax.set_title(title, fontsize=9)
    ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=7)
    save_figure(fig, path, dpi=90)


def plot(data, path):
    """The bench's Table 1 figure (docs/img/language_table1.png)."""
    s = data['summary']
    plot_table1(data, path,
                '% of 10 synthesised utterances (espeak-ng voices/speeds, +/- noise)',
                f"Speech + NLU per sentence (* = trained in the paper): trained "
                f"{s['trained_success_pct']:.0f}%, untrained {s['untrained_success_pct']:.0f}%"
                f" success")


def out_of_grammar(rec, nlu, conditions, second=None, phrases=None, seed=50000,
                   sweep=False, vsweep=False):
    """Decode OUT_OF_GRAMMAR (or `phrases`) in every condition (no action ever); one dict each.

    sweep: also record which KWS_THRESHOLDS the keyword spotter fires at (see kws_levels).
    """
    oog = []
    for i, spoken in enumerate(OUT_OF_GRAMMAR if phrases is None else phrases):
        for j, (voice, speed, noise) in enumerate(conditions):
            audio = synthesise(spoken, voice, speed)
            if noise:
                audio = add_noise(audio, noise[1], np.random.default_rng(seed + 100 * i + j),
                                  kind=noise[0])
            r_ = pick(rec, voice, speed)
            cpu0 = time.thread_time()
            heard = r_.recognize(audio)
            cpu = time.thread_time() - cpu0
            r = nlu.understand(heard.text) if heard.accepted else None
            action = (r.action, r.grasp) if r and r.action else None
            oog.append({'spoken': spoken, 'voice': voice, 'speed': speed, 'noise': noise,
                        'heard': heard.heard, 'unaligned': unaligned_command(r_, nlu, heard),
                        'low_confidence': unaligned_command(r_, nlu, heard, 'low confidence'),
                        'rival': heard.rival,
                        'accepted': heard.accepted, 'action': action,
                        'reason': heard.reason, 'audio_s': heard.audio_s, 'decode_cpu_s': cpu,
                        'keyword_s': r_.keyword_seconds() if heard.keyword else None,
                        'kws': kws_levels(r_, audio, heard) if sweep and action else None,
                        'verify': verify_score(r_, heard, vsweep and action is not None),
                        'unverified': unaligned_command(r_, nlu, heard, 'not verified'),
                        'second': second_opinion(r_, second, nlu, audio, action),
                        **tail_fields(heard), 'segments': path_segments(r_, heard)})
    return oog


def kws_levels(rec, audio, heard):
    """Return the KWS_THRESHOLDS at which the keyword spotter confirms the path's keyword.

    Called right after rec.recognize(audio) (its last decode is the accepted path's).
    """
    if not heard.keyword:
        return []
    return [th for th in KWS_THRESHOLDS if rec.keyword_fires(audio, threshold=th)]


def script_reading(rec, nlu, conditions, vsweep=False):
    """Decode the enrollment script (clean, each voice at its speed; other speech, no keyword).

    helper-28's finding (reading_actions): the shipped recogniser acts on some of these; with
    --kws-sweep each action also records the thresholds the keyword spotter confirms.
    """
    from amph_language.enrollment import load_script
    out = []
    for voice, speed in dict.fromkeys((v, s) for v, s, _ in conditions):
        r_ = pick(rec, voice, speed)
        for sentence in load_script():
            audio = synthesise(sentence, voice, speed)
            heard = r_.recognize(audio)
            r = nlu.understand(heard.text) if heard.accepted else None
            action = (r.action, r.grasp) if r and r.action else None
            out.append({'spoken': sentence, 'voice': voice, 'speed': speed, 'noise': None,
                        'heard': heard.heard, 'action': action,
                        'keyword_s': r_.keyword_seconds() if heard.keyword else None,
                        'kws': kws_levels(r_, audio, heard) if action else None,
                        'verify': verify_score(r_, heard, vsweep and action is not None),
                        'unverified': unaligned_command(r_, nlu, heard, 'not verified'),
                        **tail_fields(heard)})
    return out


def trade_row(rows, oog, other, reading, keep):
    """What acting only on utterances that `keep` accepts would leave of this run's actions.

    Counted, without retry: success per set, right commands lost, wrong ones left,
    out-of-grammar, other-speech (and clean other-speech) and enrollment-script actions left.
    """
    outs = [o for r in rows for o in r['utterances']]
    out = {}
    for which in ('trained', 'untrained'):
        sel = [o for r in rows if r['set'] == which for o in r['utterances']]
        out[f'{which}_success_pct'] = 100.0 * sum(
            o['kind'] == 'success' and keep(o) for o in sel) / len(sel)
    out['right_lost'] = sum(o['kind'] == 'success' and not keep(o) for o in outs)
    out['wrong_left'] = sum(o['kind'] == 'wrong action' and keep(o) for o in outs)
    out['oog_speech_actions'] = sum(1 for o in oog if o['action'] and keep(o))
    out['other_speech_actions'] = sum(1 for o in other if o['action'] and keep(o))
    out['other_speech_actions_clean'] = sum(1 for o in other if o['action'] and keep(o)
                                            and not o['noise'])
    out['reading_actions'] = sum(1 for o in reading if o['action'] and keep(o))
    return out


def verify_trade(rows, oog, other, reading=(), thresholds=VERIFY_THRESHOLDS):
    """What utterance verification at each threshold would leave (verify_threshold).

    Counted on what this run acted on (its commands' verification scores, --verify-sweep).
    """
    return [{'verify_threshold': th,
             **trade_row(rows, oog, other, reading,
                         lambda o, th=th: o.get('verify') is not None and o['verify'] >= th)}
            for th in thresholds]


def kws_trade(rows, oog, other, reading=()):
    """What confirming the keyword with the spotter at each threshold would leave.

    Counted on what this run acted on; the same for a longer minimum keyword (keyword_s >= t,
    the grammar path's keyword segment).
    """
    kws = [{'kws_threshold': th,
            **trade_row(rows, oog, other, reading,
                        lambda o, th=th: th in (o.get('kws') or ()))}
           for th in KWS_THRESHOLDS]
    dur = [{'min_keyword_s': t,
            **trade_row(rows, oog, other, reading,
                        lambda o, t=t: (o.get('keyword_s') or 0.0) >= t)}
           for t in (0.2, 0.3, 0.35, 0.4, 0.45)]
    return {'kws': kws, 'min_keyword_s': dur}


def baseline_summary(rows, oog):
    """The figures of an unadapted run that --enroll prints beside the enrolled one."""
    outs = [o for r in rows for o in r['utterances']]

    def pct(which):
        sel = [o for r in rows if r['set'] == which for o in r['utterances']]
        return 100.0 * sum(o['kind'] == 'success' for o in sel) / len(sel)

    audio_s = sum(o['audio_s'] for o in outs)
    cpu = sum(o['decode_cpu_s'] for o in outs)
    return {'trained_success_pct': pct('trained'), 'untrained_success_pct': pct('untrained'),
            'wrong_actions_in_grammar': sum(o['wrong_action'] for o in outs),
            'oog_speech_actions': sum(1 for o in oog if o['action']),
            'per_voice_success_pct': per_voice(rows),
            'speech_x_real_time_cpu': audio_s / cpu if cpu else None,
            'low_confidence_right_commands': sum(o.get('low_confidence') == 'right'
                                                 for o in outs)}


def named_options(options):
    """Return SpeechRecognizer options with the named values of --recognizer filled in.

    "heads": "voice" -> speech.VOICE_HEADS, "corrections": "voice" -> VOICE_CORRECTIONS.
    """
    options = dict(options)
    if options.get('heads') == 'voice':
        options['heads'] = VOICE_HEADS
    if options.get('corrections') == 'voice':
        options['corrections'] = VOICE_CORRECTIONS
    return options


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='3 utterances per sentence')
    ap.add_argument('--garbage', action='store_true',
                    help='let out-of-grammar filler words compete with the commands')
    ap.add_argument('--set', choices=('held-out', 'tuning'), default='held-out',
                    help='voices/speeds: held out (default) or those settings were tuned on')
    ap.add_argument('--agree', default=None, metavar='JSON',
                    help='also measure acting only when a second decoder with these options '
                         '(e.g. \'{"lw": 6.5, "wip": 0.65}\'; "dither" too) understands the '
                         'same command in the audio after the keyword; printed beside the '
                         'current recogniser (same utterances)')
    ap.add_argument('--recognizer', default='{}', metavar='JSON',
                    help='options of the recogniser under test, e.g. \'{"retry_empty": true}\','
                         ' \'{"pronunciations": "pronunciations.txt"}\', \'{"heads": "voice"}\''
                         ' (speech.VOICE_HEADS), \'{"corrections": "voice"}\' (speech.'
                         'VOICE_CORRECTIONS), \'{"accept": "nlu"}\' (act only on what the '
                         'NLU grounds), \'{"min_keyword_s": 0}\', \'{"max_rival": 0.15}\' '
                         '(deciding-word confidence), \'{"rival_retry": false}\': the '
                         'alternatives src/amph_language/README.md lists as measured')
    ap.add_argument('--enroll', nargs='?', const='{}', default=None, metavar='JSON',
                    help='enroll each voice first (the shipped enrollment script, '
                         'synthesised clean at the voice\'s speed -> its MLLR transform) and '
                         'decode its utterances with it; the same utterances unadapted are '
                         'the baseline, run and printed first. JSON: estimation options, '
                         'e.g. \'{"tau": 1.0}\', \'{"min_frames": 1e9}\' (bias only), '
                         '\'{"iterations": 1}\', \'{"silence": true}\'')
    ap.add_argument('--no-baseline', action='store_true',
                    help='with --enroll: skip the unadapted run (scratch runs; the baseline '
                         'is the same utterances decoded as without --enroll)')
    ap.add_argument('--kws-sweep', action='store_true',
                    help='for every command acted on, also run the keyword spotter at each of '
                         'speech.KWS_THRESHOLDS (option kws_threshold) and print what '
                         'confirming the keyword at each would leave (also for a longer '
                         'min_keyword_s); costs decoding time, so speed figures of such a run '
                         'exclude it')
    ap.add_argument('--verify-sweep', action='store_true',
                    help='for every command acted on, also compute its utterance-verification '
                         'score (SpeechRecognizer.verification_score; outside the timed '
                         'decode) and print what verify_threshold at each of '
                         'speech.VERIFY_THRESHOLDS would leave; decodes the enrollment script '
                         'too. Run it with --recognizer \'{"verify_threshold": null}\'')
    ap.add_argument('--rival-sweep', action='store_true',
                    help='also read the enrollment script and print what the open-vocabulary '
                         'rival (lm_rival) and the tail phone loop (tail_verify) at each of '
                         'RIVAL_THRESHOLDS would leave; run it with --recognizer '
                         '\'{"lm_rival": -1e9, "tail_verify": -1e9}\'')
    ap.add_argument('--edge-sweep', action='store_true',
                    help='also read the enrollment script and print what refusing commands '
                         'with speech before their keyword (max_lead_speech_s) or after their '
                         'last word (max_trail_speech_s) at each of speech.EDGE_THRESHOLDS '
                         'would leave; run it with both checks off (the default before)')
    ap.add_argument('--out', default=None,
                    help='JSON output (default out/bench/language.json, or language_tuning'
                         '.json with --set tuning)')
    args = ap.parse_args(argv)
    if args.out is None:
        name = 'language.json' if args.set == 'held-out' else 'language_tuning.json'
        if args.enroll:
            name = name.replace('.json', '_enroll.json')
        args.out = os.path.join(TOP, 'out', 'bench', name)
    conditions = CONDITIONS if args.set == 'held-out' else TUNING
    conditions = conditions[::4] if args.quick else conditions
    corpus = {e.text for e in load_corpus()}
    assert not corpus & {s for s, _ in UNTRAINED}, 'an untrained sentence is in the corpus'
    load_start = list(os.getloadavg())
    nlu = Understander()
    t0 = time.perf_counter()
    try:
        options = json.loads(args.recognizer)
        if not isinstance(options, dict):
            raise ValueError('not a JSON object')
    except ValueError as exc:
        ap.error(f'--recognizer: expected a JSON object of SpeechRecognizer options ({exc})')
    options = named_options(options)
    if options.get('accept') == 'nlu':          # act only on text the NLU grounds
        options['accept'] = lambda text: nlu.understand(text).action is not None
    rec = SpeechRecognizer(keyword='hand', garbage=GARBAGE if args.garbage else None,
                           **options)
    second = None
    if args.agree:
        second = SpeechRecognizer(keyword='', **json.loads(args.agree))
    load_s = time.perf_counter() - t0
    host = machine()
    print(f"machine: {host['processor']}, {host['cpus']} CPUs; "
          f'recogniser loaded in {load_s:.2f} s')
    header = f"{'sentence':40s} {'%succ':>6s} {'%spch':>6s} {'%pars':>6s} {'wrong':>6s}   paper"
    under, enrollment, baseline, reading = rec, None, None, None
    if args.enroll:
        import tempfile
        folder = tempfile.mkdtemp(prefix='amph_enroll_')
        how = json.loads(args.enroll)
        if how.get('min_frames') is not None:
            how['min_frames'] = int(float(how['min_frames']))
        enrolled = enroll_voices(conditions, options, folder, how)
        under = {k: r for k, (r, _) in enrolled.items()}
        reading = reading_actions(rec, nlu, enrolled)
        enrollment = [info for _, info in enrolled.values()]
        print(f"the enrollment reading itself (other speech, no keyword): "
              f"{len(reading['without'])} of {reading['utterances']} sentences acted "
              f"unadapted, {len(reading['with'])} with the voice's transform", flush=True)
        for key in ('without', 'with'):
            for o in reading[key]:
                print(f"   {key} transform: {o['spoken']!r} ({o['voice']} {o['speed']}) heard "
                      f"{o['heard']!r} -> {o['action']}")
        if not args.no_baseline:
            print(f'\nbaseline: the same utterances without enrollment\n{header}')
            base_rows = table(rec, nlu, TRAINED, conditions, 'trained', second)
            base_rows += table(rec, nlu, UNTRAINED, conditions, 'untrained', second)
            base_oog = out_of_grammar(rec, nlu, conditions, second)
            baseline = baseline_summary(base_rows, base_oog)
            baseline['per_condition_success_pct'] = diagnosis(base_rows)[
                'per_condition_success_pct']
        print('\nwith enrollment (each voice decoded with its own transform)')
    print(f'\n{header}')
    sweep, vsweep = args.kws_sweep, args.verify_sweep
    rows = table(under, nlu, TRAINED, conditions, 'trained', second, sweep, vsweep)
    print('-' * 80)
    rows += table(under, nlu, UNTRAINED, conditions, 'untrained', second, sweep, vsweep)

    print('-' * 80)
    diag = diagnosis(rows)

    def mean(key, which):
        vals = [r[key] for r in rows if r['set'] == which]
        return sum(vals) / len(vals)

    oog = out_of_grammar(under, nlu, conditions, second, sweep=sweep, vsweep=vsweep)
    oog_actions = [o for o in oog if o['action']]
    other = out_of_grammar(under, nlu, conditions, None, OTHER_SPEECH, 70000, sweep, vsweep)
    other_actions = [o for o in other if o['action']]
    oog_text = [nlu.understand(t) for t in OOG_TEXT]
    oog_text_actions = [r.text[:40] for r in oog_text if r.action is not None]

    # timing: NLU parse + grounding per utterance (text), speech real-time factor
    texts = [s for s, _ in TRAINED + UNTRAINED]
    times = []
    for _ in range(20):
        for t in texts:
            times.append(nlu.understand(t).runtime_ms)
    audio_s = sum(o['audio_s'] for r in rows for o in r['utterances'])
    decode_s = sum(o['decode_s'] for r in rows for o in r['utterances'])
    decode_cpu_s = sum(o['decode_cpu_s'] for r in rows for o in r['utterances'])
    summary = {
        'trained_success_pct': mean('success', 'trained'),
        'untrained_success_pct': mean('success', 'untrained'),
        'trained_fail_speech_pct': mean('fail_speech', 'trained'),
        'untrained_fail_speech_pct': mean('fail_speech', 'untrained'),
        'fail_parse_pct': (mean('fail_parse', 'trained') + mean('fail_parse', 'untrained')) / 2,
        'wrong_actions_in_grammar': sum(r['wrong_actions'] for r in rows),
        'utterances': sum(r['n'] for r in rows),
        'text_nlu_success_pct': 100.0 * sum(r['text_ok'] for r in rows) / len(rows),
        'oog_speech_utterances': len(oog), 'oog_speech_actions': len(oog_actions),
        'oog_speech_actions_clean': sum(1 for o in oog_actions if not o['noise']),
        'other_speech_utterances': len(other), 'other_speech_actions': len(other_actions),
        'other_speech_actions_clean': sum(1 for o in other_actions if not o['noise']),
        'other_speech_x_real_time_cpu': sum(o['audio_s'] for o in other) / max(
            1e-9, sum(o['decode_cpu_s'] for o in other)),
        'kws_threshold': rec.kws_threshold, 'min_keyword_s': rec.min_keyword_s,
        'oog_text_utterances': len(OOG_TEXT), 'oog_text_actions': len(oog_text_actions),
        'nlu_median_ms': statistics.median(times),
        'nlu_p95_ms': float(np.percentile(times, 95)),
        'speech_audio_s': audio_s, 'speech_decode_s': decode_s,
        'speech_x_real_time': audio_s / decode_s if decode_s else None,
        'speech_decode_cpu_s': decode_cpu_s,
        'speech_x_real_time_cpu': audio_s / decode_cpu_s if decode_cpu_s else None,
        'load_average_start': load_start, 'load_average_end': list(os.getloadavg()),
        # what the alignment check (SpeechRecognizer.aligns) turned away, same utterances
        'unaligned_right_commands': sum(o.get('unaligned') == 'right' for r in rows
                                        for o in r['utterances']),
        'unaligned_wrong_commands': sum(o.get('unaligned') == 'wrong' for r in rows
                                        for o in r['utterances']),
        'unaligned_oog_actions': sum(o['unaligned'] is not None for o in oog),
        # what the deciding-word confidence check (max_rival) turned away, same utterances
        'low_confidence_right_commands': sum(o.get('low_confidence') == 'right' for r in rows
                                             for o in r['utterances']),
        'low_confidence_wrong_commands': sum(o.get('low_confidence') == 'wrong' for r in rows
                                             for o in r['utterances']),
        'low_confidence_oog_actions': sum(o['low_confidence'] is not None for o in oog),
        'max_rival': rec.max_rival, 'rival_retry': rec.rival_retry,
        # what utterance verification (verify_threshold) turned away, same utterances
        'verify_threshold': rec.verify_threshold, 'verify_ds': rec.verify_ds,
        'unverified_right_commands': sum(o.get('unverified') == 'right' for r in rows
                                         for o in r['utterances']),
        'unverified_wrong_commands': sum(o.get('unverified') == 'wrong' for r in rows
                                         for o in r['utterances']),
        'unverified_oog_actions': sum(o['unverified'] is not None for o in oog),
        'unverified_other_speech_actions': sum(o['unverified'] is not None for o in other),
    }
    trade = rival_trade(rows, oog)
    print('-' * 80)
    print(f"trained   success {summary['trained_success_pct']:5.1f}%  "
          f"(paper {PAPER['trained_success_mean']:.0f}%, goal >= 98%)  "
          f"fail-speech {summary['trained_fail_speech_pct']:.1f}%")
    print(f"untrained success {summary['untrained_success_pct']:5.1f}%  (goal >= 95%)  "
          f"fail-speech {summary['untrained_fail_speech_pct']:.1f}%")
    print(f"fail-parse {summary['fail_parse_pct']:.1f}% (paper: the two compounds always failed "
          f"to parse); typed text understood: {summary['text_nlu_success_pct']:.0f}% of sentences")
    print(f"wrong actions: {summary['wrong_actions_in_grammar']} of {summary['utterances']} "
          f"in-grammar utterances; out-of-grammar speech {summary['oog_speech_actions']} of "
          f"{summary['oog_speech_utterances']} ({summary['oog_speech_actions_clean']} clean); "
          f"out-of-grammar text "
          f"{summary['oog_text_actions']} of {summary['oog_text_utterances']}  (goal 0)")
    for o in oog_actions:
        print(f"   out-of-grammar {o['spoken']!r} ({o['voice']} {o['speed']} {o['noise']}) heard "
              f"{o['heard']!r} -> {o['action']}")
    print(f"other speech (ordinary sentences, OTHER_SPEECH): {summary['other_speech_actions']} "
          f"of {summary['other_speech_utterances']} acted ("
          f"{summary['other_speech_actions_clean']} clean)  (goal 0)")
    for o in other_actions:
        print(f"   other speech {o['spoken']!r} ({o['voice']} {o['speed']} {o['noise']}) heard "
              f"{o['heard']!r} -> {o['action']}")
    rsweep, esweep = args.rival_sweep, args.edge_sweep
    script = (script_reading(under, nlu, conditions, vsweep)
              if sweep or vsweep or rsweep or esweep else [])
    if sweep or vsweep or rsweep or esweep:
        print(f"the enrollment script read as commands (clean, no keyword): "
              f"{sum(1 for o in script if o['action'])} of {len(script)} acted")
    kws = kws_trade(rows, oog, other, script) if sweep else None
    if kws is not None:
        print('confirming, without retry, what this run acted on (keyword spotter at '
              'threshold t / keyword segment >= t s):')
        for key in ('kws_threshold', 'min_keyword_s'):
            for t in kws['kws' if key == 'kws_threshold' else key]:
                print(f"   {key} {t[key]:<8g}: trained {t['trained_success_pct']:5.1f}%, "
                      f"untrained {t['untrained_success_pct']:5.1f}%, right lost "
                      f"{t['right_lost']}, wrong left {t['wrong_left']}, out-of-grammar "
                      f"{t['oog_speech_actions']}, other speech {t['other_speech_actions']}, "
                      f"enrollment script {t['reading_actions']}")
    rtrade = rival_sweep(rows, oog, other, script) if rsweep else None
    for key, trades in (rtrade or {}).items():
        print(f'acting, without retry, on what this run acted on when {key} >= t:')
        for t in trades:
            print(f"   {key} {t[key]:<5g}: trained {t['trained_success_pct']:5.1f}%, "
                  f"untrained {t['untrained_success_pct']:5.1f}%, right lost "
                  f"{t['right_lost']}, wrong left {t['wrong_left']}, out-of-grammar "
                  f"{t['oog_speech_actions']}, other speech {t['other_speech_actions']} "
                  f"({t['other_speech_actions_clean']} clean), enrollment script "
                  f"{t['reading_actions']}")
    etrade = edge_sweep(rows, oog, other, script, EDGE_COMBINED) if esweep else None
    if etrade is not None:
        print('acting, without retry, on what this run acted on when its seconds of speech '
              'before the keyword (lead_speech_s), in it (keyword_speech_s) and after the '
              'last word (trail_speech_s) are at most:')
        for t in etrade:
            limits = ', '.join(f'{k} <= {v:g}' for k, v in t['limits'].items())
            print(f"   {limits:58s}: trained {t['trained_success_pct']:5.1f}%, untrained "
                  f"{t['untrained_success_pct']:5.1f}%, right lost {t['right_lost']}, wrong "
                  f"left {t['wrong_left']}, out-of-grammar {t['oog_speech_actions']}, other "
                  f"speech {t['other_speech_actions']} ({t['other_speech_actions_clean']} "
                  f"clean), enrollment script {t['reading_actions']}")
    vtrade = verify_trade(rows, oog, other, script) if vsweep else None
    if vtrade is not None:
        print('verifying, without retry, what this run acted on (verification score >= t):')
        for t in vtrade:
            print(f"   verify_threshold {t['verify_threshold']:<5g}: trained "
                  f"{t['trained_success_pct']:5.1f}%, untrained {t['untrained_success_pct']:5.1f}"
                  f"%, right lost {t['right_lost']}, wrong left {t['wrong_left']}, "
                  f"out-of-grammar {t['oog_speech_actions']}, other speech "
                  f"{t['other_speech_actions']} ({t['other_speech_actions_clean']} clean), "
                  f"enrollment script {t['reading_actions']}")
    print(f"utterance verification (verify_threshold {rec.verify_threshold}) turned away: "
          f"{summary['unverified_right_commands']} right and "
          f"{summary['unverified_wrong_commands']} wrong in-grammar commands, "
          f"{summary['unverified_oog_actions']} out-of-grammar and "
          f"{summary['unverified_other_speech_actions']} other-speech actions")
    print(f"alignment check turned away: {summary['unaligned_right_commands']} right and "
          f"{summary['unaligned_wrong_commands']} wrong in-grammar commands, "
          f"{summary['unaligned_oog_actions']} out-of-grammar actions")
    print(f"deciding-word confidence check (max_rival {rec.max_rival}, retry "
          f"{rec.rival_retry}) turned away: {summary['low_confidence_right_commands']} right and "
          f"{summary['low_confidence_wrong_commands']} wrong in-grammar commands, "
          f"{summary['low_confidence_oog_actions']} out-of-grammar actions")
    print('rejecting, without retry, what this run acted on when its lattice rival >= t:')
    for t in trade:
        print(f"   t {t['max_rival']:4.2f}: trained {t['trained_success_pct']:5.1f}%, untrained "
              f"{t['untrained_success_pct']:5.1f}%, right lost {t['right_lost']}, wrong left "
              f"{t['wrong_left']}, out-of-grammar acted {t['oog_speech_actions']}")
    print(f"NLU parse+grounding median {summary['nlu_median_ms']:.3f} ms, p95 "
          f"{summary['nlu_p95_ms']:.3f} ms (paper {PAPER['nlu_runtime_s'] * 1e3:.0f} ms; "
          f"goal <= 1 ms)")
    print(f"speech decoding {summary['speech_x_real_time']:.1f}x faster than real time "
          f"({decode_s:.1f} s for {audio_s:.1f} s of audio; goal >= 10x); thread CPU time "
          f"{summary['speech_x_real_time_cpu']:.1f}x ({decode_cpu_s:.1f} s); load average "
          f"{load_start[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
    if baseline is not None:
        summary['per_voice_success_pct'] = per_voice(rows)
        b = baseline
        print('-' * 80)
        print('enrollment (same utterances; baseline = no transform):')
        print(f"   trained success {b['trained_success_pct']:5.1f}% -> "
              f"{summary['trained_success_pct']:5.1f}%, untrained "
              f"{b['untrained_success_pct']:5.1f}% -> {summary['untrained_success_pct']:5.1f}%"
              f", wrong actions {b['wrong_actions_in_grammar']} -> "
              f"{summary['wrong_actions_in_grammar']}, out-of-grammar acted "
              f"{b['oog_speech_actions']} -> {summary['oog_speech_actions']}, thread CPU x real "
              f"time {b['speech_x_real_time_cpu']:.1f} -> "
              f"{summary['speech_x_real_time_cpu']:.1f}")
        for key, pct in summary['per_voice_success_pct'].items():
            print(f"   {key:20s} {b['per_voice_success_pct'][key]:5.1f}% -> {pct:5.1f}% success")
    agree = None
    if second is not None:
        agree = agreement_summary(rows, oog)
        agree['options'] = json.loads(args.agree)
        print(f"acting only on agreement with a second decoder {args.agree}: trained "
              f"{agree['trained_success_pct']:.1f}%, untrained "
              f"{agree['untrained_success_pct']:.1f}% success, wrong actions "
              f"{agree['wrong_actions_in_grammar']} (before "
              f"{agree['wrong_actions_before']}), right ones rejected {agree['right_rejected']}, "
              f"out-of-grammar speech acted {agree['oog_speech_actions']}, "
              f"{agree['speech_x_real_time']:.1f}x real time")
    out = {'machine': machine(),
           'paper': PAPER, 'set': args.set, 'recognizer_options': json.loads(args.recognizer),
           'conditions': conditions, 'summary': summary,
           'diagnosis': diag, 'agreement': agree, 'rival_trade': trade,
           'enrollment': enrollment, 'baseline': baseline,
           'reading_actions': reading,
           'enroll_options': json.loads(args.enroll) if args.enroll else None,
           'kws_trade': kws, 'verify_trade': vtrade, 'rival_sweep': rtrade,
           'edge_sweep': etrade,
           'other_speech_actions': other_actions,
           'script_reading': script,
           'sentences': rows, 'out_of_grammar_speech': oog, 'other_speech': other,
           'out_of_grammar_text_actions': oog_text_actions}
    write_json(out, args.out)
    if not args.quick and args.set == 'held-out' and not options and not args.enroll:
        png = os.path.join(TOP, 'docs', 'img', 'language_table1.png')
        plot(out, png)
        print(f'wrote {png}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
