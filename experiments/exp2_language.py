"""The paper's experiment 2 (Table 1) through the running system: speech in, commands out.

    python experiments/exp2_language.py [--conditions 0,2] [--order voice]
        [--sets trained,untrained]

The real nodes run as processes (amph_control.bringup.Supervisor): speech_node (source
topic), nlu_node and hand_controller. This script synthesises each sentence of
bench/bench_language.py ("hand, <sentence>", espeak-ng through amph_language.synth, the
bench's voices/speeds/noise `CONDITIONS`), plays it as 16 kHz audio on /speech/audio
(std_msgs/Int16MultiArray, 0.1 s chunks, in real time as a microphone would (`--speedup`),
then the microphone keeps streaming quiet background noise (std 3 of 32768: with std >= 8
the recogniser's endpointer never closes an utterance and sentences merge), and watches
/speech/text, /nlu/result and /hand/command. Per utterance:

- success: the nlu node sent the sentence's command on /hand/command (action, grasp);
- wrong action: it sent another command;
- fail-parse: no command, and the recogniser heard exactly the sentence;
- fail-speech: nothing heard, or heard something else and no command.

The default is a reduced set: 2 conditions (en-us 160 wpm and en-us+f3 175 wpm, no noise)
x the 37 sentences (14 trained in the paper, 23 untrained), one voice's session after the
other (`--order interleaved` alternates the voices sentence by sentence). Prints the table,
writes out/bench/exp2_language.json and docs/img/exp2_language.png.
"""

import argparse
import os
import sys
import threading
import time

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(TOP, 'bench'))

from bench_language import (CONDITIONS, normalise, PAPER, plot_table1,  # noqa: E402
                            TRAINED, UNTRAINED)
from benchlib import machine, write_json  # noqa: E402

RATE = 16000
CHUNK = 1600
ROOM_NOISE = 3.0        # std of the quiet background (int16); >= 8 the endpointer never closes


def expected_command(expected):
    """(action, grasp) of bench_language -> (HandCommand action, grasp field)."""
    from amph_msgs.msg import HandCommand
    action, grasp = expected
    code = {'grasp': HandCommand.GRASP, 'open': HandCommand.OPEN, 'close': HandCommand.CLOSE,
            'stop': HandCommand.STOP, 'power_down': HandCommand.POWER_DOWN}[action]
    return code, grasp or ''


class Listener:
    """The probe: plays audio, records what the nodes said."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile
        from std_msgs.msg import Int16MultiArray, String

        from amph_msgs.msg import HandCommand, Understanding
        self.rclpy, self.Int16MultiArray = rclpy, Int16MultiArray
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = Node('exp2_listener', context=self.ctx)
        self.lock = threading.Lock()
        self.events = []          # (time, kind, payload)
        qos = QoSProfile(depth=50)
        self.audio_pub = self.node.create_publisher(Int16MultiArray, '/speech/audio', qos)
        self.node.create_subscription(String, '/speech/text',
                                      lambda m: self._add('heard', m.data), qos)
        self.node.create_subscription(
            Understanding, '/nlu/result',
            lambda m: self._add('nlu', (m.action, m.grasp, m.failure, m.failure_reason)), qos)
        self.node.create_subscription(
            HandCommand, '/hand/command',
            lambda m: self._add('command', (int(m.action), m.grasp, m.source)), qos)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _add(self, kind, payload):
        with self.lock:
            self.events.append((time.monotonic(), kind, payload))

    def since(self, t0):
        with self.lock:
            return [e for e in self.events if e[0] >= t0]

    def play(self, audio, speedup):
        period = CHUNK / RATE / speedup
        t_next = time.monotonic()
        for i in range(0, len(audio), CHUNK):
            msg = self.Int16MultiArray()
            msg.data = audio[i:i + CHUNK].astype(np.int16).tolist()
            self.audio_pub.publish(msg)
            t_next += period
            time.sleep(max(0.0, t_next - time.monotonic()))

    def room(self, seconds, speedup, rng, until=None):
        """Keep the microphone going: quiet room noise for `seconds` or until `until()`."""
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            self.play(np.round(rng.normal(0.0, ROOM_NOISE, CHUNK)), speedup)

    def close(self):
        self.executor.shutdown()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def utterance_audio(sentence, cond, seed, tail_s):
    from amph_language.speech import add_noise
    from amph_language.synth import synthesise
    voice, speed, noise = cond
    audio = synthesise('hand, ' + sentence, voice, speed)
    rng = np.random.default_rng(seed)
    if noise:
        audio = add_noise(audio, noise[1], rng, kind=noise[0])
    # quiet room noise after the sentence: the endpointer needs non-speech to close it
    tail = np.round(rng.normal(0.0, ROOM_NOISE, int(tail_s * RATE)))
    return (np.clip(np.concatenate([np.asarray(audio, dtype=float), tail]), -32768, 32767),
            len(audio))


def judge(sentence, expected, events):
    """Classify one utterance from the events after it was played."""
    want = expected_command(expected)
    heard = [p for _, k, p in events if k == 'heard']
    commands = [p for _, k, p in events if k == 'command' and p[2] != 'emg']
    nlu = [p for _, k, p in events if k == 'nlu']
    got = [(a, g) for a, g, _ in commands]
    out = {'heard': heard, 'commands': [list(c) for c in commands],
           'nlu_failures': [p[2:] for p in nlu if p[2]]}
    if want in got:
        out['result'] = 'success'
    elif not heard:
        out['result'] = 'fail_speech'
    elif not got and any(normalise(h) == normalise(sentence) for h in heard):
        out['result'] = 'fail_parse'
    else:
        out['result'] = 'fail_speech'
    out['wrong_action'] = any(c != want for c in got)
    return out


def run(args):
    from amph_common.testing import isolate_ros_domain, wait_until
    from amph_control.bringup import Supervisor
    from amph_control.system_plan import plan

    isolate_ros_domain()
    conditions = [CONDITIONS[int(i)] for i in args.conditions.split(',') if i.strip()]
    sets = [s.strip() for s in args.sets.split(',') if s.strip()]
    sentences = ([(s, e, 'trained') for s, e in TRAINED] if 'trained' in sets else []) + \
        ([(s, e, 'untrained') for s, e in UNTRAINED] if 'untrained' in sets else [])
    os.makedirs(os.path.dirname(args.log), exist_ok=True)
    log = open(args.log, 'w', encoding='utf-8')
    sup = Supervisor(plan('sim', only=['speech', 'nlu', 'hand_controller'], overrides={
        'speech': {'source': 'topic'}, 'hand_controller': {'startup_wait_s': 0.0}}), out=log)
    listener = Listener()
    t_begin = time.time()
    rows = []
    try:
        sup.start_all()
        node = listener.node
        if not wait_until(lambda: listener.audio_pub.get_subscription_count() >= 1
                          and node.count_publishers('/hand/command') >= 1
                          and node.count_subscribers('/hand/command') >= 2, 120.0):
            raise RuntimeError(f'the nodes did not come up (see {args.log})')
        # the speech node loads its recogniser after subscribing: a warm-up utterance
        warm, _ = utterance_audio('open hand', conditions[0], 0, args.tail)
        t0 = time.monotonic()
        listener.play(warm, args.speedup)
        room = np.random.default_rng(0)
        listener.room(60.0, args.speedup, room,
                      until=lambda: any(k == 'heard' for _, k, _ in listener.since(t0)))
        listener.room(args.quiet, args.speedup, room)
        outs = [[] for _ in sentences]
        if args.order == 'voice':         # one speaker's session after the other
            plan_ = [(i, k) for i in range(len(conditions)) for k in range(len(sentences))]
        else:                             # voices alternate, sentence by sentence
            plan_ = [(i, k) for k in range(len(sentences)) for i in range(len(conditions))]
        for i, k in plan_:
            sentence, expected, which = sentences[k]
            cond = conditions[i]
            audio, n_spoken = utterance_audio(sentence, cond, 1000 * k + i, args.tail)
            t0 = time.monotonic()
            listener.play(audio, args.speedup)
            t_end = t0 + n_spoken / RATE / args.speedup     # the sentence (+ pad) ended
            want = expected_command(expected)

            def settled():                    # the speech node heard it (or the NLU said)
                return bool(listener.since(t0))
            # the microphone keeps streaming while the nodes decide (as a live one does)
            listener.room(args.timeout, args.speedup, room, until=settled)
            listener.room(args.quiet, args.speedup, room)   # a (second) command comes now
            o = judge(sentence, expected, listener.since(t0))
            o.update({'voice': cond[0], 'speed': cond[1], 'noise': cond[2],
                      'audio_s': round(len(audio) / RATE, 2)})
            cmd_t = [t for t, kind, p in listener.since(t0)
                     if kind == 'command' and (p[0], p[1]) == want]
            o['command_after_audio_end_s'] = round(cmd_t[0] - t_end, 3) if cmd_t else None
            outs[k].append(o)
            print(f'  {cond[0]:>10} {cond[1]} {sentence!r}: {o["result"]}'
                  + (' (WRONG ACTION)' if o['wrong_action'] else '')
                  + (f' heard {o["heard"]}' if o['result'] != 'success' else ''), flush=True)
        print(f"{'sentence':40s} {'%succ':>6s} {'%spch':>6s} {'%pars':>6s} {'wrong':>6s}")
        for (sentence, expected, which), o_k in zip(sentences, outs):
            n = len(o_k)
            rows.append({'sentence': sentence, 'set': which, 'n': n,
                         'success': 100.0 * sum(o['result'] == 'success' for o in o_k) / n,
                         'fail_speech': 100.0 * sum(o['result'] == 'fail_speech'
                                                    for o in o_k) / n,
                         'fail_parse': 100.0 * sum(o['result'] == 'fail_parse' for o in o_k) / n,
                         'wrong_actions': sum(o['wrong_action'] for o in o_k),
                         'utterances': o_k})
            r = rows[-1]
            print(f"{('* ' if which == 'trained' else '') + sentence:40s} {r['success']:6.0f} "
                  f"{r['fail_speech']:6.0f} {r['fail_parse']:6.0f} {r['wrong_actions']:6d}",
                  flush=True)
    finally:
        listener.close()
        codes = sup.stop_all()
        log.close()

    def mean(key, which):
        vals = [r[key] for r in rows if r['set'] == which]
        return sum(vals) / len(vals) if vals else None
    lat = [o['command_after_audio_end_s'] for r in rows for o in r['utterances']
           if o['command_after_audio_end_s'] is not None]
    summary = {'trained_success_pct': mean('success', 'trained'),
               'untrained_success_pct': mean('success', 'untrained'),
               'trained_fail_speech_pct': mean('fail_speech', 'trained'),
               'untrained_fail_speech_pct': mean('fail_speech', 'untrained'),
               'trained_fail_parse_pct': mean('fail_parse', 'trained'),
               'untrained_fail_parse_pct': mean('fail_parse', 'untrained'),
               'wrong_actions': sum(r['wrong_actions'] for r in rows),
               'utterances': sum(r['n'] for r in rows),
               'command_after_audio_end_median_s': (float(np.median(lat)) if lat else None),
               'success_pct_by_voice': {
                   f'{c[0]} {c[1]}': 100.0 * float(np.mean(
                       [o['result'] == 'success' for r in rows for o in r['utterances']
                        if (o['voice'], o['speed']) == (c[0], c[1])])) for c in conditions}}
    return {'machine': machine(), 'how': __doc__.split('\n\n')[1].replace('\n', ' '),
            'conditions': conditions, 'speedup': args.speedup, 'order': args.order,
            'paper': PAPER,
            'summary': summary, 'sentences': rows, 'exit_codes': codes,
            'total_s': round(time.time() - t_begin, 1)}


def plot(data, path):
    """Table 1 through the running nodes (docs/img/exp2_language.png)."""
    s = data['summary']
    plot_table1(data, path,
                f"% of {len(data['conditions'])} utterances per sentence through speech_node -> "
                f"nlu_node -> /hand/command",
                f"Table 1 through the running nodes (* = trained in the paper): trained "
                f"{s['trained_success_pct'] or 0:.0f}%, untrained "
                f"{s['untrained_success_pct'] or 0:.0f}% success, "
                f"{s['wrong_actions']} wrong actions",
                success_label='success (right /hand/command)')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--conditions', default='0,2',
                        help='indices into bench_language.CONDITIONS (voice, wpm, noise)')
    parser.add_argument('--sets', default='trained,untrained')
    parser.add_argument('--speedup', type=float, default=1.0,
                        help='audio played this many times faster than real time (above 1 '
                        "the speech node's 10-message queue overflows while it decodes)")
    parser.add_argument('--order', choices=('voice', 'interleaved'), default='voice',
                        help='voice: each voice says every sentence in one session; '
                        'interleaved: voices alternate sentence by sentence')
    parser.add_argument('--tail', type=float, default=0.8, help='seconds of quiet after each')
    parser.add_argument('--timeout', type=float, default=4.0,
                        help='seconds after the audio to wait for the command')
    parser.add_argument('--quiet', type=float, default=0.6,
                        help='seconds more to catch a second (wrong) command')
    parser.add_argument('--out', default=os.path.join(TOP, 'out', 'bench', 'exp2_language.json'))
    parser.add_argument('--plot', default=os.path.join(TOP, 'docs', 'img', 'exp2_language.png'))
    parser.add_argument('--log', default=os.path.join(TOP, 'out', 'experiments', 'exp2',
                                                      'nodes.log'))
    args = parser.parse_args(argv)
    try:
        for i in args.conditions.split(','):
            CONDITIONS[int(i)]
    except (ValueError, IndexError):
        print(f'exp2: --conditions: indices 0..{len(CONDITIONS) - 1}', file=sys.stderr)
        return 2
    try:
        data = run(args)
    except RuntimeError as exc:
        print(f'exp2: {exc}', file=sys.stderr)
        return 1
    s = data['summary']
    print('-' * 70)
    print(f"trained success {s['trained_success_pct']}% (paper {PAPER['trained_success_mean']}%)"
          f", untrained {s['untrained_success_pct']}%; fail-parse trained "
          f"{s['trained_fail_parse_pct']}%; wrong actions {s['wrong_actions']} of "
          f"{s['utterances']}; command after the audio ended: median "
          f"{s['command_after_audio_end_median_s']} s; total {data['total_s']} s")
    write_json(data, args.out)
    if args.plot:
        plot(data, args.plot)
        print(f'wrote {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
