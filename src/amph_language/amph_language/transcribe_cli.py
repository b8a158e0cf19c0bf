"""`ros2 run amph_language transcribe`: the commands the speech recogniser hears in WAV files.

    transcribe command.wav --json
    transcribe a.wav b.wav --keyword ''        # no keyword needed before the command

The audio may be any rate and mono or stereo (converted to 16 kHz mono). Each file gives one
JSON line: file, text (the accepted commands, ' ; '-separated), utterances (each segment:
text, heard, keyword, accepted, reason), audio_s, decode_s. A bad file exits non-zero with a
one-line reason.
"""

import argparse
import json
import sys


def main(argv=None):
    """Run the tool; return the exit code."""
    ap = argparse.ArgumentParser(prog='transcribe', description=__doc__.split('\n')[0])
    ap.add_argument('files', nargs='+', metavar='FILE.wav')
    ap.add_argument('--json', action='store_true', help='JSON lines output')
    ap.add_argument('--keyword', default='hand',
                    help='word that must precede a command ("" = none needed)')
    args = ap.parse_args(argv)
    from amph_language.speech import AudioError, load_wav, SpeechRecognizer
    try:
        rec = SpeechRecognizer(keyword=args.keyword)
    except (ValueError, RuntimeError, OSError) as exc:
        print(f'transcribe: cannot start the recogniser: {exc}', file=sys.stderr)
        return 2
    status = 0
    for path in args.files:
        try:
            audio = load_wav(path)
        except AudioError as exc:
            print(f'transcribe: {exc}', file=sys.stderr)
            status = 2
            continue
        results = rec.transcribe(audio)
        text = ' ; '.join(r.text for r in results if r.accepted)
        out = {'file': path, 'text': text,
               'utterances': [r.to_dict() for r in results],
               'audio_s': round(audio.size / 16000.0, 3),
               'decode_s': round(sum(r.decode_s for r in results), 4)}
        if args.json:
            print(json.dumps(out), flush=True)
        else:
            why = '; '.join(r.reason for r in results if not r.accepted and r.reason)
            print(f'{path}: {text!r}' + (f'  (ignored: {why})' if why else ''), flush=True)
    return status


if __name__ == '__main__':
    sys.exit(main())
