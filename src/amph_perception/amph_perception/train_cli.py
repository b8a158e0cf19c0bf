"""`train --data DIR --out MODEL [--arch cnn|paper_mlp] [--json]`: train a grasp classifier.

The paper's protocol for paper_mlp (50/25/25 stratified split, five folds, best kept), the
default recipe for cnn (75/25 stratified split); prints per-class accuracy and the confusion
matrix on the held-out split. The CNN's features start from the shipped backbone pretrained
on procedural shapes (`--init shapes`, the default) or at random (`--init scratch`). The
posteriors are calibrated by temperature scaling fitted on the held-out (cnn) or validation
(paper_mlp) split. The model file is safetensors,
whatever its extension.
"""

import argparse
import json
import os
import sys
import time

from amph_common import GRASPS

from amph_perception.vision.preprocess import PREPROCESSING, PREPROCESSINGS
from amph_perception.vision.pretrain import INITS


class _CliError(Exception):
    pass


def _progress_bar(stream):
    start = time.perf_counter()

    def show(done, total, loss):
        width = 30
        filled = int(width * done / max(total, 1))
        stream.write(f'\r[{"#" * filled}{"." * (width - filled)}] {done}/{total} '
                     f'loss {loss:.4f} {time.perf_counter() - start:.0f}s')
        if done >= total:
            stream.write('\n')
        stream.flush()
    return show


def _table(metrics):
    lines = [f'held-out accuracy {metrics["accuracy"]:.3f} on {metrics["n_test"]} images '
             f'(trained on {metrics["n_train"]}, {metrics["train_s"]:.1f} s)', 'per class:']
    for g, a in zip(GRASPS, metrics['per_class_accuracy']):
        lines.append(f'  {g:12s} {"n/a" if a != a else f"{a:.3f}"}')
    cal = metrics.get('calibration')
    if cal:
        lines.append(f'calibration: temperature {cal["temperature"]:.3f} fitted on the '
                     f'{cal["source"]} ({cal["n"]} images); expected calibration error '
                     f'{cal["ece_before"]:.3f} -> {cal["ece_after"]:.3f}')
    lines.append('confusion (rows true, columns predicted): ' + ' '.join(g[:4] for g in GRASPS))
    for g, row in zip(GRASPS, metrics['confusion']):
        lines.append(f'  {g:12s} ' + ' '.join(f'{v:4d}' for v in row))
    return '\n'.join(lines)


def run(args):
    """Train and write the model; return the result dict."""
    import torch

    from amph_perception.vision.dataset import list_examples, load_examples
    from amph_perception.vision.model_io import ModelInfo, save_model_file
    from amph_perception.vision.preprocess import preprocess_batch
    from amph_perception.vision.trainer import recipe_for, train_default, train_paper

    if args.threads < 0:
        raise _CliError('--threads must be >= 0 (0 = torch\'s default)')
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    if args.epochs is not None and args.epochs < 1:
        raise _CliError('--epochs must be >= 1')
    try:
        examples = list_examples(args.data)
    except ValueError as exc:
        raise _CliError(str(exc)) from None
    images, labels, objects, skipped = load_examples(examples)
    if not images:
        raise _CliError(f'no readable examples in {args.data} (expected DIR/<grasp>/<id>.png '
                        f'with grasp in {", ".join(GRASPS)})')
    recipe = recipe_for(args.arch)
    recipe.seed = args.seed
    if args.init is not None:
        if args.arch != 'cnn':
            raise _CliError('--init applies to --arch cnn only')
        recipe.init = args.init
    if args.epochs is not None:
        recipe.epochs = args.epochs
    progress = _progress_bar(sys.stderr) if sys.stderr.isatty() and not args.quiet else None
    x = preprocess_batch(images, args.preprocessing)
    try:
        if args.arch == 'paper_mlp':
            result = train_paper(x, labels, recipe, folds=args.folds, progress=progress)
        else:
            result = train_default(x, labels, recipe, progress=progress)
    except (ValueError, RuntimeError) as exc:
        raise _CliError(str(exc)) from None
    metrics = dict(result.metrics, skipped=len(skipped), data=os.path.abspath(args.data))
    version = args.version or f'{args.arch}-{time.strftime("%Y%m%d-%H%M%S")}'
    try:
        save_model_file(args.out, result.model, ModelInfo(args.arch, version, GRASPS, metrics,
                                                          preprocessing=args.preprocessing))
    except OSError as exc:
        raise _CliError(f'cannot write {args.out}: {exc.strerror or exc}') from None
    return {'model': os.path.abspath(args.out), 'version': version, 'architecture': args.arch,
            'num_examples': len(images), 'skipped': len(skipped), 'accuracy': metrics['accuracy'],
            'per_class_accuracy': dict(zip(GRASPS, metrics['per_class_accuracy'])),
            'confusion': metrics['confusion'], 'classes': list(GRASPS),
            'n_train': metrics['n_train'], 'n_test': metrics['n_test'],
            'train_s': metrics['train_s'], 'protocol': metrics['protocol'],
            'features_from': metrics.get('features_from', 'scratch'),
            'calibration': metrics.get('calibration'),
            'objects': sorted({o for o in objects if o}),
            '_metrics': metrics}


def main(argv=None):
    """Entry point of `train`."""
    parser = argparse.ArgumentParser(prog='train', description=__doc__.splitlines()[0])
    parser.add_argument('--data', required=True, help='dataset folder DIR/<grasp>/<id>.png')
    parser.add_argument('--out', required=True, help='model file to write (safetensors)')
    parser.add_argument('--arch', choices=('cnn', 'paper_mlp'), default='cnn',
                        help='cnn (default recipe) or paper_mlp (the paper protocol)')
    parser.add_argument('--preprocessing', choices=PREPROCESSINGS, default=PREPROCESSING,
                        help='how frames become network inputs (default %(default)s: the '
                        '80x60 view plus the centre at full resolution; exposure-1: the 80x60 '
                        'view only, as before)')
    parser.add_argument('--init', choices=INITS, default=None,
                        help="how the CNN's features start: shapes (the shipped backbone "
                             "pretrained on procedural shapes, the default) or scratch")
    parser.add_argument('--epochs', type=int, default=None, help='override the epochs')
    parser.add_argument('--folds', type=int, default=5, help='paper protocol folds')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--threads', type=int, default=0, help='torch threads (0 = default)')
    parser.add_argument('--version', default='', help='version label stored in the model')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--json', action='store_true', help='machine-readable output')
    args = parser.parse_args(argv)
    try:
        out = run(args)
    except _CliError as exc:
        print(f'train: {exc}', file=sys.stderr)
        return 2
    metrics = out.pop('_metrics')
    if args.json:
        print(json.dumps(out, allow_nan=True))
    else:
        print(_table(metrics))
        print(f'model {out["version"]} written to {out["model"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
