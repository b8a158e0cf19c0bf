"""amph_msgs through rclpy: every message published and received, every service called.

Also checks that the named constants agree with amph_common's vocabulary.
"""

import array
import math
import threading

from amph_common import ACTIONS, GESTURES, GRASPS
from amph_common.testing import wait_until
from amph_msgs.msg import (EmgSamples, Gesture, GraspExample, GraspLabel, GraspModel,
                           GraspPrediction, HandCommand, HandStatus, Understanding)
from amph_msgs.srv import Calibrate, PlaceObject, Retrain
import numpy
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Image


def stamped(msg, sec, frame):
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = 123456789
    msg.header.frame_id = frame
    return msg


def prediction():
    return stamped(GraspPrediction(
        grasp_id=GraspPrediction.PINCH, grasp='pinch',
        posteriors=[0.05, 0.05, 0.1, 0.1, 0.6, 0.1], model_version='v0003-adapt',
        inference_ms=4.25), 17, 'palm_camera')


SAMPLES = [
    stamped(EmgSamples(sequence=2 ** 40 + 3, sample_rate_hz=200.0, channel_count=8,
                       data=[float(v) for v in range(-8, 8)]), 11, 'myo'),
    stamped(Gesture(gesture=Gesture.FIST, name='fist', confidence=0.875), 12, 'myo'),
    stamped(GraspExample(
        image=stamped(Image(height=2, width=3, encoding='rgb8', step=9,
                            data=list(range(18))), 13, 'palm_camera'),
        grasp='tripod', source='gui', object_name='031_spoon', has_prediction=True,
        prediction=prediction()), 14, ''),
    stamped(GraspLabel(grasp='lateral', source='nlu', correction=True), 15, ''),
    stamped(GraspModel(version='v0004-full', architecture='paper_mlp',
                       class_names=list(GRASPS), per_class_accuracy=[0.5, 0.25, 1.0, 0.0,
                                                                     0.75, float('nan')],
                       num_examples=321, weights=list(range(256)) * 4,
                       metrics_json='{"accuracy": 0.6}'), 16, ''),
    prediction(),
    stamped(HandCommand(action=HandCommand.GRASP, grasp='hook', source='test'), 18, ''),
    stamped(HandStatus(state=HandStatus.HOLDING, active_grasp='hook', source='emg',
                       message='holding a hook grasp', motors_enabled=True), 19, ''),
    stamped(Understanding(text='No, a pinch grasp', parse='(S (UH no) (NP (DT a) (JJ pinch)))',
                          groundings=["NP 'a pinch grasp' -> grasp:pinch p=0.97"],
                          action='grasp', grasp='pinch', correction=True,
                          failure=Understanding.FAILURE_GROUNDING,
                          failure_reason='best grounding p=0.41 is below 0.6',
                          confidence=0.41, runtime_ms=1.5), 20, ''),
]


def same(a, b):
    """Field-by-field equality (NaN == NaN, float32 rounding tolerated)."""
    if hasattr(a, 'get_fields_and_field_types'):
        return type(a) is type(b) and all(
            same(getattr(a, f), getattr(b, f)) for f in a.get_fields_and_field_types())
    if isinstance(a, (list, tuple, array.array, numpy.ndarray)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(a, numpy.floating):
        return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(float(b), rel=1e-6)
    return a == b


def differs_from_default(msg):
    """Every top-level field was given a non-default value."""
    default = type(msg)()
    return [f for f in msg.get_fields_and_field_types()
            if same(getattr(msg, f), getattr(default, f))]


@pytest.fixture(scope='module')
def ros():
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('amph_msgs_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown()
    thread.join(timeout=5)
    node.destroy_node()
    rclpy.shutdown(context=context)


def wait_for(predicate, timeout=10.0):
    return wait_until(predicate, timeout, period=0.02)


def test_samples_set_every_field():
    for msg in SAMPLES:
        assert differs_from_default(msg) == [], type(msg).__name__
    assert {type(m) for m in SAMPLES} == {EmgSamples, Gesture, GraspExample, GraspLabel,
                                          GraspModel, GraspPrediction, HandCommand, HandStatus,
                                          Understanding}


def test_every_message_round_trips(ros):
    received = {}
    subs, pubs = [], []
    for index, msg in enumerate(SAMPLES):
        topic = f'/amph_msgs_test/{type(msg).__name__}'
        subs.append(ros.create_subscription(
            type(msg), topic, lambda m, i=index: received.setdefault(i, m), QoSProfile(depth=10)))
        pubs.append(ros.create_publisher(type(msg), topic, QoSProfile(depth=10)))
    try:
        assert wait_for(lambda: all(p.get_subscription_count() for p in pubs))
        for pub, msg in zip(pubs, SAMPLES):
            pub.publish(msg)
        assert wait_for(lambda: len(received) == len(SAMPLES)), sorted(received)
        for index, msg in enumerate(SAMPLES):
            assert same(received[index], msg), type(msg).__name__
    finally:
        for entity in subs:
            ros.destroy_subscription(entity)
        for entity in pubs:
            ros.destroy_publisher(entity)


def retrain(request, response):
    response.success = request.mode == Retrain.Request.ADAPT
    response.message = f'adapted from the newest {request.newest}'
    response.version = 'v0005-adapt'
    response.per_class_accuracy = [0.5] * len(GRASPS)
    response.duration_s = 0.25
    return response


def place_object(request, response):
    response.success = request.object_name == '013_apple'
    response.message = f'{request.object_name} randomize={request.randomize} seed={request.seed}'
    return response


def calibrate(request, response):
    response.success = not request.realign_only
    response.message = ','.join(request.gestures) + f' {request.seconds_per_gesture:.1f}s'
    response.accuracy = len(request.gestures) / 10.0
    return response


@pytest.mark.parametrize('srv_type, handler, request_values, expected', [
    (Retrain, retrain, {'mode': Retrain.Request.ADAPT, 'newest': 12},
     {'success': True, 'message': 'adapted from the newest 12', 'version': 'v0005-adapt',
      'duration_s': 0.25}),
    (PlaceObject, place_object, {'object_name': '013_apple', 'randomize': True, 'seed': 7},
     {'success': True, 'message': '013_apple randomize=True seed=7'}),
    (Calibrate, calibrate, {'gestures': ['rest', 'fist', 'spread'],
                            'seconds_per_gesture': 2.5, 'realign_only': False},
     {'success': True, 'message': 'rest,fist,spread 2.5s', 'accuracy': 0.3}),
])
def test_every_service_is_callable(ros, srv_type, handler, request_values, expected):
    name = f'/amph_msgs_test/{srv_type.__name__.lower()}'
    service = ros.create_service(srv_type, name, handler)
    client = ros.create_client(srv_type, name)
    try:
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(srv_type.Request(**request_values))
        assert wait_for(future.done)
        response = future.result()
        for field, value in expected.items():
            assert same(getattr(response, field), value), field
    finally:
        ros.destroy_client(client)
        ros.destroy_service(service)


def _int_constants(cls):
    return {k: getattr(cls, k) for k in dir(cls) if k.isupper() and not k.startswith('_')
            and isinstance(getattr(cls, k), int)}


def test_constants_follow_the_vocabulary():
    assert _int_constants(GraspPrediction) == {g.upper(): i for i, g in enumerate(GRASPS)}
    assert _int_constants(HandCommand) == {a.upper(): i for i, a in enumerate(ACTIONS)}
    assert _int_constants(Gesture) == {g.upper(): i for i, g in enumerate(GESTURES)}
    assert len(GraspPrediction().posteriors) == len(GRASPS)
    assert _int_constants(Retrain.Request) == {'FULL': 0, 'ADAPT': 1, 'CONSOLIDATE': 2}
    states = {k: getattr(HandStatus, k) for k in dir(HandStatus)
              if k.isupper() and isinstance(getattr(HandStatus, k), str)}
    assert states == {k: k.lower() for k in ('OPEN', 'GRASPING', 'HOLDING', 'OPENING',
                                             'STOPPED', 'POWERED_DOWN', 'POWERING_DOWN')}
