"""Offline evaluation on R_<rep>_C_<class> recordings (held-out repetition protocol).

Every score is a window accuracy on the last three quarters of every class's recording of
the held-out repetition:

- per_repetition: trained on the other repetitions only;
- recalibrated: also given the first quarter of every class of the held-out repetition;
- realigned: the model of the other repetitions re-aligned from the first quarter of ONE
  gesture of the held-out repetition (the calibration gesture).
"""

from amph_perception.emg.classifier import GestureModel
from amph_perception.emg.dataset import repetitions, split_quarter

ACTIVE = ('fist', 'spread', 'wave_in', 'wave_out')


def _train(recordings, held_out, config):
    train = {}
    for (rep, gesture), data in recordings.items():
        if rep != held_out:
            train.setdefault(gesture, []).append(data)
    return GestureModel(**config).fit(train)


def evaluate(recordings, config=None, calibration_gesture='fist', all_gestures=True):
    """Return the evaluation report as a plain dict (JSON-ready)."""
    config = dict(config or {})
    reps = repetitions(recordings)
    if len(reps) < 2:
        raise ValueError('need at least two repetitions to hold one out')
    gestures = sorted({g for _, g in recordings})
    if calibration_gesture not in gestures:
        raise ValueError(f'calibration gesture {calibration_gesture!r} not in the recordings '
                         f'({", ".join(gestures)})')
    out = {'per_repetition': {}, 'recalibrated': {}, 'realigned': {},
           'calibration_gesture': calibration_gesture, 'alignment': {},
           'realigned_by_gesture': {}}
    for rep in reps:
        held = {g: d for (r, g), d in recordings.items() if r == rep}
        calib = {g: split_quarter(d)[0] for g, d in held.items()}
        score = {g: split_quarter(d)[1] for g, d in held.items()}
        key = str(rep)

        model = _train(recordings, rep, config)
        out['per_repetition'][key] = model.accuracy(score)

        info = model.realign({calibration_gesture: calib[calibration_gesture]})
        out['realigned'][key] = model.accuracy(score)
        out['alignment'][key] = {'shift': info['shift'], 'flip': info['flip']}

        if all_gestures:
            by = {}
            for g in ACTIVE:
                if g in calib:
                    model.realign({g: calib[g]})
                    by[g] = model.accuracy(score)
            out['realigned_by_gesture'][key] = by

        model = _train(recordings, rep, config)
        model.recalibrate(calib)
        out['recalibrated'][key] = model.accuracy(score)
    return out
