"""`render_dataset`: palm-camera images of the seven YCB objects, labelled with grasps.

    ros2 run amph_sim render_dataset --out DIR --per-object N --seed S [--scenes 1|2|3] [--json]

Writes DIR/<grasp>/<object>_<k>.png with a DIR/<grasp>/<object>_<k>.json sidecar naming
the object; the same seed gives the same images. When all are written, DIR/.complete names
the scene version ('scenes 3'). --scenes 3 (default): the stand's width is drawn per image
(1-13 cm, independent of the object) and placements are redrawn until the object's centre
and at least half of its projected bounding box are in the frame and the stand hides at most
half of the object's pixels. --scenes 2: the same without the stand check (the stand then
hides a few small dice). --scenes 1: the old generator (each object on its own stand, any
placement), image for image.
"""

import argparse
import json
import sys
import time

from amph_sim.objects import OBJECT_NAMES


def _parser():
    parser = argparse.ArgumentParser(prog='render_dataset', description=__doc__.split('\n')[0])
    parser.add_argument('--out', required=True, help='output directory')
    parser.add_argument('--per-object', type=int, default=120, help='images per object')
    parser.add_argument('--seed', type=int, default=0, help='seed of the random scenes')
    parser.add_argument('--width', type=int, default=160, help='image width (px)')
    parser.add_argument('--height', type=int, default=120, help='image height (px)')
    parser.add_argument('--objects', default=','.join(OBJECT_NAMES),
                        help='comma-separated YCB names (default: all seven)')
    parser.add_argument('--scenes', type=int, choices=(1, 2, 3), default=3,
                        help='scene version: 3 (default) draws the stand width per image, '
                        'keeps the object\'s centre and at least half of its projected '
                        'bounding box in the frame and at least half of its pixels not '
                        'hidden by the stand; 2 is the same without the stand check; 1 is '
                        'the old generator (each object on its own stand, any placement)')
    parser.add_argument('--json', action='store_true', help='print a JSON summary')
    return parser


def main(argv=None):
    """Entry point; exit code 0 on success, 2 with one line on bad input."""
    args = _parser().parse_args(argv)
    names = [n.strip() for n in args.objects.split(',') if n.strip()]
    unknown = [n for n in names if n not in OBJECT_NAMES]
    error = None
    if unknown:
        error = f'unknown object {unknown[0]!r}; valid: {", ".join(OBJECT_NAMES)}'
    elif not names:
        error = 'no objects given'
    elif args.per_object < 1:
        error = f'--per-object must be >= 1, got {args.per_object}'
    elif not (8 <= args.width <= 2048 and 8 <= args.height <= 2048):
        error = f'image size must be 8..2048 px, got {args.width}x{args.height}'
    if error:
        print(f'render_dataset: {error}', file=sys.stderr)
        return 2
    from amph_sim.dataset import render_dataset
    from amph_sim.world import World
    start = time.monotonic()
    try:
        world = World(collision=False)
    except Exception as exc:  # pybullet failing to start is an environment problem
        print(f'render_dataset: cannot start pybullet: {exc}', file=sys.stderr)
        return 1
    try:
        records = render_dataset(world, args.out, args.per_object, args.seed,
                                 width=args.width, height=args.height, names=names,
                                 version=args.scenes)
    except OSError as exc:
        print(f'render_dataset: cannot write to {args.out}: {exc.strerror or exc}',
              file=sys.stderr)
        return 1
    except ValueError as exc:  # a scene no placement satisfies (dataset.MAX_DRAWS)
        print(f'render_dataset: {exc}', file=sys.stderr)
        return 1
    finally:
        world.close()
    elapsed = time.monotonic() - start
    per_grasp = {}
    for record in records:
        per_grasp[record['grasp']] = per_grasp.get(record['grasp'], 0) + 1
    summary = dict(out=args.out, images=len(records), per_grasp=per_grasp, seed=args.seed,
                   width=args.width, height=args.height, scenes=args.scenes,
                   seconds=round(elapsed, 2),
                   images_per_second=round(len(records) / max(elapsed, 1e-9), 1))
    if args.scenes >= 2:
        summary['redrawn'] = sum(r['draws'] > 1 for r in records)
        summary['draws_rejected'] = sum(r['draws'] - 1 for r in records)
    if args.json:
        print(json.dumps(summary))
    else:
        redrawn = (f'; {summary["redrawn"]} redrawn, {summary["draws_rejected"]} placements '
                   'rejected' if args.scenes >= 2 else '')
        print(f'{len(records)} images (scenes {args.scenes}) in {elapsed:.1f} s -> {args.out} '
              f'({per_grasp}{redrawn})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
