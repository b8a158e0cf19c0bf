"""Motor driver core on gpiozero's MockFactory, with the tests driving the encoder pins."""

import math
import os

from amph_control.mock_hand import FirstOrderMotor, MockHand
from amph_control.motor_driver import (HardwareError, load_pin_map, make_pin_factory,
                                       MotorDriver, parse_pin_map, PinMapError)
from amph_control.postures import load_postures, MOTOR_NAMES
import pytest
import yaml

CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config')
PINS = os.path.join(CONFIG, 'pins.yaml')
LIMITS = load_postures(os.path.join(CONFIG, 'postures.yaml')).limits
DT = 0.005


def enable_wiring():
    """Return the default map plus L293D enable pins for index and middle (BCM 2, 3)."""
    with open(PINS, encoding='utf-8') as stream:
        data = yaml.safe_load(stream)
    data['motors']['index_flex']['enable'] = 2
    data['motors']['middle_flex']['enable'] = 3
    return data


def make(pin_map=None, models=None, wiring_signs=None, **kwargs):
    factory = make_pin_factory('mock')
    pin_map = pin_map or load_pin_map(PINS)
    options = dict(counts_per_rev=7.0, gear_ratio=100.0, stall_time_s=0.3,
                   setpoint_timeout_s=0.5)
    options.update(kwargs)
    driver = MotorDriver(pin_map, LIMITS, factory, **options)
    hand = MockHand(driver, factory, models=models, wiring_signs=wiring_signs)
    return driver, hand


class Clock:
    """Runs the driver and the pretend hand in lock-step."""

    def __init__(self, driver, hand):
        self.driver, self.hand, self.now, self.faults = driver, hand, 0.0, []

    def run(self, seconds, setpoints=None):
        for _ in range(int(round(seconds / DT))):
            self.now += DT
            if setpoints is not None:
                assert self.driver.set_setpoints([], setpoints, self.now) is None
            self.faults += self.driver.step(self.now)
            self.hand.advance(DT)


@pytest.fixture
def rig():
    driver, hand = make()
    yield driver, hand, Clock(driver, hand)
    driver.close()


def test_default_pin_map_fits_a_raspberry_pi():
    pin_map = load_pin_map(PINS)
    assert [p.name for p in pin_map] == list(MOTOR_NAMES)
    pins = [getattr(p, role) for p in pin_map
            for role in ('forward', 'backward', 'enable', 'encoder_a', 'encoder_b')]
    numbers = [p for p in pins if p is not None]
    assert len(numbers) == len(set(numbers)) == 24
    assert all(isinstance(p, int) and 2 <= p <= 27 for p in numbers)


@pytest.mark.parametrize('mutate, words', [
    (lambda d: d['motors'].pop('ring_flex'), 'ring_flex is missing'),
    (lambda d: d['motors']['index_flex'].update(backward=4), 'reuses pin GPIO4'),
    (lambda d: d['motors']['index_flex'].update(encoder_a=40), 'not a BCM pin'),
    (lambda d: d['motors'].update(wrist={}), 'unknown motor'),
    (lambda d: d['motors']['index_flex'].update(invert_motor='yes'), 'true or false'),
])
def test_bad_pin_maps_are_refused_with_one_line(mutate, words):
    with open(PINS, encoding='utf-8') as stream:
        data = yaml.safe_load(stream)
    mutate(data)
    with pytest.raises(PinMapError) as info:
        parse_pin_map(data)
    assert words in str(info.value) and '\n' not in str(info.value)


def test_unreadable_pin_map_is_one_line(tmp_path):
    with pytest.raises(PinMapError, match='cannot read pin map'):
        load_pin_map(str(tmp_path / 'absent.yaml'))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('motors: [unclosed\n')
    with pytest.raises(PinMapError, match='not valid YAML'):
        load_pin_map(str(bad))


def test_default_pin_factory_without_a_pi_suggests_mock():
    with pytest.raises(HardwareError) as info:
        make_pin_factory('default')
    assert 'pin_factory:=mock' in str(info.value) and '\n' not in str(info.value)
    with pytest.raises(HardwareError, match='must be one of'):
        make_pin_factory('bcm')


def test_motors_stay_off_until_the_first_setpoint(rig):
    driver, hand, clock = rig
    clock.run(0.1)
    assert hand.outputs() == [0.0] * 6


def test_pid_drives_each_motor_towards_its_target_in_the_right_direction(rig):
    driver, hand, clock = rig
    targets = [4.5, 6.0, 6.0, 6.0, 6.0, 1.2]
    assert driver.set_setpoints([], targets, clock.now) is None
    clock.now += DT
    driver.step(clock.now)
    outputs = hand.outputs()
    assert all(o > 0.5 for o in outputs), outputs          # winding in: forward
    for channel in driver.channels:                         # forward PWM, backward low
        assert hand.factory.pin(channel.pins.forward).state > 0.5
        assert hand.factory.pin(channel.pins.backward).state == 0
    clock.run(1.0, targets)
    _, positions, velocities, duties = driver.states()
    assert max(abs(p - t) for p, t in zip(positions, targets)) < 0.05
    assert max(abs(v) for v in velocities) < 0.5
    assert not clock.faults
    # and back: unwinding runs the bridge backwards
    clock.run(0.01, [0.0] * 6)
    assert all(o < -0.5 for o in hand.outputs())
    clock.run(1.0, [0.0] * 6)
    assert max(abs(p) for p in driver.states()[1]) < 0.05


def test_enable_pin_is_high_while_running_and_low_while_disabled():
    driver, hand = make(pin_map=parse_pin_map(enable_wiring()))
    try:
        clock = Clock(driver, hand)
        clock.run(0.02, [0.0, 0.5, 0.0, 0.0, 0.0, 0.0])
        index = driver.channels[1].pins
        duty = driver.channels[1].duty
        assert 0 < duty < 1
        assert hand.factory.pin(index.enable).state == 1
        assert hand.factory.pin(index.forward).state == pytest.approx(duty)
        assert hand.factory.pin(index.backward).state == 0
        clock.run(1.0, [0.0, 0.5, 0.0, 0.0, 0.0, 0.0])
        assert driver.states()[1][1] == pytest.approx(0.5, abs=0.03)
        driver.set_enabled(False)
        assert hand.factory.pin(index.enable).state == 0
        assert hand.factory.pin(driver.channels[2].pins.enable).state == 0
        driver.set_enabled(True)
        assert hand.factory.pin(index.enable).state == 1
    finally:
        driver.close()


def test_inverted_motor_wiring_is_corrected_by_invert_motor():
    data = yaml.safe_load(open(PINS, encoding='utf-8'))
    data['motors']['middle_flex']['invert_motor'] = True
    data['motors']['middle_flex']['invert_encoder'] = True
    signs = [1.0, 1.0, -1.0, 1.0, 1.0, 1.0]                 # middle motor wired backwards
    driver, hand = make(pin_map=parse_pin_map(data), wiring_signs=signs)
    try:
        clock = Clock(driver, hand)
        clock.run(1.0, [0.0, 0.0, 3.0, 0.0, 0.0, 0.0])
        assert driver.states()[1][2] == pytest.approx(3.0, abs=0.05)
        assert hand.outputs()[2] <= 0                        # it really ran "backward"
        assert hand.edges[2] < 0                             # and its count really fell
    finally:
        driver.close()


def test_stall_cuts_only_the_blocked_motor_and_reports_it():
    models = [FirstOrderMotor() for _ in MOTOR_NAMES]
    models[1].blocked_above = 1.0                           # an object stops the index
    driver, hand = make(models=models)
    try:
        clock = Clock(driver, hand)
        targets = [2.0] * 5 + [1.0]
        clock.run(0.25, targets)
        assert abs(hand.outputs()[1]) > 0.6 and not clock.faults
        clock.run(0.4, targets)
        assert len(clock.faults) == 1 and 'index_flex stalled' in clock.faults[0]
        outputs = hand.outputs()
        assert outputs[1] == 0.0
        assert driver.channels[1].stalled and not driver.channels[0].stalled
        assert driver.states()[1][0] == pytest.approx(2.0, abs=0.05)   # others carried on
        clock.run(0.3, targets)
        assert hand.outputs()[1] == 0.0 and len(clock.faults) == 1    # stays cut, once
        # asked to open, the stalled motor runs again (the other way)
        clock.run(0.8, [0.0] * 6)
        assert not driver.channels[1].stalled
        assert driver.states()[1][1] == pytest.approx(0.0, abs=0.05)
    finally:
        driver.close()


def test_stop_zeroes_every_motor_at_once_and_latches(rig):
    driver, hand, clock = rig
    targets = [4.0] * 5 + [1.5]
    clock.run(0.1, targets)
    assert all(o > 0.5 for o in hand.outputs()[:5])
    driver.stop()                                           # no control step needed
    assert hand.outputs() == [0.0] * 6
    clock.run(0.2, targets)                                 # setpoints keep coming
    assert hand.outputs() == [0.0] * 6
    frozen = driver.states()[1]
    driver.release()
    clock.run(0.2)                                          # released: holds where it is
    assert driver.states()[1] == pytest.approx(frozen, abs=0.1)
    assert max(p for p in driver.states()[1]) < 3.0


def test_disable_turns_motors_off_and_enable_holds(rig):
    driver, hand, clock = rig
    clock.run(0.5, [1.0] * 6)
    driver.set_enabled(False)
    assert hand.outputs() == [0.0] * 6
    clock.run(0.1, [3.0] * 5 + [1.0])
    assert hand.outputs() == [0.0] * 6
    driver.set_enabled(True)
    clock.run(0.2)
    assert driver.states()[1] == pytest.approx([1.0] * 6, abs=0.1)


def test_nan_setpoints_are_refused_whole(rig):
    driver, hand, clock = rig
    clock.run(0.5, [1.0] * 6)
    error = driver.set_setpoints([], [2.0, math.nan, 2.0, 2.0, 2.0, 1.0], clock.now)
    assert 'not finite' in error
    assert [c.setpoint for c in driver.channels] == [1.0] * 6
    assert 'unknown motor' in driver.set_setpoints(['wrist'], [1.0], clock.now)
    assert 'names but' in driver.set_setpoints(['index_flex'], [1.0, 2.0], clock.now)


def test_out_of_limit_targets_are_clamped_and_names_may_come_in_any_order(rig):
    driver, hand, clock = rig
    error = driver.set_setpoints(['thumb_rotation', 'index_flex'], [9.0, -3.0], clock.now)
    assert 'clamped' in error and 'thumb_rotation' in error
    by_name = {c.name: c.setpoint for c in driver.channels}
    assert by_name['thumb_rotation'] == LIMITS['thumb_rotation'][1]
    assert by_name['index_flex'] == LIMITS['index_flex'][0]
    assert by_name['thumb_flex'] is None


def test_lost_setpoints_hold_the_position():
    slow = [FirstOrderMotor(no_load_speed=2.0) for _ in MOTOR_NAMES]
    driver, hand = make(models=slow)
    try:
        clock = Clock(driver, hand)
        clock.run(0.1, [6.0] * 5 + [1.5])
        clock.run(0.45)                                    # the controller went silent
        assert not clock.faults
        moving = driver.states()[1]
        clock.run(0.1)
        assert any('holding position' in f for f in clock.faults)
        held = driver.states()[1]
        assert all(m < h < 2.0 for m, h in zip(moving[:5], held[:5]))   # not on to 6 rad
        clock.run(0.5)
        assert driver.states()[1] == pytest.approx(held, abs=0.1)
        assert driver.set_setpoints([], [3.0] * 5 + [1.0], clock.now) is None
        clock.run(0.2)
        assert all(p > h + 0.2 for p, h in zip(driver.states()[1][:5], held[:5]))
    finally:
        driver.close()


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match='gear_ratio'):
        make(gear_ratio=0.0)
    with pytest.raises(ValueError, match='stall_time_s'):
        make(stall_time_s=-1.0)


def test_a_held_up_control_loop_is_not_taken_for_a_stall():
    driver, hand = make(stall_time_s=0.3)
    try:
        clock = Clock(driver, hand)
        clock.run(0.02, [6.0] * 5 + [1.5])
        clock.now += 0.5                                   # the machine was busy: no steps
        clock.faults += driver.step(clock.now)
        clock.run(0.01, [6.0] * 5 + [1.5])
        assert not clock.faults and not any(c.stalled for c in driver.channels)
        clock.run(1.0, [6.0] * 5 + [1.5])
        assert driver.states()[1][1] == pytest.approx(6.0, abs=0.05)
    finally:
        driver.close()
