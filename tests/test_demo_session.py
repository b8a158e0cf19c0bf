"""`make demo`, reduced: two objects, ten rendered images per object, one spoken correction.

Runs amph_sim's demo tool as `make demo` does (its own process, all the system's nodes as
processes) and checks that its report tells a real story: the objects were placed and
grasped by the simulated hand with the classifier's grasp, a correction was spoken only
when the executed grasp was not the wanted one (a wrong object the hand then got right is
passed over for the wearer's preference), was heard and understood as the wanted
grasp and executed, the trainer published a new model, the classifier swapped to it, the
next close used it, and the report says truthfully whether it now picks the wanted grasp.
"""

import json
import os
import subprocess
import sys

OBJECTS = ('013_apple', '011_banana')


def test_reduced_demo_session_reports_a_real_session(tmp_path):
    out = tmp_path / 'demo'
    proc = subprocess.run(
        [sys.executable, '-m', 'amph_sim.demo_session', '--out', str(out),
         '--per-object', '10', '--corrections', '1', '--objects', ','.join(OBJECTS)],
        capture_output=True, text=True, timeout=170)
    report_path = out / 'report.json'
    assert report_path.exists(), proc.stdout[-3000:] + proc.stderr[-2000:]
    report = json.loads(report_path.read_text())
    assert proc.returncode == 0 and report['ok'], (report.get('error'), proc.stdout[-3000:])

    rows = report['rows']
    assert [r['object'] for r in rows[:len(OBJECTS)]] == list(OBJECTS)
    grasps = {'cylindrical', 'spherical', 'hook', 'lateral', 'pinch', 'tripod'}
    for r in rows:
        assert r['predicted'] in grasps and r['executed'] in grasps
        assert isinstance(r['held'], bool)
        assert os.path.isfile(r['snapshot'])
    # each placed object: placed, closed by EMG, judged held or dropped, opened again
    events = [(e['subject'], e['event']) for e in report['timeline']]
    for name, row in zip(OBJECTS, rows):
        mine = [text for subject, text in events if subject == name]
        assert any('placed' in t for t in mine), mine
        assert any(t.startswith('classifier (') for t in mine), mine
        assert any(t.startswith('EMG: fist') for t in mine), mine
        assert any(t.startswith(f'hand: holding, {row["executed"]}') for t in mine), mine
        assert any(t.startswith(('HELD', 'DROPPED')) for t in mine), mine
        assert any(t == 'EMG: spread -> hand open' for t in mine), mine

    a = report['adaptation']
    # The wearer corrects a grasp that was wrong, or (all right, or the hand already did the
    # wanted grasp on every new pose) teaches a preference that differs from the paper's
    # grasp: a correction that corrects nothing is never spoken.
    wrong = [r['object'] for r in rows[:len(OBJECTS)] if r['executed'] != r['desired']]
    assert all(p['object'] in wrong for p in a['passed_over']), a
    if wrong and not a['passed_over']:
        assert a['object'] in wrong, (a, rows)
    else:
        assert a['wanted'] != rows[OBJECTS.index(a['object'])]['desired'], (a, rows)
    spoken = [t for s, t in events if s == 'speech' and t.startswith('spoken')]
    assert len(spoken) == len(a['corrections']) >= 1, (spoken, a)
    assert all(c['executed'] != a['wanted'] for c in a['corrections']), a
    start = max(i for i, (s, t) in enumerate(events)
                if s == a['object'] and t.startswith('corrections on'))
    assert sum(t.endswith('nothing to correct') for s, t in events[start:]
               if s == a['object']) == 1 - len(a['corrections']), events
    assert a['wanted'] in a['correction'].split(), a            # what the recogniser heard
    assert any(s == 'nlu' and f'grasp={a["wanted"]}' in t for s, t in events)
    assert any(a['object'] in s and f'{a["wanted"]} grasp executed' in t for s, t in events)
    assert a['retrained'] and a['before']['model'] != a['after']['model']
    assert a['uses_new_model']
    assert any(s == 'classifier' and a['after']['model'] in t for s, t in events)
    adapted = rows[-1]
    assert adapted['object'] == f'{a["object"]} (adapted)'
    assert adapted['model'] == a['after']['model']
    assert adapted['predicted'] == a['after']['grasp'] == a['unseen_predictions'][-1]
    assert a['learned'] == (a['after']['grasp'] == a['wanted'])
    assert a['unseen_wanted'] == a['unseen_predictions'].count(a['wanted'])
    assert (out / 'report.md').exists()
