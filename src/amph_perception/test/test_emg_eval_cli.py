"""emg_eval: one JSON object with the three accuracy maps; one-line errors on bad input."""

import json

from amph_perception import emg_eval_cli
from amph_perception.emg.dataset import default_data_dir, libemg_dir


def test_json_report(capsys):
    assert emg_eval_cli.main(['--data', libemg_dir(), '--json']) == 0   # parent folder
    out = json.loads(capsys.readouterr().out)
    for key in ('per_repetition', 'recalibrated', 'realigned'):
        assert sorted(out[key]) == ['0', '1', '2', '3']
        assert all(0.0 <= v <= 1.0 for v in out[key].values())
    assert out['calibration_gesture'] == 'fist'
    assert out['realigned']['3'] >= 0.85 > out['per_repetition']['3']
    assert out['config']['window_ms'] == 200.0 and out['config']['increment_ms'] == 50.0
    assert out['config']['recordings'] == 20


def test_options_change_the_protocol(capsys):
    assert emg_eval_cli.main(['--data', default_data_dir(), '--json', '--features',
                              'mav,zc,ssc,wl', '--calibration-gesture', 'wave_out',
                              '--window-ms', '150']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['calibration_gesture'] == 'wave_out'
    assert out['config']['features'] == ['MAV', 'ZC', 'SSC', 'WL']
    assert out['config']['window_ms'] == 150.0


def test_bad_input_is_one_line(capsys, tmp_path):
    for argv in (['--data', str(tmp_path)],
                 ['--data', str(tmp_path / 'missing')],
                 ['--data', default_data_dir(), '--features', 'MAV,BOGUS'],
                 ['--data', default_data_dir(), '--calibration-gesture', 'jump']):
        assert emg_eval_cli.main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith('emg_eval: ') and err.count('\n') == 1
