"""The ros2 command's YAML <-> message conversion and type names, without a ROS graph."""

import array
import os
import sys
import time

import numpy
import pytest
import yaml

from ament_index_python.packages import get_package_share_directory

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..', 'tools', 'ros2cli'))

from amph_msgs.msg import GraspModel, GraspPrediction, HandCommand  # noqa: E402
from amph_ros2cli.interface_show import render  # noqa: E402
from amph_ros2cli.interfaces import get_message, get_service  # noqa: E402
from amph_ros2cli.yaml_msg import FieldError, message_to_yaml  # noqa: E402
from amph_ros2cli.yaml_msg import parse_values, set_message_fields  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from rcl_interfaces.msg import ParameterDescriptor  # noqa: E402
from shape_msgs.msg import SolidPrimitive  # noqa: E402


def test_short_and_full_type_names():
    assert get_message('std_msgs/String') is get_message('std_msgs/msg/String')
    assert get_message('amph_msgs/HandCommand') is HandCommand
    assert get_service('amph_msgs/Retrain').__name__ == 'Retrain'
    for bad in ('std_msgs/Strin', 'std_msgs', 'nopkg/msg/X', 'std_msgs/srv/String', ''):
        with pytest.raises(ValueError, match='The passed message type is invalid'):
            get_message(bad)
    with pytest.raises(ValueError, match='The passed service type is invalid'):
        get_service('amph_msgs/HandCommand')


def test_nested_fields_constants_and_stamps():
    msg = HandCommand()
    stamps = set_message_fields(msg, parse_values(
        "{header: {stamp: now, frame_id: wrist}, action: GRASP, grasp: pinch, source: cli}"))
    assert (msg.action, msg.grasp, msg.source) == (HandCommand.GRASP, 'pinch', 'cli')
    assert msg.header.frame_id == 'wrist' and msg.header.stamp.sec == 0
    assert len(stamps) == 1
    stamps[0](Time(sec=1234, nanosec=5))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1234, 5)
    auto = HandCommand()
    (setter,) = set_message_fields(auto, {'header': 'auto', 'action': 3})
    setter(Time(sec=int(time.time())))
    assert auto.header.stamp.sec > 0 and auto.action == HandCommand.STOP


def test_arrays_fixed_bounded_and_uint8_from_lists():
    model = GraspModel()
    set_message_fields(model, {'class_names': ['cylindrical', 'pinch'], 'weights': [0, 7, 255],
                               'per_class_accuracy': [0.5, 1]})
    assert isinstance(model.weights, array.array) and list(model.weights) == [0, 7, 255]
    assert model.class_names == ['cylindrical', 'pinch']
    assert list(model.per_class_accuracy) == [0.5, 1.0]
    pred = GraspPrediction()
    set_message_fields(pred, {'posteriors': [0.0, 0.1, 0.2, 0.3, 0.4, 0.0]})
    assert isinstance(pred.posteriors, numpy.ndarray)
    assert pred.posteriors[3] == pytest.approx(0.3)
    shape = SolidPrimitive()
    set_message_fields(shape, {'dimensions': [1.0, 2.0]})
    assert list(shape.dimensions) == [1.0, 2.0]
    desc = ParameterDescriptor()
    set_message_fields(desc, {'integer_range': [{'from_value': 1, 'to_value': 9, 'step': 2}]})
    assert desc.integer_range[0].to_value == 9


@pytest.mark.parametrize('msg_type, values, message', [
    (HandCommand, {'actoin': 1}, "'HandCommand' object has no attribute 'actoin'"),
    (HandCommand, {'header': {'stmp': 'now'}}, "'Header' object has no attribute 'stmp'"),
    (HandCommand, {'action': 256}, 'action: .*unsigned integer in \\[0, 255\\]'),
    (HandCommand, {'action': 'FIST'}, "action: no constant 'FIST' in HandCommand"),
    (HandCommand, {'action': 1.5}, 'action: expected an integer, got 1.5'),
    (HandCommand, {'header': {'stamp': {'sec': 'x'}}}, 'header.stamp.sec: invalid literal'),
    (GraspPrediction, {'posteriors': [1.0, 2.0]}, 'posteriors: expected exactly 6 elements'),
    (GraspModel, {'weights': [1, 300]}, 'weights: '),
    (GraspModel, {'weights': 5}, 'weights: expected a list'),
    (SolidPrimitive, {'dimensions': [1.0, 2.0, 3.0, 4.0]}, 'dimensions: at most 3 elements'),
    (HandCommand, {'header': 7}, 'header: value 7 is expected to be a dictionary'),
])
def test_bad_values_name_the_field(msg_type, values, message):
    msg = msg_type()
    before = message_to_yaml(msg)
    with pytest.raises((AttributeError, FieldError), match=message):
        set_message_fields(msg, values)
    if 'no attribute' not in message:
        assert before == message_to_yaml(msg_type())   # untouched fields keep their defaults


def test_parse_values_rejects_non_mappings():
    assert parse_values('') == {} and parse_values('{}') == {}
    assert parse_values('data: hello') == {'data': 'hello'}
    with pytest.raises(ValueError, match='needs to be a dictionary'):
        parse_values('[1, 2]')
    with pytest.raises(ValueError, match='not valid YAML'):
        parse_values('{a: [}')


def test_message_to_yaml_format_and_truncation():
    model = GraspModel(version='v3', class_names=['hook'], weights=list(range(200)))
    model.header.stamp.sec = 12
    text = message_to_yaml(model, truncate_length=128)
    assert text.startswith('header:\n  stamp:\n    sec: 12\n    nanosec: 0\n  frame_id: \'\'\n'
                           'version: v3\n')
    assert 'class_names:\n- hook\n' in text
    data = yaml.safe_load(text)
    assert list(data) == ['header', 'version', 'architecture', 'class_names',
                          'per_class_accuracy', 'num_examples', 'weights', 'metrics_json']
    assert data['weights'][:3] == [0, 1, 2] and len(data['weights']) == 129
    assert data['weights'][-1] == '...'
    assert len(yaml.safe_load(message_to_yaml(model))['weights']) == 200
    assert '<sequence type: uint8, length: 200>' in message_to_yaml(model, no_arr=True)
    pred = GraspPrediction(posteriors=[0.5, 0.5, 0, 0, 0, 0])
    assert yaml.safe_load(message_to_yaml(pred))['posteriors'] == [0.5, 0.5, 0, 0, 0, 0]
    assert '<array type: float[6]>' in message_to_yaml(pred, no_arr=True)


def test_interface_text_with_nested_types():
    lines = render('amph_msgs/msg/HandCommand')
    share = get_package_share_directory('amph_msgs')
    with open(os.path.join(share, 'msg', 'HandCommand.msg')) as stream:
        original = stream.read().rstrip('\n').split('\n')
    assert [line for line in lines if not line.startswith('\t')] == original
    header = lines.index('std_msgs/Header header')
    assert lines[header + 1:header + 5] == ['\tbuiltin_interfaces/Time stamp', '\t\tint32 sec',
                                            '\t\tuint32 nanosec', '\tstring frame_id']
    with pytest.raises(LookupError, match="Could not find the interface 'amph_msgs/Nope'"):
        render('amph_msgs/Nope')
    with pytest.raises(LookupError, match="Unknown package 'no_such_pkg'"):
        render('no_such_pkg/msg/X')
