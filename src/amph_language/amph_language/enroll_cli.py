"""`ros2 run amph_language enroll`: the wearer's speaker transform from an enrollment reading.

    enroll --wav recordings/ --out wearer.mllr             # the shipped script, in order
    enroll --wav s01.wav s02.wav --text my_script.txt --out wearer.mllr --json

The wearer reads the enrollment script (default: the package's data/enrollment.txt, one
sentence a line), one recording per sentence: the i-th WAV (a folder's *.wav in name order)
is the i-th sentence. Recordings must be mono at 16 kHz or more (higher rates are
resampled). The transform (sphinx MLLR text format) is what the recogniser loads:
`SpeechRecognizer(mllr=PATH)`, the speech node's parameter `mllr`. Recordings whose words do
not align are skipped and reported. Before writing, the transform is checked in
pocketsphinx itself: the forced-alignment score of the aligned recordings must rise with it
(else exit 1, nothing written). Bad input exits 2 with one line on stderr.
"""

import argparse
import json
import os
import sys

PROG = 'enroll'


def wav_files(items):
    """Return the audio files named or inside the folders named; EnrollmentError if none."""
    from amph_language.enrollment import EnrollmentError
    files = []
    for item in items:
        if os.path.isdir(item):
            inside = sorted(f for f in os.listdir(item) if f.lower().endswith('.wav'))
            if not inside:
                raise EnrollmentError(f'no .wav files in folder {item}')
            files.extend(os.path.join(item, f) for f in inside)
        elif os.path.exists(item):
            files.append(item)
        else:
            raise EnrollmentError(f'no such file or folder: {item}')
    return files


def load_recording(path):
    """Read one enrollment WAV as int16 16 kHz; EnrollmentError (one line) if unusable."""
    import soundfile
    from amph_language.enrollment import EnrollmentError
    from amph_language.speech import AudioError, load_wav, RATE
    if not os.path.isfile(path):   # libsndfile says only "System error." for a missing file
        raise EnrollmentError(f'cannot read audio file {path}: no such file')
    try:
        info = soundfile.info(path)
    except (RuntimeError, OSError, soundfile.LibsndfileError) as exc:
        raise EnrollmentError(f'cannot read audio file {path}: {exc}') from exc
    if info.channels != 1:
        raise EnrollmentError(f'{path}: {info.channels} channels; enrollment needs mono '
                              'recordings (one microphone)')
    if info.samplerate < RATE:
        raise EnrollmentError(f'{path}: {info.samplerate} Hz; enrollment needs at least '
                              f'{RATE} Hz (the model hears up to 6.8 kHz)')
    try:
        return load_wav(path)
    except AudioError as exc:
        raise EnrollmentError(str(exc)) from exc


def main(argv=None):
    """Run the tool; return the exit code."""
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n')[0])
    ap.add_argument('--wav', nargs='+', required=True, metavar='FILE_or_DIR',
                    help='the recordings, one per script sentence, in order (a folder: its '
                         '*.wav in name order)')
    ap.add_argument('--text', default=None, metavar='SCRIPT',
                    help='the sentences read, one a line (default: the shipped '
                         'data/enrollment.txt)')
    ap.add_argument('--out', required=True, metavar='TRANSFORM',
                    help='transform file to write (sphinx MLLR text format)')
    ap.add_argument('--json', action='store_true', help='one JSON object on stdout')
    ap.add_argument('--tau', type=float, default=None,
                    help='pull of the transform towards the identity (default '
                         'enrollment.TAU)')
    ap.add_argument('--min-frames', type=int, default=None,
                    help='fewer aligned speech frames than this give a bias-only transform '
                         '(default enrollment.MIN_FRAMES)')
    args = ap.parse_args(argv)
    from amph_language.enrollment import (alignment_scores, Enroller, EnrollmentError,
                                          load_script, MIN_FRAMES, TAU)
    tau = TAU if args.tau is None else args.tau
    min_frames = MIN_FRAMES if args.min_frames is None else args.min_frames
    try:
        if not (tau >= 0.0):
            raise EnrollmentError(f'--tau must be >= 0, not {args.tau}')
        out_dir = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(out_dir):
            raise EnrollmentError(f'no such folder for --out: {out_dir}')
        script = load_script(args.text)
        if not script:
            raise EnrollmentError(f'script {args.text} holds no sentences')
        files = wav_files(args.wav)
        if len(files) != len(script):
            raise EnrollmentError(f'{len(files)} recordings for {len(script)} script sentences'
                                  ' (one recording per sentence, in order)')
        recordings = [load_recording(f) for f in files]
        est = Enroller()
        for audio, sentence in zip(recordings, script):
            est.add(audio, sentence)
    except EnrollmentError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 2
    try:
        transform = est.estimate(tau=tau, min_frames=min_frames)
    except EnrollmentError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return 1
    tmp = args.out + '.check'
    transform.write(tmp)
    pairs = [(a, s) for a, s, u in zip(recordings, script, est.utterances) if u['aligned']]
    before = alignment_scores(pairs)
    after = alignment_scores(pairs, mllr=tmp)
    both = [(b, a) for b, a in zip(before, after) if b is not None and a is not None]
    gain = sum(a - b for b, a in both)
    report = {
        'out': args.out, 'mode': transform.mode, 'frames': est.frames,
        'sentences': len(script), 'aligned': sum(u['aligned'] for u in est.utterances),
        'loglik_per_frame_before': round(est.loglik(), 3),
        'loglik_per_frame_after': round(est.loglik(transform), 3),
        'alignment_score_gain': round(gain, 2), 'alignment_checked': len(both),
        'alignment_rose': sum(a > b for b, a in both),
        'recordings': [dict(u, file=f) for f, u in zip(files, est.utterances)]}
    if not both or gain <= 0:
        os.unlink(tmp)
        print(f'{PROG}: the transform does not raise the alignment score of the enrollment '
              f'audio (gain {gain:.1f} over {len(both)} recordings); nothing written',
              file=sys.stderr)
        return 1
    os.replace(tmp, args.out)
    if args.json:
        print(json.dumps(report))
    else:
        skipped = [u for u in report['recordings'] if not u['aligned']]
        print(f"{args.out}: {transform.mode} transform from {report['aligned']} of "
              f"{len(script)} recordings ({est.frames} speech frames); alignment score up in "
              f"{report['alignment_rose']} of {len(both)}"
              + ''.join(f"\n  skipped {u['file']}: {u.get('reason', '')}" for u in skipped))
    return 0


if __name__ == '__main__':
    sys.exit(main())
