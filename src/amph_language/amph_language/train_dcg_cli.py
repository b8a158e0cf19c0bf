"""`ros2 run amph_language train_dcg`: train the DCG grounding model from the annotated corpus.

    train_dcg --out dcg_model.json --json          # from the shipped data/corpus.json
    train_dcg --corpus my_corpus.json --out model.json --l2 0.1

Checks every corpus parse against the CYK parser, fits the log-linear factors by
L2-regularised maximum likelihood (L-BFGS) and reports the sentences whose command it gets
wrong (none, normally).
"""

import argparse
import json
import sys
import time


def main(argv=None):
    """Run the tool; return the exit code."""
    ap = argparse.ArgumentParser(prog='train_dcg', description=__doc__.split('\n')[0])
    ap.add_argument('--corpus', help='annotated corpus JSON (default: data/corpus.json)')
    ap.add_argument('--out', required=True, help='where to write the model JSON')
    ap.add_argument('--l2', type=float, default=0.1, help='L2 regularisation weight')
    ap.add_argument('--threshold', type=float, default=0.6,
                    help='root confidence below which the result is a grounding failure')
    ap.add_argument('--json', action='store_true', help='machine-readable summary')
    args = ap.parse_args(argv)
    if args.l2 < 0 or not 0.0 <= args.threshold <= 1.0:
        print('train_dcg: --l2 must be >= 0 and --threshold within 0..1', file=sys.stderr)
        return 2
    from amph_language import dcg
    from amph_language.parser import CykParser, ParseFailure
    try:
        corpus = dcg.load_corpus(args.corpus, parser=CykParser())
    except (OSError, ValueError, KeyError, TypeError, ParseFailure) as exc:
        print(f'train_dcg: bad corpus: {exc}', file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    model, info = dcg.train(corpus, l2=args.l2, threshold=args.threshold)
    info['seconds'] = round(time.perf_counter() - t0, 3)
    wrong = dcg.evaluate(model, corpus)
    info['corpus_errors'] = [{'text': e.text, 'expected': e.command(), 'got': g}
                             for e, g in wrong]
    try:
        model.save(args.out)
    except OSError as exc:
        print(f'train_dcg: cannot write {args.out}: {exc}', file=sys.stderr)
        return 2
    info['out'] = args.out
    if args.json:
        print(json.dumps(info))
    else:
        print(f"trained on {info['sentences']} sentences ({info['examples']} correspondence "
              f"examples, {info['features']} features) in {info['seconds']} s; "
              f"{len(wrong)} corpus errors; wrote {args.out}")
    return 0 if not wrong else 1


if __name__ == '__main__':
    sys.exit(main())
