"""The paper's experiment 3 (adaptation to a new object) through the running system.

    python experiments/exp3_adaptation.py [--train out/render3/train] [--test out/render3/test]
        [--per-object N] [--test-per-object N] [--step 20] [--steps 6] [--rate 20]

The real nodes run as processes (amph_control.bringup.Supervisor, as `bringup` starts
them): camera_node reading a folder of rendered YCB views, classifier_node,
example_collector, dataset_recorder and trainer_node (empty dataset and model folders).
This script is only the wearer and the observer: it watches /camera/image_raw, recognises
each rendered view by its pixels, and labels it on /grasp/label (by the frame's stamp) with
the object's grasp, so the collector pairs label and frame, the recorder and the trainer
store the example. Then:

The default views are render_dataset's scene version 3 (out/render3: the stand's width drawn
per image, the object at least half in view and at most half hidden by the stand);
out/render2 and out/render hold versions 2 and 1. A training and a held-out folder whose
.complete markers name different versions are refused.

1. the six known objects' training views (render_dataset seed 1) are labelled, and
   /trainer/retrain FULL trains the first model;
2. banana views are labelled 20 at a time, each batch followed by /trainer/retrain ADAPT
   (newest 20) and then CONSOLIDATE (the consolidation the trainer node runs in the
   background after each ADAPT by default; asked for here, with the background one off, so
   that each model is scored whole before the next replaces it);
3. after the first model and after every adaptation and consolidation, the held-out views
   (seed 2) of all seven objects are played to the classifier node and its
   /grasp/prediction is scored: mean probability of the object's grasp and the
   correct-grasp rate, per object. A step's figures are its consolidated model's; its
   adapted model's are under 'adapted'.

Each model is waited for on /grasp/model and only predictions made by it are counted.
Prints a table, writes out/bench/exp3_adaptation.json and docs/img/exp3_adaptation.png.
"""

import argparse
import hashlib
import os
import shutil
import sys
import threading
import time

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(TOP, 'bench'))

from benchlib import machine, save_figure, write_json  # noqa: E402
NEW_OBJECT = '011_banana'


def digest(data):
    return hashlib.blake2b(bytes(data), digest_size=16).hexdigest()


def pick(folder, per_object, seed, only=None, skip=None):
    """[(path, object, rgb digest)] of a rendered set, `per_object` views of each object."""
    from amph_perception.vision.dataset import list_examples
    by_obj = {}
    for ex in list_examples(folder):
        obj = ex.object_name
        if not obj or (only and obj not in only) or (skip and obj in skip):
            continue
        by_obj.setdefault(obj, []).append(ex)
    rng = np.random.default_rng(seed)
    out = []
    for obj in sorted(by_obj):
        exs = by_obj[obj]
        idx = rng.permutation(len(exs))[:per_object] if per_object else range(len(exs))
        for i in idx:
            out.append((exs[i].png, obj, digest(exs[i].image().tobytes())))
    return out


def camera_folder(root, name, items, shuffle_seed=None):
    """A flat folder of symlinks in the order the camera should show them."""
    folder = os.path.join(root, name)
    os.makedirs(folder)
    order = list(range(len(items)))
    if shuffle_seed is not None:
        order = list(np.random.default_rng(shuffle_seed).permutation(len(items)))
    for k, i in enumerate(order):
        os.symlink(os.path.abspath(items[i][0]), os.path.join(folder, f'{k:05d}.png'))
    return folder


class Wearer:
    """The probe node: labels frames, calls the trainer, collects predictions and models."""

    def __init__(self, desired, label_delay_s=0.15):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import qos_profile_sensor_data, QoSProfile
        from sensor_msgs.msg import Image

        from amph_msgs.msg import GraspExample, GraspLabel, GraspModel, GraspPrediction
        from amph_msgs.srv import Retrain
        from amph_perception.trainer_node import MODEL_QOS
        self.rclpy, self.Retrain, self.GraspLabel = rclpy, Retrain, GraspLabel
        self.desired = desired
        self.label_delay_s = float(label_delay_s)
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = Node('exp3_wearer', context=self.ctx)
        self.lock = threading.Lock()
        self.by_stamp = {}           # image stamp ns -> digest
        self.to_label = {}           # digest -> grasp, for the views being labelled now
        self.sent = {}               # digest -> (time label sent, grasp), no example yet
        self.done = set()            # digests an example was received for
        self.examples = []           # (example stamp, image stamp) received
        self.predictions = {}        # (version, image stamp ns) -> posteriors
        self.models = []             # versions received on /grasp/model
        n = self.node
        n.create_subscription(Image, '/camera/image_raw', self._on_image,
                              qos_profile_sensor_data)
        n.create_subscription(GraspPrediction, '/grasp/prediction', self._on_prediction,
                              QoSProfile(depth=100))
        n.create_subscription(GraspExample, '/grasp/example', self._on_example,
                              QoSProfile(depth=100))
        n.create_subscription(GraspModel, '/grasp/model', self._on_model, MODEL_QOS)
        self.label_pub = n.create_publisher(GraspLabel, '/grasp/label', QoSProfile(depth=100))
        self.retrain = n.create_client(Retrain, '/trainer/retrain')
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.ctx)
        self.executor.add_node(n)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    @staticmethod
    def _ns(stamp):
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

    def _on_image(self, msg):
        d = digest(msg.data)
        ns = self._ns(msg.header.stamp)
        with self.lock:
            self.by_stamp[ns] = d
            grasp = self.to_label.pop(d, None)
            if grasp is None:
                return
            self.sent[d] = (time.monotonic(), grasp)
        label = self.GraspLabel(grasp=grasp, source='exp3', correction=False)
        label.header = msg.header                  # names this very frame
        # a moment later, as a wearer would: the collector has buffered the frame by then
        # (frames and labels travel on separate topics)
        threading.Timer(self.label_delay_s, self.label_pub.publish, args=(label,)).start()

    def _on_prediction(self, msg):
        # keyed by stamp: the frame itself may reach this node after its prediction
        with self.lock:
            self.predictions[(msg.model_version, self._ns(msg.header.stamp))] = \
                np.array(msg.posteriors)

    def predicted(self, version):
        """{digest: posteriors} of the frames `version` classified (the newest of each)."""
        with self.lock:
            return {self.by_stamp[ns]: post for (v, ns), post in sorted(self.predictions.items())
                    if v == version and ns in self.by_stamp}

    def _on_example(self, msg):
        with self.lock:
            self.examples.append((self._ns(msg.header.stamp),
                                  self._ns(msg.image.header.stamp)))
            d = self.by_stamp.get(self._ns(msg.image.header.stamp))
            if d is not None:
                self.sent.pop(d, None)
                self.done.add(d)

    def _on_model(self, msg):
        with self.lock:
            self.models.append(msg.version)

    def label(self, items):
        """Ask for these views to be labelled as the camera shows them."""
        with self.lock:
            for _, obj, d in items:
                self.to_label[d] = self.desired[obj]

    def pending(self, retry_s=3.0):
        """Views still to label; a label without an example after retry_s is sent again
        (the collector may have missed that frame: the camera shows it again)."""
        now = time.monotonic()
        with self.lock:
            for d, (t, grasp) in list(self.sent.items()):
                if now - t > retry_s:
                    del self.sent[d]
                    self.to_label[d] = grasp
            return len(self.to_label) + len(self.sent)

    def call_retrain(self, mode, newest=0, timeout=600.0):
        from amph_common.testing import wait_until
        if not self.retrain.wait_for_service(timeout_sec=60.0):
            raise RuntimeError('no /trainer/retrain service')
        req = self.Retrain.Request(mode=mode, newest=newest)
        future = self.retrain.call_async(req)
        if not wait_until(future.done, timeout, period=0.1):
            raise RuntimeError('/trainer/retrain did not answer')
        res = future.result()
        if not res.success:
            raise RuntimeError(f'retrain failed: {res.message}')
        return res

    def close(self):
        self.executor.shutdown()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


def count_pngs(folder):
    n = 0
    for _, _, files in os.walk(folder):
        n += sum(f.endswith('.png') and not f.startswith('.') for f in files)
    return n


def run(args):
    from amph_common import GRASPS
    from amph_common.testing import isolate_ros_domain, wait_until
    from amph_control.bringup import command_line, Supervisor
    from amph_control.system_plan import NodeEntry, plan
    from amph_perception.vision import PAPER_OBJECT_GRASPS

    isolate_ros_domain()
    work = os.path.abspath(args.work)
    if os.path.isdir(work):
        shutil.rmtree(work)
    os.makedirs(work)
    t_begin = time.time()
    base = pick(args.train, args.per_object, 1, skip={NEW_OBJECT})
    banana = pick(args.train, args.step * args.steps, 1, only={NEW_OBJECT})
    test = pick(args.test, args.test_per_object, 2)
    if len(banana) < args.step * args.steps:
        raise SystemExit(f'exp3: only {len(banana)} banana views in {args.train}')
    objects = sorted({o for _, o, _ in test})
    print(f'views: {len(base)} of six objects, {len(banana)} banana, {len(test)} held out '
          f'({", ".join(objects)})', flush=True)
    cam = {'base': camera_folder(work, 'cam_base', base, shuffle_seed=0),
           'banana': camera_folder(work, 'cam_banana', banana),
           'test': camera_folder(work, 'cam_test', test)}
    dirs = {k: os.path.join(work, k) for k in ('recorder', 'trainer_data', 'trainer_models')}
    entries = plan('sim', only=['classifier_node', 'example_collector', 'dataset_recorder',
                                'trainer_node'], overrides={
        'dataset_recorder': {'dataset_dir': dirs['recorder']},
        'trainer_node': {'dataset_dir': dirs['trainer_data'],
                         'models_dir': dirs['trainer_models'], 'holdout': 0.0,
                         'architecture': args.arch, 'adapt_newest': args.step,
                         'consolidate_after_adapt': False},
        'example_collector': {'buffer_frames': 120}})
    for k, folder in cam.items():
        entries.append(NodeEntry(f'camera_{k}', 'amph_perception', 'camera_node',
                                 parameters={'source': folder, 'rate': float(args.rate),
                                             'loop': True}))
    log = open(os.path.join(work, 'nodes.log'), 'w', encoding='utf-8')
    sup = Supervisor(entries, out=log, argv_for=command_line)
    wearer = Wearer(PAPER_OBJECT_GRASPS)
    result = {'machine': machine(), 'how': __doc__.split('\n\n')[2].replace('\n', ' '),
              'data': {'train': os.path.abspath(args.train), 'test': os.path.abspath(args.test),
                       'base_views': len(base), 'banana_views': len(banana),
                       'held_out_views': len(test), 'per_object': args.per_object,
                       'test_per_object': args.test_per_object, 'camera_fps': args.rate,
                       'scene_versions': getattr(args, 'scenes', None)},
              'architecture': args.arch, 'steps': [], 'timing_s': {}}
    try:
        for name in ('classifier_node', 'example_collector', 'dataset_recorder',
                     'trainer_node'):
            sup.start(name)
        node = wearer.node
        if not wait_until(lambda: wearer.label_pub.get_subscription_count() >= 1
                          and node.count_subscribers('/grasp/example') >= 3
                          and node.count_subscribers('/camera/image_raw') >= 3, 90.0):
            raise RuntimeError('the nodes did not come up (see nodes.log)')

        def show_and_label(kind, items, expect_total):
            t0 = time.time()
            wearer.label(items)
            sup.start(f'camera_{kind}')
            ok = wait_until(lambda: wearer.pending() == 0, 60.0 + 3.0 * len(items) / args.rate,
                            period=0.2)
            sup.procs[f'camera_{kind}'].terminate()
            sup.procs[f'camera_{kind}'].wait(10)
            if not ok:
                raise RuntimeError(f'{wearer.pending()} {kind} views never labelled')
            # every example stored by the trainer (and the recorder) before training
            if not wait_until(lambda: count_pngs(dirs['trainer_data']) >= expect_total
                              and count_pngs(dirs['recorder']) >= expect_total, 60.0, 0.2):
                raise RuntimeError(f'trainer has {count_pngs(dirs["trainer_data"])} of '
                                   f'{expect_total} examples')
            return time.time() - t0

        def evaluate(version):
            t0 = time.time()
            if not wait_until(lambda: version in wearer.models, 60.0, 0.1):
                raise RuntimeError(f'model {version} never arrived on /grasp/model')
            sup.start('camera_test')
            digests = {d for _, _, d in test}
            # the camera loops over the held-out views: a frame dropped on the way (best
            # effort) is shown again on the next pass
            wait_until(lambda: digests <= set(wearer.predicted(version)),
                       30.0 + 3.0 * len(test) / args.rate, 0.2)
            sup.procs['camera_test'].terminate()
            sup.procs['camera_test'].wait(10)
            got = wearer.predicted(version)
            per = {}
            for obj in objects:
                g = GRASPS.index(PAPER_OBJECT_GRASPS[obj])
                post = [got[d] for _, o, d in test if o == obj and d in got]
                views = sum(o == obj for _, o, _ in test)
                per[obj] = {'p_desired': float(np.mean([p[g] for p in post])) if post
                            else None,
                            'correct': float(np.mean([p.argmax() == g for p in post]))
                            if post else None,
                            'n': len(post), 'missed': views - len(post)}
            return per, time.time() - t0

        total = len(base)
        result['timing_s']['label_six_objects'] = round(
            show_and_label('base', base, total), 1)
        res = wearer.call_retrain(wearer.Retrain.Request.FULL)
        print(f'FULL: {res.version} in {res.duration_s:.1f} s: {res.message}', flush=True)
        result['timing_s']['full_retrain'] = round(res.duration_s, 1)
        per, t_eval = evaluate(res.version)
        result['steps'].append({'new_examples': 0, 'version': res.version, 'objects': per,
                                'train_s': round(res.duration_s, 2), 'eval_s': round(t_eval, 1)})
        print_step(result['steps'][-1])
        for k in range(args.steps):
            chunk = banana[k * args.step:(k + 1) * args.step]
            total += len(chunk)
            t_label = show_and_label('banana', chunk, total)
            res = wearer.call_retrain(wearer.Retrain.Request.ADAPT, newest=args.step)
            adapted, t_adapted = evaluate(res.version)
            cons = wearer.call_retrain(wearer.Retrain.Request.CONSOLIDATE)
            per, t_eval = evaluate(cons.version)
            result['steps'].append({'new_examples': (k + 1) * args.step, 'version': cons.version,
                                    'objects': per, 'train_s': round(res.duration_s, 2),
                                    'consolidate_s': round(cons.duration_s, 2),
                                    'adapted': {'version': res.version, 'objects': adapted,
                                                'eval_s': round(t_adapted, 1)},
                                    'label_s': round(t_label, 1), 'eval_s': round(t_eval, 1)})
            print_step(result['steps'][-1])
        with wearer.lock:
            keys = list(wearer.examples)
        from amph_perception.vision.dataset import example_key, list_examples
        stored = [example_key(e.meta) for e in list_examples(dirs['recorder'])]
        result['examples'] = {'labels_sent': total, 'published': len(keys),
                              'recorder_stored': len(stored),
                              'recorder_missing': len(set(keys) - set(stored)),
                              'recorder_duplicates': len(stored) - len(set(stored)),
                              'trainer_stored': count_pngs(dirs['trainer_data'])}
        result['models_seen'] = list(wearer.models)
    finally:
        wearer.close()
        result['exit_codes'] = sup.stop_all()
        log.close()
    result['timing_s']['total'] = round(time.time() - t_begin, 1)
    return result


def fmt(value):
    return '   -' if value is None else f'{value:.2f}'


def print_step(step):
    cells = ' '.join(f'{o[4:12]} {fmt(v["correct"])}/{fmt(v["p_desired"])}'
                     for o, v in sorted(step['objects'].items()))
    print(f'+{step["new_examples"]:3d} banana ({step["version"]}): {cells}', flush=True)


def print_table(result):
    steps = result['steps']
    objs = sorted(steps[0]['objects'])
    print('\nExperiment 3 through the running system: correct-grasp rate / mean p(desired '
          'grasp) on held-out views')
    print(f'{"banana examples":>16} ' + ' '.join(f'{o[:15]:>15}' for o in objs))
    for s in steps:
        print(f'{s["new_examples"]:>16} ' + ' '.join(
            f'{fmt(s["objects"][o]["correct"]):>7}/{fmt(s["objects"][o]["p_desired"]):<7}'
            for o in objs))
    print('train s per step:', [s['train_s'] for s in steps])
    print('examples:', result.get('examples'))
    print('timing s:', result['timing_s'])


def plot(result, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    steps = result['steps']
    x = [s['new_examples'] for s in steps]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for obj in sorted(steps[0]['objects']):
        style = dict(lw=2.5, color='k') if obj == NEW_OBJECT else dict(lw=1)
        for ax, key in zip(axes, ('p_desired', 'correct')):
            ax.plot(x, [s['objects'][obj][key] for s in steps], marker='o', ms=3,
                    label=obj, **style)
    axes[0].set_ylabel('mean p(desired grasp), held-out views')
    axes[1].set_ylabel('correct-grasp rate, held-out views')
    for ax in axes:
        ax.set_xlabel(f'{NEW_OBJECT} examples (ADAPT every {x[1] - x[0] if len(x) > 1 else 20})')
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, loc='lower right')
    fig.suptitle('Experiment 3 through the running nodes (camera -> collector -> recorder/'
                 'trainer -> classifier)', fontsize=9)
    save_figure(fig, path, dpi=110)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--train', default=os.path.join(TOP, 'out', 'render3', 'train'),
                        help='render_dataset --seed 1 output (DIR/<grasp>/<id>.png + .json)')
    parser.add_argument('--test', default=os.path.join(TOP, 'out', 'render3', 'test'),
                        help='render_dataset --seed 2 output (held-out views)')
    parser.add_argument('--per-object', type=int, default=120,
                        help='training views of each of the six objects (0 = all)')
    parser.add_argument('--test-per-object', type=int, default=40,
                        help='held-out views of each object (0 = all)')
    parser.add_argument('--step', type=int, default=20, help='banana examples per ADAPT')
    parser.add_argument('--steps', type=int, default=6, help='number of ADAPT steps')
    parser.add_argument('--rate', type=float, default=20.0, help='camera frames per second')
    parser.add_argument('--arch', default='cnn', choices=('cnn', 'paper_mlp'))
    parser.add_argument('--work', default=os.path.join(TOP, 'out', 'experiments', 'exp3'),
                        help='scratch folder (camera folders, datasets, node logs)')
    parser.add_argument('--out', default=os.path.join(TOP, 'out', 'bench',
                                                      'exp3_adaptation.json'))
    parser.add_argument('--plot', default=os.path.join(TOP, 'docs', 'img',
                                                       'exp3_adaptation.png'))
    args = parser.parse_args(argv)
    for folder in (args.train, args.test):
        if not os.path.isdir(folder):
            print(f'exp3: no rendered views in {folder} (make bench renders them: '
                  f'ros2 run amph_sim render_dataset --seed 1/2 --out DIR)', file=sys.stderr)
            return 1
    from amph_sim.dataset import folder_version
    versions = [folder_version(folder) for folder in (args.train, args.test)]
    if None not in versions and versions[0] != versions[1]:
        print(f'exp3: {args.train} is scene version {versions[0]} but {args.test} is '
              f'version {versions[1]}; render both with the same --scenes', file=sys.stderr)
        return 1
    args.scenes = versions
    try:
        result = run(args)
    except RuntimeError as exc:
        print(f'exp3: {exc}', file=sys.stderr)
        return 1
    print_table(result)
    write_json(result, args.out)
    if args.plot:
        plot(result, args.plot)
        print(f'wrote {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
