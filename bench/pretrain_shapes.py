"""Pretrain the grasp CNN's features on procedural shapes; write the shipped backbone.

    python bench/pretrain_shapes.py                      # seed 0, 10000 images, 8 epochs
    python bench/pretrain_shapes.py --seed 0 --images 10000 --epochs 8 --threads 1

Renders `--images` procedural-shape scenes (amph_sim.dataset.shape_scene_for: pybullet
primitives in scene version 2's camera, surroundings, stands and lighting; no YCB object,
so neither the banana nor any other) at 160x120, cached under out/shapes/ (never
committed), preprocesses them as the grasp CNN does (exposure-1-centre, 6 channels) and
trains GraspCNN with a head for the shape classes (family x small/large) by the grasp
recipe. The feature layers go to src/amph_perception/data/shapes_backbone.safetensors
(--out) with a JSON sidecar (seed, image count, classes, epochs, sha256 of the weights,
render and training times, the shape-class accuracy on --check further scenes). On one
thread the same seed gives the same file (rendering and training are deterministic on
CPU); more threads may change the last bits. Writes out/bench/pretrain_shapes.json too.
"""

import argparse
import hashlib
import os
import sys
import time

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from benchlib import machine, write_json  # noqa: E402

DEFAULT_OUT = os.path.join(TOP, 'src', 'amph_perception', 'data', 'shapes_backbone.safetensors')


def render(seed, start, count, cache):
    """Return (images uint8 N x 120 x 160 x 3, labels, seconds) of scenes start..start+count."""
    from amph_sim.dataset import shape_scene_for
    # The cache's name follows the generator: a changed shape_scene_for is a new file.
    key = hashlib.sha256(repr([shape_scene_for(seed, start + i) for i in range(3)]).encode())
    path = os.path.join(cache, f'shapes_seed{seed}_{start}_{count}_{key.hexdigest()[:10]}.npz')
    if os.path.exists(path):
        data = np.load(path)
        return data['images'], data['labels'], None
    from amph_sim.dataset import render_shapes
    from amph_sim.world import World
    world = World(collision=False)
    t0 = time.perf_counter()
    images = np.zeros((count, 120, 160, 3), np.uint8)
    labels = np.zeros(count, np.int64)
    try:
        for k, (image, scene) in enumerate(render_shapes(world, seed, range(start,
                                                                            start + count))):
            images[k], labels[k] = image, scene['shape']['label']
            if (k + 1) % 1000 == 0:
                print(f'  rendered {k + 1}/{count} ({time.perf_counter() - t0:.0f} s)',
                      flush=True)
    finally:
        world.close()
    seconds = time.perf_counter() - t0
    os.makedirs(cache, exist_ok=True)
    np.savez(path + '.tmp.npz', images=images, labels=labels)
    os.replace(path + '.tmp.npz', path)
    return images, labels, seconds


def main(argv=None):
    """Render, pretrain, write the backbone and its sidecar."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--images', type=int, default=10000)
    parser.add_argument('--check', type=int, default=1000,
                        help='further scenes (not trained on) for the shape-class accuracy')
    parser.add_argument('--epochs', type=int, default=8)
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--cache', default=os.path.join(TOP, 'out', 'shapes'))
    parser.add_argument('--out', default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    import torch

    from amph_sim.dataset import shape_classes
    from amph_perception.vision.preprocess import PREPROCESSING, preprocess_batch
    from amph_perception.vision.classifier import posteriors_of
    from amph_perception.vision.files import write_atomic
    from amph_perception.vision.pretrain import backbone_bytes, pretrain, sha256_of
    torch.set_num_threads(args.threads)
    info = {'machine': machine(), 'seed': args.seed, 'images': args.images,
            'epochs': args.epochs, 'threads': args.threads}
    images, labels, seconds = render(args.seed, 0, args.images, args.cache)
    check_images, check_labels, check_seconds = render(args.seed, args.images, args.check,
                                                       args.cache)
    info['render_s'] = seconds
    info['render_ms_per_image'] = None if seconds is None else 1e3 * seconds / args.images
    print(f'render: {args.images} images' + (' (cached)' if seconds is None else
                                             f' in {seconds:.1f} s'), flush=True)
    t0 = time.perf_counter()
    x = preprocess_batch(list(images), PREPROCESSING)
    xc = preprocess_batch(list(check_images), PREPROCESSING)
    info['preprocess_s'] = time.perf_counter() - t0
    del images, check_images
    classes = shape_classes()
    t0, c0 = time.perf_counter(), time.process_time()

    def progress(epoch, epochs, loss):
        print(f'  epoch {epoch}/{epochs}: loss {loss:.3f} ({time.perf_counter() - t0:.0f} s)',
              flush=True)
    model, history = pretrain(x, labels, len(classes), args.epochs, args.seed, progress)
    info.update(pretrain_s=time.perf_counter() - t0, pretrain_cpu_s=time.process_time() - c0,
                loss=history)
    pred = posteriors_of(model, xc).argmax(axis=1)
    info['check'] = {'n': int(len(check_labels)),
                     'accuracy': float((pred == check_labels).mean()),
                     'family': float((pred // 2 == check_labels // 2).mean())}
    meta = {'seed': args.seed, 'images': args.images, 'epochs': args.epochs,
            'classes': classes, 'preprocessing': PREPROCESSING,
            'generator': 'amph_sim.dataset.shape_scene_for', 'ycb_objects': [],
            'recipe': 'trainer.recipe_for("cnn"), every example weighed the same',
            'torch': torch.__version__, 'threads': args.threads}
    data = backbone_bytes(model, meta)
    write_atomic(args.out, data)
    sidecar = dict(meta, file=os.path.basename(args.out), sha256=sha256_of(data),
                   bytes=len(data), check_accuracy=info['check'],
                   render_s=info['render_s'], pretrain_s=info['pretrain_s'],
                   pretrain_cpu_s=info['pretrain_cpu_s'],
                   load_average_1_5_15=info['machine']['load_average_1_5_15'],
                   made_by=f'python bench/pretrain_shapes.py --seed {args.seed} --images '
                   f'{args.images} --epochs {args.epochs} --threads {args.threads}')
    write_json(sidecar, os.path.splitext(args.out)[0] + '.json')
    info['sha256'] = sidecar['sha256']
    info['machine']['load_average_at_end'] = [round(v, 2) for v in os.getloadavg()]
    print(f'pretrain: {info["pretrain_s"]:.1f} s wall, {info["pretrain_cpu_s"]:.1f} s CPU; '
          f'shape classes right on {args.check} further scenes: '
          f'{100 * info["check"]["accuracy"]:.1f} % (family {100 * info["check"]["family"]:.1f}'
          f' %); load {info["machine"]["load_average_at_end"]}')
    write_json(info, os.path.join(TOP, 'out', 'bench', 'pretrain_shapes.json'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
