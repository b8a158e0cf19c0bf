"""`ros2 run amph_language nlu`: understand typed commands (parse + DCG grounding).

    nlu --text "perform a pinch grasp" --json
    nlu --stdin < commands.txt        # one utterance per line, JSON lines out

Fields: text, action (grasp|open|close|stop|power_down|null), grasp (name|null),
failure (null|parse|grounding), parse, runtime_ms (+ correction, confidence, failure_reason,
groundings). A failure to understand is a result, not an error; the exit code is 0 unless
the arguments or the model file are bad.
"""

import argparse
import json
import sys


def _format(result, as_json):
    if as_json:
        return json.dumps(result.to_dict())
    if result.action is None:
        return (f'{result.text!r}: not understood ({result.failure}: {result.failure_reason})'
                f' [{result.runtime_ms:.3f} ms]')
    what = f'grasp {result.grasp}' if result.action == 'grasp' else result.action
    extra = ' (correction)' if result.correction else ''
    return (f'{result.text!r}: {what}{extra}  p={result.confidence:.2f}  {result.parse} '
            f'[{result.runtime_ms:.3f} ms]')


def main(argv=None):
    """Run the tool; return the exit code."""
    ap = argparse.ArgumentParser(prog='nlu', description=__doc__.split('\n')[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument('--text', help='one utterance')
    src.add_argument('--stdin', action='store_true', help='one utterance per line of stdin')
    ap.add_argument('--json', action='store_true', help='JSON (lines) output')
    ap.add_argument('--model', help='DCG model JSON (default: the shipped data/dcg_model.json)')
    ap.add_argument('--threshold', type=float, help='root confidence threshold (0..1)')
    args = ap.parse_args(argv)
    if args.threshold is not None and not 0.0 <= args.threshold <= 1.0:
        print('nlu: --threshold must be within 0..1', file=sys.stderr)
        return 2
    try:
        from amph_language.dcg import DcgModel
        from amph_language.nlu import Understander
        model = DcgModel.load(args.model) if args.model else None
        nlu = Understander(model=model, threshold=args.threshold)
    except (OSError, ValueError, KeyError) as exc:
        print(f'nlu: cannot load the model: {exc}', file=sys.stderr)
        return 2
    if args.text is not None:
        print(_format(nlu.understand(args.text), args.json))
        return 0
    try:
        for line in sys.stdin:
            print(_format(nlu.understand(line.rstrip('\r\n')), args.json), flush=True)
    except UnicodeDecodeError as exc:
        print(f'nlu: stdin is not UTF-8 text: {exc.reason}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
