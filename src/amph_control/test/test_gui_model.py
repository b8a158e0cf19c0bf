"""The GUI presenter alone: image conversion, what buttons send, what the boxes say."""

from amph_common import GRASPS
from amph_control.gui.model import GuiPresenter, image_to_rgb, ImageError, Outgoing
import numpy as np
import pytest


def test_rgb_bgr_mono_images_become_rgb():
    rgb = np.arange(4 * 3 * 3, dtype=np.uint8).reshape(3, 4, 3)
    out = image_to_rgb('rgb8', 4, 3, 12, rgb.tobytes())
    assert out.shape == (3, 4, 3) and np.array_equal(out, rgb)
    out = image_to_rgb('bgr8', 4, 3, 12, rgb[:, :, ::-1].tobytes())
    assert np.array_equal(out, rgb)
    mono = np.array([[1, 2], [3, 4]], np.uint8)
    out = image_to_rgb('mono8', 2, 2, 2, mono.tobytes())
    assert out.shape == (2, 2, 3) and list(out[1, 0]) == [3, 3, 3]


def test_row_padding_is_dropped():
    data = bytes([1, 2, 3, 99, 4, 5, 6, 99])       # 1x... 1 pixel per row, step 4
    out = image_to_rgb('rgb8', 1, 2, 4, data)
    assert out.tolist() == [[[1, 2, 3]], [[4, 5, 6]]]


@pytest.mark.parametrize('fields, words', [
    (('yuv422', 2, 2, 4, bytes(8)), 'encoding'),
    (('rgb8', 0, 2, 0, b''), 'empty'),
    (('rgb8', 4, 3, 5, bytes(36)), 'shorter than a row'),
    (('rgb8', 80, 60, 240, bytes(100)), 'needs 14400'),
])
def test_bad_images_raise_one_line_errors(fields, words):
    with pytest.raises(ImageError) as info:
        image_to_rgb(*fields)
    assert words in str(info.value) and '\n' not in str(info.value)


def test_grasp_button_labels_then_commands_and_says_so():
    p = GuiPresenter()
    outgoing, line = p.grasp_pressed('pinch')
    assert outgoing == [Outgoing('label', grasp='pinch'),
                        Outgoing('command', action='grasp', grasp='pinch')]
    assert 'pinch grasp' in line and 'example' in line
    assert p.feedback.lines[-1] == line


def test_grasp_button_while_holding_another_grasp_is_a_correction():
    p = GuiPresenter()
    p.status_received('holding', 'cylindrical', 'emg', 'Holding cylindrical.', True)
    outgoing, line = p.grasp_pressed('tripod')
    assert outgoing[0].correction is True and 'correcting the cylindrical' in line
    outgoing, _ = p.grasp_pressed('cylindrical')    # same grasp again: not a correction
    assert outgoing[0].correction is False


def test_unknown_grasp_and_action_send_nothing():
    p = GuiPresenter()
    assert p.grasp_pressed('claw')[0] == []
    assert 'valid grasps' in p.feedback.lines[-1]
    assert p.action_pressed('dance')[0] == []
    assert p.action_pressed('grasp')[0] == []


def test_actions_and_text():
    p = GuiPresenter()
    for action in ('open', 'stop', 'power_down'):
        outgoing, line = p.action_pressed(action)
        assert outgoing == [Outgoing('command', action=action)] and line
    assert p.text_submitted('   ')[0] == []
    outgoing, _ = p.text_submitted('  perform a  tripod grasp ')
    assert outgoing == [Outgoing('text', text='perform a tripod grasp')]


def test_status_lines_only_on_change_and_refusals_shown():
    p = GuiPresenter()
    assert 'waiting for the hand controller' in p.status_text()
    text, line = p.status_received('powered_down', '', 'gui', 'Motors are off; refused the '
                                   'pinch grasp: send OPEN first.', False)
    assert 'powered down' in text and 'motors off' in text
    assert 'refused the pinch grasp' in line
    assert p.status_received('powered_down', '', 'gui', 'Motors are off; refused the '
                             'pinch grasp: send OPEN first.', False)[1] is None
    _, line = p.status_received('open', '', 'gui', '', True)
    assert 'the hand is open' in line


def test_prediction_view_and_bad_predictions():
    p = GuiPresenter()
    view = p.prediction_received('hook', [0.1, 0.1, 0.6, 0.1, 0.05, 0.05], 'v0002', 3.0)
    assert view.grasp == 'hook' and view.posteriors[2] == pytest.approx(0.6)
    assert '60%' in view.text and p.model_version == 'v0002'
    with pytest.raises(ValueError):
        p.prediction_received('hook', [0.5, 0.5], 'v0002')
    with pytest.raises(ValueError):
        p.prediction_received('hook', [float('nan')] * 6, 'v0002')
    assert p.prediction is view        # state intact
    assert p.prediction_received('?', [0, 0, 0, 0, 0.9, 0.1], '').grasp == 'pinch'


def test_nlu_model_and_retrain_texts():
    p = GuiPresenter()
    short, line = p.nlu_received('perform a tripod grasp', 'grasp', 'tripod', '', '', 0.93)
    assert 'tripod grasp' in short and '93%' in short
    short, line = p.nlu_received('grab the florp', '', '', 'parse', 'unknown word "florp"', 0)
    assert 'not understood' in short and 'florp' in line
    text, _ = p.model_received('v0004', 120, GRASPS, [1.0, 0.5, float('nan'), 1, 1, 1])
    assert 'v0004' in text and '120 examples' in text and '90%' in text


def test_retrain_busy_refuses_second_request_and_reports_result():
    now = [100.0]
    p = GuiPresenter(clock=lambda: now[0])
    assert p.retrain_progress().busy is False
    assert p.retrain_requested('adapt')[0] is True
    assert p.retrain_requested('full')[0] is False
    now[0] = 103.0
    assert p.retrain_progress() == p.retrain_progress() and '3 s' in p.retrain_progress().text
    view, line = p.retrain_finished(True, 'ok', 'v0005-adapt', [0.8] * 6, 2.5)
    assert not view.busy and 'v0005-adapt' in line and '80%' in line
    assert p.model_version == 'v0005-adapt'
    p.retrain_requested('full')
    view, line = p.retrain_finished(False, 'only 3 examples', '', [], 0.0)
    assert 'failed' in line and 'only 3 examples' in line and not view.busy
    p.retrain_requested('full')
    assert 'not running' in p.retrain_error('the trainer is not running')[1]
    assert p.retrain_started is None


def test_feedback_log_is_bounded():
    p = GuiPresenter(feedback_lines=5)
    for i in range(12):
        p.error(f'problem {i}')
    assert len(p.feedback.lines) == 5 and p.feedback.lines[-1].endswith('problem 11')
