"""`grasp_trial`: execute a grasp on a YCB object in simulation; report held or dropped.

    ros2 run amph_sim grasp_trial --object 025_mug --grasp cylindrical --trials 20 --json

Each trial places the object at a randomised pose within reach (seeded by --seed + trial
number), executes the grasp's posture from amph_control's table, lifts and shakes. A
handle (the pitcher's) is offered round the straight fingers, as after a wearer slid them
through it for a hook (amph_sim.trial.offer_through_handle). Each trial runs in a World of
its own, so a trial's outcome is its seed's: `--seed 7 --trials 1` repeats the eighth trial
of `--seed 0 --trials 20` (in one World, Bullet's broadphase carries what the trials before
did into the next).
"""

import argparse
import json
import sys
import time

from amph_common import GRASPS

from amph_sim.objects import OBJECT_NAMES


def _parser():
    parser = argparse.ArgumentParser(prog='grasp_trial', description=__doc__.split('\n')[0])
    parser.add_argument('--object', required=True, help='YCB name, e.g. 025_mug')
    parser.add_argument('--grasp', required=True, help='one of ' + ', '.join(GRASPS))
    parser.add_argument('--trials', type=int, default=1, help='number of trials')
    parser.add_argument('--seed', type=int, default=0, help='seed of the first trial')
    parser.add_argument('--postures', default=None, help='posture table YAML (default: '
                        "amph_control's config/postures.yaml)")
    parser.add_argument('--snapshot', default=None,
                        help='write a PNG of the hand holding the object (first trial)')
    parser.add_argument('--base', default='floating',
                        help="how the simulated hand is held: floating (default), mount, "
                        "fixed or split ('split' steps about 1.4x faster and holds a little "
                        'less, see the README)')
    parser.add_argument('--json', action='store_true', help='print JSON')
    return parser


def main(argv=None):
    """Entry point: 0 when run (whatever the outcome), 2 with one line on bad input."""
    args = _parser().parse_args(argv)
    grasp = args.grasp.strip().lower()
    error = None
    if args.object not in OBJECT_NAMES:
        error = f'unknown object {args.object!r}; valid: {", ".join(OBJECT_NAMES)}'
    elif grasp not in GRASPS:
        error = f'unknown grasp {args.grasp!r}; valid: {", ".join(GRASPS)}'
    elif not 1 <= args.trials <= 10000:
        error = f'--trials must be 1..10000, got {args.trials}'
    if error is None:
        from amph_sim.world import HAND_BASES
        if args.base not in HAND_BASES:
            error = f'unknown base {args.base!r}; valid: {", ".join(HAND_BASES)}'
    if error is None:
        from amph_control.postures import load_postures, PostureError
        try:
            table = load_postures(args.postures)
        except PostureError as exc:
            error = str(exc)
    if error:
        print(f'grasp_trial: {error}', file=sys.stderr)
        return 2
    from amph_sim.trial import run_trial
    from amph_sim.world import World
    snap = None
    if args.snapshot:
        from amph_sim.snapshot import save_snapshot
        snap = (lambda w: save_snapshot(w, args.snapshot))
    start = time.monotonic()
    results = []
    for k in range(args.trials):
        world = World(base=args.base)
        try:
            results.append(run_trial(world, args.object, grasp, args.seed + k, table,
                                     snapshot=snap if k == 0 else None))
        finally:
            world.close()
        if not args.json:
            r = results[-1]
            print(f'trial {k + 1}: {"held" if r["held"] else "dropped"} '
                  f'(moved {100 * r["moved_m"]:.1f} cm)')
    held = sum(r['held'] for r in results)
    summary = dict(object=args.object, grasp=grasp, base=args.base, trials=len(results),
                   held=held,
                   success_rate=round(held / len(results), 3),
                   seconds=round(time.monotonic() - start, 2), results=results)
    if args.json:
        print(json.dumps(summary))
    else:
        print(f'{args.object} / {grasp}: held {held} of {len(results)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
