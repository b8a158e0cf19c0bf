"""`classify --model MODEL IMAGE... [--json]`: grasp and posteriors of image files."""

import argparse
import json
import sys

from amph_common import GRASPS


def main(argv=None):
    """Entry point of `classify`."""
    parser = argparse.ArgumentParser(prog='classify', description=__doc__.splitlines()[0])
    parser.add_argument('--model', required=True, help='model file (safetensors)')
    parser.add_argument('images', nargs='+', metavar='IMAGE', help='image files')
    parser.add_argument('--threads', type=int, default=1, help='torch threads')
    parser.add_argument('--json', action='store_true', help='JSON lines, one per image')
    args = parser.parse_args(argv)
    import torch

    from amph_perception.vision.classifier import GraspClassifier
    from amph_perception.vision.model_io import load_model_file
    from amph_perception.vision.preprocess import load_image
    torch.set_num_threads(max(1, args.threads))
    try:
        model, info = load_model_file(args.model)
        images = [load_image(p) for p in args.images]
    except ValueError as exc:
        print(f'classify: {exc}', file=sys.stderr)
        return 2
    if info.warning:
        print(f'classify: warning: {args.model}: {info.warning}', file=sys.stderr)
    clf = GraspClassifier(model, info.architecture, info.version, info.calibrated)
    for path, img in zip(args.images, images):
        pred = clf.predict(img)
        row = {'image': path, 'grasp': pred.grasp, 'grasp_id': pred.index,
               'posteriors': {g: round(float(p), 6) for g, p in zip(GRASPS, pred.posteriors)},
               'model_version': clf.version, 'inference_ms': round(pred.inference_ms, 3),
               'temperature': round(clf.temperature, 6), 'calibrated': clf.calibrated}
        if args.json:
            print(json.dumps(row))
        else:
            top = ', '.join(f'{g} {p:.2f}' for g, p in sorted(
                row['posteriors'].items(), key=lambda kv: -kv[1])[:3])
            print(f'{path}: {pred.grasp} ({top})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
