"""emg_eval: train and score the EMG gesture classifier on R_<rep>_C_<class>_EMG.csv files.

    ros2 run amph_perception emg_eval --data data/libemg/myo_dataset --json

Prints per_repetition, recalibrated and realigned window accuracies per held-out
repetition (see amph_perception.emg.evaluate), the calibration gesture and the chosen
re-alignment of every repetition.
"""

import argparse
import json
import sys

from amph_perception.emg import features as F
from amph_perception.emg.classifier import DEFAULT_FEATURES
from amph_perception.emg.dataset import CLASS_GESTURES, load_recordings
from amph_perception.emg.evaluate import evaluate


def build_parser():
    """Command-line options."""
    p = argparse.ArgumentParser(prog='emg_eval', description=__doc__.split('\n')[0])
    p.add_argument('--data', required=True,
                   help='folder of R_<rep>_C_<class>_EMG.csv (or its parent)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.add_argument('--window-ms', type=float, default=200.0, help='window length (ms)')
    p.add_argument('--increment-ms', type=float, default=50.0, help='window step (ms)')
    p.add_argument('--features', default=','.join(DEFAULT_FEATURES),
                   help=f'comma-separated features from {",".join(F.FEATURES)}')
    p.add_argument('--calibration-gesture', default='fist',
                   help='the ONE gesture the realigned score re-aligns from')
    return p


def main(argv=None):
    """Entry point; exit 0 with the report, 2 with one line on stderr for bad input."""
    args = build_parser().parse_args(argv)
    try:
        rate = 200.0
        window = int(round(args.window_ms * rate / 1000.0))
        increment = int(round(args.increment_ms * rate / 1000.0))
        features = tuple(f.strip().upper() for f in args.features.split(',') if f.strip())
        recordings = load_recordings(args.data)
        config = {'window': window, 'increment': increment, 'features': features}
        if args.calibration_gesture not in CLASS_GESTURES.values():
            raise ValueError(f'unknown calibration gesture {args.calibration_gesture!r}')
        report = evaluate(recordings, config, args.calibration_gesture.lower())
    except (ValueError, RuntimeError) as exc:
        print(f'emg_eval: {exc}', file=sys.stderr)
        return 2
    report['config'] = {'window_ms': window * 1000.0 / rate,
                        'increment_ms': increment * 1000.0 / rate,
                        'features': list(features), 'classifier': 'LDA',
                        'recordings': len(recordings)}
    if args.json:
        print(json.dumps(report))
    else:
        print(f'calibration gesture: {report["calibration_gesture"]}')
        print(f'{"rep":>4} {"per_rep":>8} {"recal":>8} {"realign":>8}  alignment')
        for rep in report['per_repetition']:
            al = report['alignment'][rep]
            print(f'{rep:>4} {report["per_repetition"][rep]:8.3f} '
                  f'{report["recalibrated"][rep]:8.3f} {report["realigned"][rep]:8.3f}  '
                  f'shift {al["shift"]:g}{" reversed" if al["flip"] else ""}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
