"""The posture table: the shipped one is complete and within limits; bad tables are refused."""

import copy
import math

from amph_common import GRASPS
from amph_control.postures import (default_path, load_postures, MOTOR_NAMES, parse_postures,
                                   PostureError)
import pytest
import yaml

with open(default_path(), encoding='utf-8') as _stream:
    SHIPPED = yaml.safe_load(_stream)


def test_shipped_table_has_open_and_every_grasp_within_limits():
    table = load_postures()
    assert set(('open',) + GRASPS) <= set(table.names())
    for name in ('open',) + GRASPS:
        posture = table[name]
        assert len(posture.targets) == len(MOTOR_NAMES)
        assert posture.speed > 0
        for motor, value in zip(MOTOR_NAMES, posture.targets):
            low, high = table.limits[motor]
            assert low <= value <= high, (name, motor, value)


def test_shipped_grasps_flex_more_than_open():
    table = load_postures()
    open_targets = table['open'].targets
    for grasp in GRASPS:
        flex = table[grasp].targets[:5]
        assert sum(flex) > sum(open_targets[:5]), grasp


def test_lookup_is_case_insensitive_and_unknown_names_list_the_valid_ones():
    table = load_postures()
    assert table[' Tripod '] is table['tripod']
    assert 'pinch' in table and 'fist' not in table
    with pytest.raises(KeyError, match='valid'):
        table['fist']


def test_clamp_limits_targets_and_refuses_nan():
    table = load_postures()
    assert table.clamp([-1.0, 3.0, 99.0, 0.0, 0.0, 5.0]) == (0.0, 3.0, 7.0, 0.0, 0.0, 1.6)
    with pytest.raises(ValueError, match='not finite'):
        table.clamp([0.0, math.nan, 0.0, 0.0, 0.0, 0.0])


def broken(change):
    data = copy.deepcopy(SHIPPED)
    change(data)
    return data


@pytest.mark.parametrize('change, words', [
    (lambda d: d['postures'].pop('hook'), "posture 'hook' is missing"),
    (lambda d: d['postures'].pop('open'), "posture 'open' is missing"),
    (lambda d: d['postures']['pinch'].update(targets=[4.0, 4.5, 0.0, 0.0, 0.0, 2.5]),
     'pinch.thumb_rotation = 2.5 is outside'),
    (lambda d: d['postures']['pinch'].update(targets=[4.0, 4.5, 0.0]), 'must list 6'),
    (lambda d: d['postures']['pinch'].update(targets=[True, 4.5, 0, 0, 0, 1]), 'outside'),
    (lambda d: d['postures']['tripod'].update(speed=0), 'speed must be a number > 0'),
    (lambda d: d['postures']['tripod'].update(speed='fast'), 'speed must be a number > 0'),
    (lambda d: d['postures'].update(tripod=[1, 2]), 'must be a mapping'),
    (lambda d: d.update(postures=[1, 2]), 'postures must be a mapping'),
    (lambda d: d['limits'].update(index_flex=[7.0, 0.0]), 'low < high'),
    (lambda d: d.update(limits=None), 'limits must map'),
    (lambda d: d.update(motors=['a', 'b']), 'motors must be'),
    (lambda d: d.update(motors=3), 'motors must be'),
])
def test_bad_tables_are_refused_with_one_line(change, words):
    with pytest.raises(PostureError) as info:
        parse_postures(broken(change), source='t.yaml')
    message = str(info.value)
    assert words in message and message.startswith('t.yaml') and '\n' not in message


def test_unreadable_files_are_one_line(tmp_path):
    with pytest.raises(PostureError, match='cannot read'):
        load_postures(str(tmp_path / 'absent.yaml'))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('postures: {open: [\n')
    with pytest.raises(PostureError, match='not valid YAML'):
        load_postures(str(bad))
    with pytest.raises(PostureError, match='expected a mapping'):
        parse_postures([1, 2, 3])
