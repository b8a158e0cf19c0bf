"""EMG benchmark: accuracies, per-window cost, decision delay; writes out/bench/emg.json.

    python bench/bench_emg.py [--data DIR] [--no-ros]

1. Window accuracy (emg_eval protocol) of the default model and, for scale, of plain LDA
   on Hudgins features (MAV, ZC, SSC, WL).
2. Feature extraction + classification time per 200 ms window (goal <= 0.5 ms).
3. Decision delay from a gesture's onset in a replayed stream (held-out repetition) to
   the first correct decision (goal median <= 100 ms): through the streaming decoder fed
   in 25 ms chunks (arrival of the chunk that completes the deciding window), and end to
   end through the real emg_source and gesture nodes (arrival of the first correct
   /emg/gesture), unless --no-ros.
"""

import argparse
import os
import statistics
import sys
import threading
import time

import numpy as np

from amph_perception.emg import features as F
from amph_perception.emg.classifier import GestureModel
from amph_perception.emg.dataset import default_data_dir, load_recordings
from amph_perception.emg.evaluate import evaluate
from amph_perception.emg.sources import ReplaySource
from amph_perception.emg.stream import StreamDecoder
from benchlib import machine, save_figure, write_json

ACTIVE = ('fist', 'spread', 'wave_in', 'wave_out')
GESTURES = ('rest',) + ACTIVE


def train(recs, reps, **config):
    data = {}
    for (rep, g), d in recs.items():
        if rep in reps:
            data.setdefault(g, []).append(d)
    return GestureModel(**config).fit(data)


def window_cost(model, recs, n=3000):
    rng = np.random.default_rng(0)
    keys = list(recs)
    wins = []
    for _ in range(n):
        d = recs[keys[rng.integers(len(keys))]]
        s = rng.integers(0, len(d) - model.window)
        wins.append(d[s:s + model.window])
    for w in wins[:50]:
        model.classify_window(w)               # warm-up
    times = []
    for w in wins:
        t = time.perf_counter()
        model.classify_window(w)
        times.append(time.perf_counter() - t)
    feat_t = []
    for w in wins[:1000]:
        t = time.perf_counter()
        F.extract((w @ model.mixing).T[None], model.features, model.thresholds)
        feat_t.append(time.perf_counter() - t)
    return {'median_ms': 1e3 * statistics.median(times),
            'p99_ms': 1e3 * float(np.percentile(times, 99)),
            'features_median_ms': 1e3 * statistics.median(feat_t)}


def script_for(seed, n=40, hold_s=1.0):
    """Alternate rest and gestures; rest lengths jitter in 5 ms steps (onsets off the grid)."""
    rng = np.random.default_rng(seed)
    parts = []
    for i in range(n):
        parts.append(f'rest:{0.8 + 0.005 * int(rng.integers(0, 40)):.3f}')
        parts.append(f'{ACTIVE[i % 4]}:{hold_s}')
    return ','.join(parts)


def decoder_delays(model, data_dir, rep, chunk=5, script=None):
    """Delay (s) of every active onset of a replayed script through StreamDecoder."""
    src = ReplaySource(data_dir, script or script_for(0), repetition=rep, loop=False)
    rate = src.sample_rate_hz
    dec = StreamDecoder(model)
    decisions = []
    samples = src.samples
    for i in range(0, len(samples), chunk):
        block = samples[i:i + chunk]
        arrival = (i + len(block)) / rate                # chunk complete at its last sample
        for d in dec.push(i, i / rate, block, arrival=arrival):
            decisions.append((arrival, d.gesture))
    return onset_delays(src.onsets, len(samples), rate, decisions)


def onset_delays(onsets, total, rate, decisions):
    out = []
    bounds = [s for s, _ in onsets[1:]] + [total]
    for (start, g), end in zip(onsets, bounds):
        if g == 'rest':
            continue
        t0, t1 = start / rate, end / rate
        hit = [t for t, name in decisions if t0 <= t < t1 and name == g]
        out.append({'gesture': g, 'delay_s': (hit[0] - t0) if hit else None})
    return out


def summarise(delays):
    vals = [d['delay_s'] for d in delays if d['delay_s'] is not None]
    return {'onsets': len(delays), 'missed': sum(d['delay_s'] is None for d in delays),
            'median_ms': 1e3 * statistics.median(vals) if vals else None,
            'p90_ms': 1e3 * float(np.percentile(vals, 90)) if vals else None,
            'max_ms': 1e3 * max(vals) if vals else None}


def ros_delays(data_dir, rep, script, train_reps):
    """Run emg_source + gesture node in real time; delay to the first correct /emg/gesture."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile
    from amph_msgs.msg import Gesture
    from amph_common.testing import isolate_ros_domain
    from amph_perception.emg_source_node import EmgSourceNode
    from amph_perception.gesture_node import GestureNode

    isolate_ros_domain()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = MultiThreadedExecutor(num_threads=4, context=ctx)
    got = []
    listener = Node('bench_listener', context=ctx)
    listener.create_subscription(
        Gesture, '/emg/gesture',
        lambda m: got.append((listener.get_clock().now().nanoseconds * 1e-9, m.name,
                              m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)),
        QoSProfile(depth=10))
    gnode = GestureNode(context=ctx, parameter_overrides=[
        Parameter('train_data', value=data_dir),
        Parameter('train_repetitions', value=','.join(map(str, train_reps)))])
    for n in (listener, gnode):
        ex.add_node(n)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    time.sleep(1.0)
    src_node = EmgSourceNode(context=ctx, parameter_overrides=[
        Parameter('source', value='replay'), Parameter('repetition', value=rep),
        Parameter('loop', value=False), Parameter('script', value=script),
        Parameter('data_dir', value=data_dir)])
    ex.add_node(src_node)
    src = src_node.source
    deadline = time.monotonic() + len(src.samples) / src.sample_rate_hz + 10.0
    while not src.finished and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(0.5)
    t0 = src_node._t0_stamp * 1e-9
    decisions = [(t - t0, name) for t, name, _ in got]
    # receipt of /emg/gesture after the last sample of its window was due (ideal: one
    # sample period, 5 ms): what the nodes and the middleware add to the decoder's delay
    latency = [t - stamp for t, _, stamp in got]
    # on-change topic: a gesture already current at an onset counts from the onset
    delays = onset_delays(src.onsets, len(src.samples), src.sample_rate_hz,
                          expand_changes(decisions, src.onsets, src.sample_rate_hz))
    ex.shutdown()
    for n in (listener, gnode, src_node):
        n.destroy_node()
    rclpy.shutdown(context=ctx)
    return delays, latency


def expand_changes(decisions, onsets, rate):
    """Treat the gesture in force at an onset as decided then (a change list -> events)."""
    out = list(decisions)
    for start, _ in onsets:
        t = start / rate
        before = [name for tt, name in decisions if tt < t]
        if before:
            out.append((t, before[-1]))
    return sorted(out)


def plot(recs, result, path):
    """Channel patterns before/after re-alignment and the accuracies, as one PNG."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from amph_perception.emg import align
    model = train(recs, {0, 1, 2})
    model.realign({'fist': recs[(3, 'fist')][:150]})
    fig, axes = plt.subplots(1, 5, figsize=(15, 3.2))
    ch = np.arange(8)
    for ax, g in zip(axes[:4], ACTIVE):
        ax.plot(ch, model.patterns[g], 'k-o', label='reps 0-2 (model)')
        ax.plot(ch, align.log_pattern(recs[(3, g)]), 'r--s', label='rep 3 as worn')
        ax.plot(ch, align.log_pattern(recs[(3, g)] @ model.mixing), 'b-^',
                label='rep 3 re-aligned (from fist)')
        ax.set_title(g)
        ax.set_xlabel('electrode')
        ax.set_xticks(ch)
    axes[0].set_ylabel('log MAV')
    axes[0].legend(fontsize=7, loc='upper right')
    acc = result['accuracy']
    names = ['per_repetition', 'realigned', 'recalibrated']
    reps = list(acc['per_repetition'])
    width = 0.27
    for i, n in enumerate(names):
        axes[4].bar(np.arange(len(reps)) + (i - 1) * width,
                    [acc[n][r] for r in reps], width, label=n)
    axes[4].set_xticks(np.arange(len(reps)))
    axes[4].set_xticklabels([f'rep {r}' for r in reps])
    axes[4].set_ylim(0, 1.3)
    axes[4].set_title('window accuracy (held out)')
    axes[4].legend(fontsize=6, loc='upper center', ncol=3)
    save_figure(fig, path, dpi=80)


def main(argv=None):
    """Run everything, print a table, write out/bench/emg.json."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--data', default=default_data_dir())
    ap.add_argument('--no-ros', action='store_true', help='skip the end-to-end node run')
    ap.add_argument('--out', default=os.path.join('out', 'bench', 'emg.json'))
    ap.add_argument('--plot', default='', help='also draw the figure to this PNG '
                    '(docs/img/emg_realign.png)')
    args = ap.parse_args(argv)
    recs = load_recordings(args.data)
    result = {'machine': machine()}

    t = time.perf_counter()
    result['accuracy'] = evaluate(recs, calibration_gesture='fist')
    result['accuracy_eval_s'] = time.perf_counter() - t
    result['baseline_hudgins'] = evaluate(recs, {'features': F.HUDGINS},
                                          calibration_gesture='fist', all_gestures=False)

    # for scale: whole-electrode rotation only (no reversal), as in the baseline
    from amph_perception.emg.dataset import split_quarter
    rot = {}
    for feats in (F.HUDGINS, None):
        key = 'hudgins' if feats else 'default'
        mdl = train(recs, {0, 1, 2}, **({'features': feats} if feats else {}))
        score = {g: split_quarter(recs[(3, g)])[1] for g in GESTURES}
        rot[key] = {}
        for g in ACTIVE:
            mdl.realign({g: split_quarter(recs[(3, g)])[0]}, allow_flip=False)
            rot[key][g] = mdl.accuracy(score)
    result['rep3_rotation_only_realigned'] = rot

    model = train(recs, {0, 1, 2})
    base = train(recs, {0, 1, 2}, features=F.HUDGINS)
    slow = model.copy()
    slow._coef = None                             # baseline: sklearn's predict_proba
    result['window_cost'] = {'default': window_cost(model, recs),
                             'hudgins_mav': window_cost(base, recs),
                             'default_sklearn_predict_proba': window_cost(slow, recs)}

    delay = {}
    for inc, reject in ((10, 0.0), (5, 0.6)):          # classifier default; node default
        name = f'increment_{inc * 5}ms_reject_{reject:g}'
        m0 = train(recs, {1, 2, 3}, increment=inc, reject_threshold=reject)
        delay[f'rep0_decoder_{name}'] = summarise(decoder_delays(m0, args.data, 0))
        m3 = train(recs, {0, 1, 2}, increment=inc, reject_threshold=reject)
        m3.realign({'fist': recs[(3, 'fist')][:150]})
        delay[f'rep3_realigned_decoder_{name}'] = summarise(decoder_delays(m3, args.data, 3))
    if not args.no_ros:
        script = script_for(1, n=24)
        delays, latency = ros_delays(args.data, 0, script, (1, 2, 3))
        delay['rep0_ros_end_to_end_node_defaults'] = summarise(delays)
        delay['rep0_ros_end_to_end_node_defaults']['gesture_latency_median_ms'] = \
            1e3 * statistics.median(latency)
    result['decision_delay'] = delay

    acc = result['accuracy']
    print(f'machine: {result["machine"]}')
    print(f'{"rep":>4} {"per_rep":>8} {"recal":>8} {"realign":>8} {"hudgins":>8}')
    hud = result['baseline_hudgins']['per_repetition']
    for rep in acc['per_repetition']:
        print(f'{rep:>4} {acc["per_repetition"][rep]:8.3f} {acc["recalibrated"][rep]:8.3f} '
              f'{acc["realigned"][rep]:8.3f} {hud[rep]:8.3f}')
    print('realigned rep 3 by calibration gesture:',
          {g: round(v, 3) for g, v in acc['realigned_by_gesture']['3'].items()})
    print('rep 3 re-aligned by rotation only (no reversal):',
          {k: {g: round(a, 3) for g, a in v.items()} for k, v in rot.items()})
    for k, v in result['window_cost'].items():
        print(f'window cost {k}: median {v["median_ms"]:.3f} ms, p99 {v["p99_ms"]:.3f} ms')
    for k, v in delay.items():
        print(f'delay {k}: median {v["median_ms"]:.0f} ms, p90 {v["p90_ms"]:.0f} ms, '
              f'missed {v["missed"]}/{v["onsets"]}')
    if args.plot:
        plot(recs, result, args.plot)
        print(f'wrote {args.plot}')
    write_json(result, args.out, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
