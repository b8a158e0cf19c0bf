"""Fast adaptation as the wearer waits for it: /trainer/retrain ADAPT through a running node.

bench_vision.py times the refit itself (trainer.adapt); this times the whole service call of
a trainer node that keeps its examples on disk, as `ros2 service call /trainer/retrain` sees
it: listing and loading the stored examples, the before/after figures, the refit, the
calibration, writing the model version. A six-object model is trained once (the engine's
full retrain, or --model), then for each setting a fresh node starts on a copy of the
six-object examples, and new examples of --new-object arrive --per-call at a time, each
batch followed by one ADAPT call (as the demo's corrections do). The settings are the node's
`prepare` parameter on (the default: stored examples loaded and embedded in the background
after start and after each retrain) and off (the first call loads them), both without the
background consolidation after each ADAPT, and the node's defaults ('consolidate': prepare
on, consolidate_after_adapt on, so each call after the first cancels the consolidation the
one before started, as corrections that come faster than a consolidation do), run one after
the other in one process, on an isolated ROS domain. Each call records the version it published,
how far the output layer moved from the six-object model's (largest weight change) and the
process's resident memory after it (the node runs in this process).

    python bench/bench_adapt_service.py --data out/render3/train [--model M.safetensors]

Writes out/bench/adapt_service.json.
"""

import argparse
import os
import shutil
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from benchlib import machine, write_json  # noqa: E402


def six_object_model(data_dir, work):
    """Train the six-object model with the engine's full retrain; return its file."""
    from amph_perception.vision.dataset import DatasetStore
    from amph_perception.vision.retrain import RetrainEngine
    from amph_perception.vision.versions import ModelVersions
    engine = RetrainEngine(DatasetStore(data_dir), ModelVersions(os.path.join(work, 'six')))
    start = time.perf_counter()
    out = engine.full()
    print(f'six-object model {out.version}: {time.perf_counter() - start:.1f} s, accuracy '
          f'{out.metrics["accuracy"]:.3f} on its held-out split')
    path = os.path.join(work, 'six.safetensors')
    with open(path, 'wb') as stream:
        stream.write(out.data)
    return path


def split_examples(data_dir, new_object, work):
    """Copy the examples of every object but `new_object` to a folder; return it and the new."""
    from amph_perception.vision.dataset import DatasetStore, list_examples
    old_dir = os.path.join(work, 'six-objects')
    old = DatasetStore(old_dir)
    new = []
    for ex in list_examples(data_dir):
        if ex.object_name == new_object:
            new.append(ex)
        else:
            old.add(ex.image(), ex.grasp, dict(ex.meta))
    if not new:
        raise SystemExit(f'bench_adapt_service: no examples of {new_object} in {data_dir}')
    return old_dir, new


def resident_mb():
    """Return this process's resident memory (VmRSS) in MB, or None where /proc has none."""
    try:
        with open('/proc/self/status', encoding='ascii') as stream:
            for line in stream:
                if line.startswith('VmRSS:'):
                    return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    return None


def head_of(model):
    """Return the output layer's weights of a model as one flat tensor."""
    import torch
    return torch.cat([p.detach().flatten() for p in model.head.parameters()])


#: The settings: name -> (prepare, consolidate_after_adapt).
SETTINGS = {'prepare': (True, False), 'no_prepare': (False, False), 'consolidate': (True, True)}


def run_setting(setting, model, old_dir, new, per_call, calls, work, settle_s):
    """Start a trainer node as SETTINGS[setting] says; return the figures of each ADAPT call."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.parameter import Parameter

    from amph_msgs.srv import Retrain
    from amph_perception.trainer_node import TrainerNode
    from amph_perception.vision.dataset import DatasetStore
    from amph_perception.vision.model_io import load_model_file

    root = tempfile.mkdtemp(dir=work)
    data = os.path.join(root, 'dataset')
    shutil.copytree(old_dir, data)
    writer = DatasetStore(data)
    start_head = head_of(load_model_file(model)[0])
    prepare, consolidate = SETTINGS[setting]
    rclpy.init()
    node = client_node = executor = None
    rows = []
    try:
        node = TrainerNode(parameter_overrides=[
            Parameter('dataset_dir', value=data),
            Parameter('models_dir', value=os.path.join(root, 'models')),
            Parameter('initial_model', value=model),
            Parameter('prepare', value=prepare),
            Parameter('consolidate_after_adapt', value=consolidate)])
        client_node = rclpy.create_node('bench_adapt_client')
        client = client_node.create_client(Retrain, '/trainer/retrain')
        executor = MultiThreadedExecutor(num_threads=3)
        executor.add_node(node)
        executor.add_node(client_node)
        threading.Thread(target=executor.spin, daemon=True).start()
        if not client.wait_for_service(timeout_sec=10.0):
            raise SystemExit('bench_adapt_service: /trainer/retrain did not appear')
        time.sleep(settle_s)  # a wearer's first correction comes well after the node starts
        for k in range(calls):
            for ex in new[k * per_call:(k + 1) * per_call]:
                writer.add(ex.image(), 'pinch' if ex.grasp != 'pinch' else 'tripod',
                           dict(ex.meta, source='bench'))
            start = time.perf_counter()
            future = client.call_async(Retrain.Request(mode=Retrain.Request.ADAPT,
                                                       newest=per_call))
            while not future.done():
                time.sleep(0.005)
            wall = time.perf_counter() - start
            res = future.result()
            if not res.success:
                raise SystemExit(f'bench_adapt_service: ADAPT failed: {res.message}')
            moved = float((head_of(node.engine.current[0]) - start_head).abs().max())
            rows.append(dict(call=k + 1, examples=len(writer), wall_s=round(wall, 3),
                             engine_s=round(res.duration_s, 3), version=res.version,
                             head_moved=moved, rss_mb=resident_mb(),
                             load=round(os.getloadavg()[0], 2)))
            print(f'  {setting:11s} call {k + 1}: {wall:5.2f} s wall '
                  f'(engine {res.duration_s:.2f} s, {len(writer)} examples, load '
                  f'{os.getloadavg()[0]:.1f})', flush=True)
    finally:
        if executor is not None:
            executor.shutdown()
        for n in (node, client_node):
            if n is not None:
                n.destroy_node()
        rclpy.shutdown()
    return rows


def run(data, model=None, new_object='011_banana', per_call=8, calls=3, settle_s=15.0,
        out='out/bench/adapt_service.json'):
    """Time every setting on the examples of `data`; write and return the figures."""
    work = tempfile.mkdtemp(prefix='amph-adapt-service-')
    try:
        old_dir, new = split_examples(data, new_object, work)
        model = model or six_object_model(old_dir, work)
        # The new object is taught a grasp it is not labelled with in the renders (pinch for
        # the banana), as the demo's wearer does: a correction, not a confirmation.
        results = {}
        for setting in SETTINGS:
            results[setting] = run_setting(setting, model, old_dir, new, per_call, calls,
                                           work, settle_s)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print('ADAPT service call, wall seconds (goal <= 2 s):')
    for name, rows in results.items():
        print(f'  {name:11s} ' + '  '.join(f'{r["wall_s"]:.2f}' for r in rows))
    figures = {'machine': machine(), 'data': data, 'new_object': new_object,
               'per_call': per_call, 'settle_s': settle_s, 'settings': results}
    write_json(figures, out)
    return figures


def main():
    """Parse arguments, train or load the six-object model, time every setting."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--data', default='out/render3/train',
                        help='a rendered dataset (render_dataset --out DIR)')
    parser.add_argument('--model', help='six-object model file (default: train one)')
    parser.add_argument('--new-object', default='011_banana')
    parser.add_argument('--per-call', type=int, default=8,
                        help='new examples before each call (the demo: 8 corrections)')
    parser.add_argument('--calls', type=int, default=3)
    parser.add_argument('--settle', type=float, default=15.0,
                        help='seconds between node start and the first call')
    parser.add_argument('--out', default='out/bench/adapt_service.json')
    args = parser.parse_args()
    import torch
    torch.set_num_threads(1)
    from amph_common.testing import isolate_ros_domain
    isolate_ros_domain()
    run(args.data, args.model, args.new_object, args.per_call, args.calls, args.settle,
        args.out)


if __name__ == '__main__':
    main()
