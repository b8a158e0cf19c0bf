"""Speech decoding speed, two recogniser settings interleaved on the same audio.

The full language benchmark (bench_language.py) times decoding while it runs everything else
and beside other runs; this one only decodes: commands and everyday sentences of
bench_language (keyword first) in the first held-out conditions, each utterance decoded by
both settings in turn (order swapped on the second pass), thread CPU per setting.

    python bench/bench_speech_speed.py      # the shipped recogniser against verify_threshold None
    python bench/bench_speech_speed.py --a '{}' --b '{"kws_threshold": null}'

Writes out/bench/speech_speed.json.
"""

import argparse
import json
import os
import time

import numpy as np

from amph_language.speech import add_noise, RATE, SpeechRecognizer
from amph_language.synth import synthesise
import bench_language
from benchlib import machine, write_json

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMMANDS = ('perform a spherical grasp', 'open hand', 'do a hook grasp', 'close fingers',
            'perform a three finger grasp', 'no, a pinch grasp', 'stop hand',
            'do a lateral grasp')


def utterances(conditions, other):
    """Yield int16 audio of every command and `other` everyday sentences per condition."""
    sentences = ['hand, ' + s for s in COMMANDS] + list(bench_language.OTHER_SPEECH[:other])
    for voice, speed, noise in conditions:
        for text in sentences:
            audio = synthesise(text, voice=voice, speed=speed)
            if noise:
                audio = add_noise(audio, noise[1], np.random.default_rng(0), kind=noise[0])
            yield text, audio


def main(argv=None):
    """Decode every utterance with both settings; print and write the real-time factors."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--a', default='{}', metavar='JSON',
                    help='SpeechRecognizer options of setting A (default: as shipped)')
    ap.add_argument('--b', default='{"verify_threshold": null}', metavar='JSON',
                    help='SpeechRecognizer options of setting B')
    ap.add_argument('--conditions', type=int, default=6,
                    help='the first N of bench_language.CONDITIONS')
    ap.add_argument('--other', type=int, default=8, help='everyday sentences per condition')
    ap.add_argument('--out', default=os.path.join(TOP, 'out', 'bench', 'speech_speed.json'))
    args = ap.parse_args(argv)
    info = machine()
    options = {'a': json.loads(args.a), 'b': json.loads(args.b)}
    recognisers = {k: SpeechRecognizer(**bench_language.named_options(v))
                   for k, v in options.items()}
    audio = list(utterances(bench_language.CONDITIONS[:args.conditions], args.other))
    seconds = 2 * sum(len(a) for _, a in audio) / RATE
    cpu = dict.fromkeys(recognisers, 0.0)
    acted = dict.fromkeys(recognisers, 0)
    for rep, order in enumerate((('a', 'b'), ('b', 'a'))):
        for _, samples in audio:
            for key in order:
                start = time.thread_time()
                heard = recognisers[key].recognize(samples)
                cpu[key] += time.thread_time() - start
                acted[key] += int(rep == 0 and heard.accepted)
    info['load_average_1min_end'] = round(os.getloadavg()[0], 2)
    rows = {k: dict(options=options[k], real_time_factor=round(seconds / cpu[k], 2),
                    cpu_s=round(cpu[k], 2), accepted=acted[k]) for k in recognisers}
    for key, row in rows.items():
        print(f'{key} {json.dumps(row["options"])}: {row["real_time_factor"]}x real time '
              f'(thread CPU {row["cpu_s"]} s for {seconds:.0f} s of audio), accepted '
              f'{row["accepted"]} of {len(audio)}')
    write_json(dict(machine=info, utterances=len(audio), audio_s=round(seconds, 1),
                    settings=rows), args.out)


if __name__ == '__main__':
    main()
