"""The hand controller's state machine, driven directly (no ROS)."""

import math

from amph_common import GRASPS
from amph_control import hand_controller as hc
from amph_control.postures import load_postures
import pytest

TABLE = load_postures()


def controller(**kwargs):
    return hc.HandController(TABLE, now=0.0, **kwargs)


def run(ctrl, start, seconds, dt=0.02):
    """Step the ramp from `start` for `seconds`; return the time reached."""
    now = start
    for _ in range(int(round(seconds / dt))):
        now += dt
        ctrl.step(now)
    return now


def test_starts_open_and_enabled():
    ctrl = controller()
    status = ctrl.status()
    assert status.state == hc.OPEN and status.motors_enabled and status.active_grasp == ''
    assert ctrl.step(0.1) == TABLE['open'].targets


@pytest.mark.parametrize('grasp', GRASPS)
def test_grasp_ramps_at_the_posture_speed_then_holds(grasp):
    ctrl = controller()
    assert ctrl.command('grasp', grasp, 'gui', now=0.0) is None
    assert ctrl.status().state == hc.GRASPING and ctrl.status().active_grasp == grasp
    posture = TABLE[grasp]
    previous = ctrl.step(0.0)
    now = 0.0
    while ctrl.status().state == hc.GRASPING:
        now += 0.01
        current = ctrl.step(now)
        assert max(abs(c - p) for c, p in zip(current, previous)) <= posture.speed * 0.01 + 1e-9
        previous = current
        assert now < 5.0
    # Without motor measurements the pre-shape ends as soon as its ramp arrives.
    rotation = posture.targets[-1]
    preshape = rotation / posture.speed if rotation > TABLE.sequence.tolerance_rad else 0.0
    expected = preshape + max(posture.targets[:-1]) / posture.speed
    assert now == pytest.approx(expected, abs=0.03)
    assert ctrl.status().state == hc.HOLDING
    assert ctrl.step(now + 0.1) == posture.targets


def test_grasp_accepts_the_message_constant_and_odd_case():
    ctrl = controller()
    assert ctrl.command(2, ' Tripod ', 'cli') is None
    assert ctrl.status().active_grasp == 'tripod'


def test_close_uses_the_newest_confident_recent_prediction():
    ctrl = controller(confidence_threshold=0.6, max_prediction_age_s=1.0)
    ctrl.add_prediction('pinch', 0.9, stamp=9.0, now=9.0)
    ctrl.add_prediction('spherical', 0.8, stamp=9.5, now=9.5)
    ctrl.add_prediction('hook', 0.3, stamp=9.8, now=9.8)          # newest but unsure
    ctrl.command('close', source='emg', now=10.0)
    status = ctrl.status()
    assert status.active_grasp == 'spherical' and status.state == hc.GRASPING
    assert 'classifier' in status.message and '80%' in status.message
    assert status.source == 'emg'


def test_close_with_only_stale_predictions_falls_back_to_the_last_used_grasp():
    ctrl = controller(max_prediction_age_s=1.0)
    ctrl.command('grasp', 'lateral', 'gui', now=0.0)
    now = run(ctrl, 0.0, 2.0)
    ctrl.command('open', source='emg', now=now)
    now = run(ctrl, now, 1.0)
    assert ctrl.status().state == hc.OPEN
    ctrl.add_prediction('pinch', 0.95, stamp=now - 3.0, now=now)     # image too old
    ctrl.command('close', source='emg', now=now)
    status = ctrl.status()
    assert status.active_grasp == 'lateral'
    assert 's old' in status.message and 'last grasp' in status.message


def test_close_without_any_grasp_history_uses_the_default_or_refuses():
    ctrl = controller(default_grasp='cylindrical')
    ctrl.command('close', source='emg', now=1.0)
    assert ctrl.status().active_grasp == 'cylindrical'
    assert 'no grasp prediction yet' in ctrl.status().message
    ctrl = controller(default_grasp='')
    ctrl.command('close', source='emg', now=1.0)
    assert ctrl.status().state == hc.OPEN
    assert 'not closing' in ctrl.status().message


def test_close_unconfident_says_so():
    ctrl = controller(confidence_threshold=0.7)
    ctrl.add_prediction('hook', 0.5, stamp=1.0, now=1.0)
    ctrl.command('close', source='emg', now=1.1)
    assert 'not confident' in ctrl.status().message
    assert ctrl.status().active_grasp == 'cylindrical'


def test_wait_fallback_closes_when_a_confident_prediction_arrives():
    ctrl = controller(fallback='wait', wait_timeout_s=2.0)
    ctrl.command('close', source='emg', now=1.0)
    assert ctrl.status().state == hc.OPEN and 'waiting' in ctrl.status().message
    ctrl.add_prediction('tripod', 0.4, stamp=1.2, now=1.2)            # not yet
    assert ctrl.status().state == hc.OPEN
    ctrl.add_prediction('tripod', 0.9, stamp=1.5, now=1.5)
    assert ctrl.status().state == hc.GRASPING and ctrl.status().active_grasp == 'tripod'
    assert ctrl.status().source == 'emg'


def test_wait_fallback_gives_up_after_the_timeout():
    ctrl = controller(fallback='wait', wait_timeout_s=0.5)
    ctrl.command('close', source='emg', now=1.0)
    run(ctrl, 1.0, 1.0)
    assert 'not closing' in ctrl.status().message
    ctrl.add_prediction('tripod', 0.9, stamp=2.1, now=2.1)            # too late: no grasp
    assert ctrl.status().state == hc.OPEN


def test_override_executes_at_once_even_while_grasping():
    ctrl = controller()
    ctrl.command('grasp', 'cylindrical', 'emg', now=0.0)
    now = run(ctrl, 0.0, 0.2)
    ctrl.command('grasp', 'pinch', 'nlu', now=now)
    assert ctrl.status().active_grasp == 'pinch' and ctrl.status().source == 'nlu'
    now = run(ctrl, now, 2.0)
    assert ctrl.step(now) == TABLE['pinch'].targets


def test_close_while_holding_keeps_the_grasp():
    ctrl = controller()
    ctrl.command('grasp', 'hook', 'gui', now=0.0)
    now = run(ctrl, 0.0, 2.0)
    ctrl.add_prediction('pinch', 0.99, stamp=now, now=now)
    ctrl.command('close', source='emg', now=now)
    assert ctrl.status().active_grasp == 'hook' and 'already closed' in ctrl.status().message


def test_stop_freezes_at_the_measured_position_from_any_state():
    ctrl = controller()
    ctrl.command('grasp', 'cylindrical', 'emg', now=0.0)
    now = run(ctrl, 0.0, 0.3)
    ramped = ctrl.step(now)
    measured = tuple(0.8 * v for v in ramped)                      # motors lag
    ctrl.set_measured(measured, now)
    ctrl.command('stop', source='gui', now=now)
    assert ctrl.status().state == hc.STOPPED
    assert ctrl.step(now) == pytest.approx(measured)
    run(ctrl, now, 1.0)
    assert ctrl.step(now + 1.0) == pytest.approx(measured)       # stays frozen
    # any new command resumes
    ctrl.command('open', source='emg', now=now + 1.0)
    assert ctrl.status().state == hc.OPENING


def test_stop_without_recent_measurements_freezes_the_ramp():
    ctrl = controller(measured_timeout_s=0.2)
    ctrl.set_measured((0.0,) * 6, 0.0)
    ctrl.command('grasp', 'spherical', 'emg', now=0.0)
    now = run(ctrl, 0.0, 0.5)
    ramped = ctrl.step(now)
    ctrl.command('stop', source='cli', now=now)
    assert ctrl.step(now + 0.5) == pytest.approx(ramped)


@pytest.mark.parametrize('state_setup', ['open', 'grasping', 'holding', 'opening',
                                         'powering_down', 'stopped'])
def test_stop_is_accepted_in_every_moving_state(state_setup):
    ctrl = controller()
    now = 0.0
    if state_setup != 'open':
        ctrl.command('grasp', 'tripod', 'gui', now=now)
        duration = max(TABLE['tripod'].targets) / TABLE['tripod'].speed
        now = run(ctrl, now, 0.4 * duration if state_setup == 'grasping' else 2.0)
    if state_setup == 'opening':
        ctrl.command('open', source='emg', now=now)
        now = run(ctrl, now, 0.1)
    if state_setup == 'powering_down':
        ctrl.command('power_down', source='gui', now=now)
        now = run(ctrl, now, 0.1)
    if state_setup == 'stopped':
        ctrl.command('stop', source='gui', now=now)
    assert ctrl.status().state == state_setup
    before = ctrl.step(now)
    ctrl.command('stop', source='cli', now=now)
    assert ctrl.status().state == hc.STOPPED
    assert ctrl.step(now + 1.0) == pytest.approx(before)


def test_power_down_opens_then_disables_and_open_reenables():
    ctrl = controller()
    ctrl.command('grasp', 'cylindrical', 'gui', now=0.0)
    now = run(ctrl, 0.0, 2.0)
    ctrl.command('power_down', source='gui', now=now)
    assert ctrl.status().state == hc.POWERING_DOWN and ctrl.status().motors_enabled
    now = run(ctrl, now, 0.2)
    assert ctrl.status().motors_enabled                            # still opening
    now = run(ctrl, now, 1.0)
    status = ctrl.status()
    assert status.state == hc.POWERED_DOWN and not status.motors_enabled
    assert ctrl.step(now) == TABLE['open'].targets
    ctrl.command('stop', source='gui', now=now)
    assert ctrl.status().state == hc.POWERED_DOWN and not ctrl.status().motors_enabled
    ctrl.command('open', source='gui', now=now)
    assert ctrl.status().motors_enabled and ctrl.status().state == hc.OPEN


def test_a_grasp_reenables_after_power_down():
    ctrl = controller()
    ctrl.command('power_down', source='gui', now=0.0)
    now = run(ctrl, 0.0, 0.1)
    assert ctrl.status().state == hc.POWERED_DOWN
    ctrl.command('grasp', 'pinch', 'nlu', now=now)
    assert ctrl.status().motors_enabled and ctrl.status().state == hc.GRASPING


def test_bad_commands_are_refused_and_state_is_intact():
    ctrl = controller()
    ctrl.command('grasp', 'hook', 'gui', now=0.0)
    now = run(ctrl, 0.0, 0.2)
    before = (ctrl.status().state, ctrl.status().active_grasp, ctrl.step(now))
    assert 'unknown grasp' in ctrl.command('grasp', 'karate_chop', 'nlu', now=now)
    assert 'unknown action' in ctrl.command(9, '', 'cli', now=now)
    assert 'unknown action' in ctrl.command('dance', '', 'cli', now=now)
    assert (ctrl.status().state, ctrl.status().active_grasp, ctrl.step(now)) == before
    assert 'refused' in ctrl.status().message


def test_bad_predictions_and_measurements_are_ignored():
    ctrl = controller()
    assert 'unknown grasp' in ctrl.add_prediction('fist', 0.9, 1.0, 1.0)
    assert 'confidence' in ctrl.add_prediction('pinch', math.nan, 1.0, 1.0)
    assert 'confidence' in ctrl.add_prediction('pinch', 1.5, 1.0, 1.0)
    assert ctrl.predictions == []
    assert 'not finite' in ctrl.set_measured((math.nan,) * 6, 1.0)
    assert 'expected 6' in ctrl.set_measured((0.0,) * 5, 1.0)
    assert ctrl.measured is None


def test_zero_stamp_prediction_counts_as_now():
    ctrl = controller()
    ctrl.add_prediction('pinch', 0.9, stamp=0.0, now=50.0)
    ctrl.command('close', source='emg', now=50.2)
    assert ctrl.status().active_grasp == 'pinch'


def test_first_measurement_opens_from_where_the_hand_is():
    ctrl = controller()
    ctrl.set_measured((3.0, 3.0, 3.0, 3.0, 3.0, 1.0), 0.0)
    assert ctrl.status().state == hc.OPENING
    assert ctrl.step(0.0) == pytest.approx((3.0, 3.0, 3.0, 3.0, 3.0, 1.0))
    run(ctrl, 0.0, 1.0)
    assert ctrl.status().state == hc.OPEN
    ctrl.set_measured((2.0,) * 6, 1.0)                             # later ones do not jump
    assert ctrl.step(1.0) == TABLE['open'].targets


def test_status_version_changes_only_with_the_status():
    ctrl = controller()
    version = ctrl.version
    ctrl.step(0.1)
    assert ctrl.version == version
    ctrl.command('grasp', 'pinch', 'gui', now=0.1)
    assert ctrl.version == version + 1


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match='fallback'):
        controller(fallback='guess')
    with pytest.raises(ValueError, match='default_grasp'):
        controller(default_grasp='fist')
    with pytest.raises(ValueError, match='confidence_threshold'):
        controller(confidence_threshold=math.nan)


def test_power_down_disables_only_once_the_motors_are_measured_open():
    ctrl = controller(settle_tolerance_rad=0.1, settle_timeout_s=2.0)
    ctrl.command('grasp', 'cylindrical', 'gui', now=0.0)
    now = run(ctrl, 0.0, 2.0)
    ctrl.command('power_down', source='gui', now=now)
    lagging = (1.0,) * 5 + (0.3,)                       # the motors trail the ramp
    for _ in range(50):                                 # 1 s: the ramp is at zero by now
        now += 0.02
        ctrl.set_measured(lagging, now)
        ctrl.step(now)
    assert ctrl.step(now) == TABLE['open'].targets
    assert ctrl.status().state == hc.POWERING_DOWN and ctrl.status().motors_enabled
    ctrl.set_measured((0.05,) * 6, now)
    ctrl.step(now + 0.02)
    assert ctrl.status().state == hc.POWERED_DOWN and not ctrl.status().motors_enabled


def test_a_stuck_finger_cannot_keep_the_motors_on_forever():
    ctrl = controller(settle_timeout_s=0.5)
    ctrl.command('grasp', 'hook', 'gui', now=0.0)
    now = run(ctrl, 0.0, 2.0)
    ctrl.command('power_down', source='gui', now=now)
    stuck = (0.0, 3.0, 0.0, 0.0, 0.0, 0.0)
    states = []
    for _ in range(100):
        now += 0.02
        ctrl.set_measured(stuck, now)
        ctrl.step(now)
        states.append(ctrl.status().state)
    assert states[-1] == hc.POWERED_DOWN
    assert hc.POWERING_DOWN in states[30:]              # it did wait (ramp ~0.4 s + 0.5 s)


def test_opening_ends_when_measured_open():
    ctrl = controller()
    ctrl.command('grasp', 'tripod', 'gui', now=0.0)
    now = run(ctrl, 0.0, 2.0)
    ctrl.command('open', source='emg', now=now)
    for _ in range(40):
        now += 0.02
        ctrl.set_measured((2.0,) * 6, now)
        ctrl.step(now)
    assert ctrl.status().state == hc.OPENING
    ctrl.set_measured((0.0,) * 6, now)
    ctrl.step(now + 0.02)
    assert ctrl.status().state == hc.OPEN


def test_a_grasp_turns_the_thumb_first_and_flexes_once_it_is_measured_there():
    ctrl = controller()
    posture = TABLE['pinch']
    ctrl.set_measured((0.0,) * 6, now=0.0)
    ctrl.command('grasp', 'pinch', 'gui', now=0.0)
    assert 'pre-shaping' in ctrl.status().message
    now, measured = 0.0, [0.0] * 6
    while now < 0.4:                  # the thumb's setpoint gets there at 0.25 s
        now += 0.01
        setpoints = ctrl.step(now)
        assert setpoints[:5] == (0.0,) * 5            # no finger flexes yet
        measured[5] = max(0.0, setpoints[5] - 0.3)    # the motor lags 0.3 rad behind
        ctrl.set_measured(measured, now)
    assert setpoints[5] == posture.targets[5] and ctrl.state == hc.GRASPING
    measured[5] = posture.targets[5] - TABLE.sequence.tolerance_rad / 2   # there: flex
    ctrl.set_measured(measured, now)
    ctrl.step(now + 0.01)
    assert 'closing' in ctrl.status().message
    setpoints = ctrl.step(now + 0.11)
    assert setpoints[1] == pytest.approx(posture.speed * 0.1, abs=1e-6)
    assert setpoints[0] > 0.0


def test_a_blocked_thumb_flexes_the_fingers_after_the_pre_shape_timeout():
    ctrl = controller()
    ctrl.set_measured((0.0,) * 6, now=0.0)
    ctrl.command('grasp', 'tripod', 'gui', now=0.0)
    now = 0.0
    while ctrl.step(now)[1] == 0.0:
        now += 0.01
        ctrl.set_measured((0.0,) * 6, now)           # the thumb never moves
        assert now < 2.0
    arrived = TABLE['tripod'].targets[5] / TABLE['tripod'].speed
    assert now == pytest.approx(arrived + TABLE.sequence.timeout_s, abs=0.03)


def test_a_grasp_with_the_thumb_already_there_flexes_at_once():
    ctrl = controller()
    ctrl.command('grasp', 'hook', 'gui', now=0.0)     # hook: no opposition
    assert 'pre-shaping' not in ctrl.status().message
    assert ctrl.step(0.1)[1] == pytest.approx(TABLE['hook'].speed * 0.1)


@pytest.mark.parametrize('action', ['stop', 'power_down', 'open'])
def test_stop_power_down_and_open_pre_empt_the_pre_shape(action):
    ctrl = controller()
    ctrl.set_measured((0.0,) * 6, now=0.0)
    ctrl.command('grasp', 'cylindrical', 'gui', now=0.0)
    now = run(ctrl, 0.0, 0.06)
    ctrl.set_measured(ctrl.step(now), now)
    ctrl.command(action, source='test', now=now)
    later = run(ctrl, now, 2.0)
    setpoints = ctrl.step(later)
    assert setpoints[:5] == (0.0,) * 5                # the fingers never flexed
    if action == 'stop':
        assert ctrl.state == hc.STOPPED and 0.0 < setpoints[5] < 0.8
    else:
        assert setpoints == TABLE['open'].targets


def test_sequence_entry_is_validated():
    from amph_control.postures import parse_postures, PostureError
    import yaml
    from amph_control.postures import default_path
    data = yaml.safe_load(open(default_path(), encoding='utf-8'))
    for bad in ({'preshape': ['elbow']}, {'timeout_s': -1}, {'tolerance_rad': 'x'}, [1]):
        data['sequence'] = bad
        with pytest.raises(PostureError, match='sequence'):
            parse_postures(data)
    del data['sequence']
    assert parse_postures(data).sequence.preshape == ('thumb_rotation',)
