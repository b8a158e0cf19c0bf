"""Vision nodes in one process: classifier hot-swap, collector, recorder, trainer, camera."""

import json
import os
import threading
import time

from amph_common.spinning import ExecutorThread
from amph_common.testing import wait_until
from amph_msgs.msg import GraspExample, GraspLabel, GraspModel, GraspPrediction, HandCommand
from amph_msgs.srv import Retrain
import numpy as np
import pytest
import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Image
from std_msgs.msg import String
import torch

from amph_perception.camera_node import CameraNode
from amph_perception.classifier_node import ClassifierNode, MODEL_QOS
from amph_perception.dataset_recorder_node import DatasetRecorderNode
from amph_perception.example_collector_node import ExampleCollectorNode
from amph_perception.trainer_node import TrainerNode
from amph_perception.vision.preprocess import EXPOSURE_PREPROCESSING, PREPROCESSING
from amph_perception.vision import PAPER_OBJECT_GRASPS, synthetic
from amph_perception.vision.dataset import list_examples
from amph_perception.vision.model_io import model_to_bytes, ModelInfo
from amph_perception.vision.models import build_model
from amph_perception.vision.preprocess import encode_png
from amph_perception.vision.retrain import CONSOLIDATE_EPOCHS
from amph_perception.vision.ros_convert import rgb_to_msg, stamp_ns

torch.set_num_threads(1)


# The ROS domain is this process's own (conftest.py: isolate_ros_domain, a domain id that
# domain_coordinator reserved): other nodes and tests on this machine must not feed these
# nodes frames, models or labels.


@pytest.fixture(scope='module')
def ros():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    executor = MultiThreadedExecutor(num_threads=4, context=ctx)
    helper = rclpy.create_node('vision_test_helper', context=ctx)
    executor.add_node(helper)
    spinner = ExecutorThread(executor).start()
    yield ctx, executor, helper
    spinner.stop()
    helper.destroy_node()
    rclpy.shutdown(context=ctx)


def wait_for(cond, timeout=30.0):
    return wait_until(cond, timeout, period=0.02)


def add(ros, node):
    ros[1].add_node(node)
    return node


def _model_msg(version, seed=0, weights=None):
    torch.manual_seed(seed)
    msg = GraspModel()
    msg.version = version
    msg.architecture = 'cnn'
    msg.class_names = ['cylindrical', 'spherical', 'hook', 'lateral', 'pinch', 'tripod']
    msg.weights = weights if weights is not None else model_to_bytes(
        build_model('cnn'), ModelInfo('cnn', version))
    return msg


def _frame(i, value=None, encoding='rgb8'):
    rng = np.random.default_rng(i)
    rgb = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8) if value is None else \
        np.full((60, 80, 3), value, np.uint8)
    msg = rgb_to_msg(rgb)
    msg.header.stamp.sec = 1000 + i
    msg.header.frame_id = 'palm_camera'
    if encoding != 'rgb8':
        msg.encoding = encoding
    return msg


def test_classifier_hot_swaps_mid_stream_without_dropping_frames(ros):
    ctx, executor, helper = ros
    node = add(ros, ClassifierNode(context=ctx))
    preds = []
    helper.create_subscription(GraspPrediction, '/grasp/prediction', preds.append,
                               QoSProfile(depth=200))
    img_pub = helper.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    model_pub = helper.create_publisher(GraspModel, '/grasp/model', MODEL_QOS)
    model_pub.publish(_model_msg('v0001-full', seed=1))
    assert wait_for(lambda: node.classifier is not None)
    assert wait_for(lambda: img_pub.get_subscription_count() >= 1)
    n = 60
    # At most three frames in flight (the sensor QoS keeps five), so a loaded machine does not
    # drop frames; a frame lost while the model is swapped still fails the wait.
    for i in range(n):
        if i == n // 2:
            model_pub.publish(_model_msg('v0002-adapt', seed=2))
        img_pub.publish(_frame(i))
        time.sleep(0.01)
        assert wait_for(lambda i=i: len(preds) >= i - 2), f'frame {i - 3} not classified'
    assert wait_for(lambda: len(preds) >= n), f'{len(preds)} of {n} frames classified'
    stamps = [p.header.stamp.sec - 1000 for p in preds]
    assert stamps == list(range(n))                 # every frame, in order, own stamp
    versions = [p.model_version for p in preds]
    switch = versions.index('v0002-adapt')
    assert set(versions[:switch]) == {'v0001-full'} and set(versions[switch:]) == {'v0002-adapt'}
    assert all(abs(sum(p.posteriors) - 1) < 1e-4 and p.grasp for p in preds)
    # Bad models and bad images: one warning each, state intact.
    model_pub.publish(_model_msg('v0003-bad', weights=b'\x80\x04 pickle bytes'))
    img_pub.publish(_frame(100, encoding='yuv422'))
    bad = _frame(101)
    bad.data = bad.data[:-7]
    img_pub.publish(bad)
    assert wait_for(lambda: node.rejected == 2)
    img_pub.publish(_frame(102))
    assert wait_for(lambda: preds[-1].header.stamp.sec == 1102)
    assert preds[-1].model_version == 'v0002-adapt' and node.classifier.version == 'v0002-adapt'
    executor.remove_node(node)
    node.destroy_node()
    # The model publisher is transient local: later tests must not receive its last model.
    helper.destroy_publisher(model_pub)
    helper.destroy_publisher(img_pub)


def test_collector_labels_the_decision_frame(ros):
    ctx, executor, helper = ros
    node = add(ros, ExampleCollectorNode(context=ctx))
    examples = []
    helper.create_subscription(GraspExample, '/grasp/example', examples.append,
                               QoSProfile(depth=10))
    reliable = QoSProfile(depth=10)
    img_pub = helper.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    pred_pub = helper.create_publisher(GraspPrediction, '/grasp/prediction', reliable)
    cmd_pub = helper.create_publisher(HandCommand, '/hand/command', reliable)
    label_pub = helper.create_publisher(GraspLabel, '/grasp/label', reliable)
    obj_pub = helper.create_publisher(
        String, '/sim/object', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    obj_pub.publish(String(data='062_dice'))
    assert wait_for(lambda: node.object_name == '062_dice')
    assert wait_for(lambda: img_pub.get_subscription_count() >= 1
                    and label_pub.get_subscription_count() >= 1)
    img_pub.publish(_frame(9, encoding='16UC1'))   # no store takes it: not buffered
    assert wait_for(lambda: node.rejected == 1)
    for i in range(3):
        img_pub.publish(_frame(i, value=10 * i))
    assert wait_for(lambda: len(node.core._frames) == 3)
    pred = GraspPrediction()
    pred.header = _frame(1).header
    pred.grasp, pred.grasp_id = 'spherical', 1
    pred_pub.publish(pred)
    assert wait_for(lambda: len(node.core._predictions) == 1)
    cmd_pub.publish(HandCommand(action=HandCommand.CLOSE, source='emg'))
    assert wait_for(lambda: node.core._decision is not None)
    for i in range(3, 6):                          # the view after the fingers closed
        img_pub.publish(_frame(i, value=10 * i))
    assert wait_for(lambda: len(node.core._frames) == 6)
    label_pub.publish(GraspLabel(grasp='fist', source='nlu'))     # refused
    label_pub.publish(GraspLabel(grasp='pinch', source='nlu', correction=True))
    assert wait_for(lambda: len(examples) == 1)
    ex = examples[0]
    assert ex.grasp == 'pinch' and ex.source == 'nlu' and ex.object_name == '062_dice'
    assert stamp_ns(ex.image.header.stamp) == stamp_ns(_frame(1).header.stamp)
    assert bytes(ex.image.data) == bytes(_frame(1, value=10).data)
    assert ex.has_prediction and ex.prediction.grasp == 'spherical'
    # A label naming a frame by stamp gets that frame.
    lab = GraspLabel(grasp='tripod', source='gui')
    lab.header.stamp.sec = 1004
    label_pub.publish(lab)
    assert wait_for(lambda: len(examples) == 2)
    assert examples[1].image.header.stamp.sec == 1004 and not examples[1].has_prediction
    time.sleep(0.2)
    assert node.sent == 2
    executor.remove_node(node)
    node.destroy_node()
    # its transient-local history must not reach the next test's recorder: wait until the
    # collector's writer has left the graph (rclpy may defer a spun node's destruction)
    assert wait_for(lambda: helper.count_publishers('/grasp/example') == 0)


def _example(rgb, obj, grasp=None, i=0):
    msg = GraspExample()
    msg.image = rgb_to_msg(rgb)
    msg.image.header.stamp.sec = 2000 + i
    msg.grasp = grasp or PAPER_OBJECT_GRASPS[obj]
    msg.source = 'test'
    msg.object_name = obj
    return msg


def test_recorder_and_trainer_store_retrain_and_publish(ros, tmp_path):
    ctx, executor, helper = ros
    rec = add(ros, DatasetRecorderNode(context=ctx, parameter_overrides=[
        rclpy.parameter.Parameter('dataset_dir', value=str(tmp_path / 'recorded'))]))
    trainer = add(ros, TrainerNode(context=ctx, parameter_overrides=[
        rclpy.parameter.Parameter('dataset_dir', value=str(tmp_path / 'trainer')),
        rclpy.parameter.Parameter('models_dir', value=str(tmp_path / 'models')),
        rclpy.parameter.Parameter('epochs', value=2),
        rclpy.parameter.Parameter('adapt_newest', value=4)]))
    models = []
    helper.create_subscription(GraspModel, '/grasp/model', models.append, MODEL_QOS)
    # As the example collector publishes: reliable, transient local (the recorder asks for it).
    pub = helper.create_publisher(GraspExample, '/grasp/example', QoSProfile(
        depth=50, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    client = helper.create_client(Retrain, '/trainer/retrain')
    assert client.wait_for_service(timeout_sec=10)
    assert wait_for(lambda: pub.get_subscription_count() >= 2)

    def call(mode, newest=0):
        fut = client.call_async(Retrain.Request(mode=mode, newest=newest))
        assert wait_for(fut.done, 60)
        return fut.result()
    res = call(Retrain.Request.FULL)
    assert not res.success and 'no stored examples' in res.message and models == []
    objects = ('013_apple', '009_gelatin_box')
    images, names = synthetic.make_set(6, 7, objects, size=(80, 60))
    for i, (img, obj) in enumerate(zip(images, names)):
        pub.publish(_example(img, obj, i=i))
    pub.publish(_example(images[0], '013_apple', grasp='fist'))
    assert wait_for(lambda: rec.stored == 12 and trainer.stored == 12), \
        (rec.stored, trainer.stored)
    time.sleep(0.2)
    assert len(list_examples(tmp_path / 'recorded')) == 12     # 'fist' refused by both
    recorded = list_examples(tmp_path / 'recorded')
    assert {e.object_name for e in recorded} == set(objects)
    assert recorded[0].meta['image_stamp_ns'] == 2000 * 10**9
    res = call(Retrain.Request.FULL)
    assert res.success and res.version == 'v0001-full' and len(res.per_class_accuracy) == 6
    assert wait_for(lambda: models and models[-1].version == 'v0001-full')
    assert models[-1].architecture == 'cnn' and len(models[-1].weights) > 1000
    # Responsive while training: an example sent during a (slowed) ADAPT is stored before
    # the training ends.
    real_adapt = trainer.engine.adapt
    release = threading.Event()

    def slow_adapt(newest=0):
        release.wait(20)
        return real_adapt(newest)
    trainer.engine.adapt = slow_adapt
    fut = client.call_async(Retrain.Request(mode=Retrain.Request.ADAPT, newest=4))
    time.sleep(0.3)
    pub.publish(_example(images[1], '013_apple', i=50))
    assert wait_for(lambda: trainer.stored == 13) and not fut.done()
    release.set()
    assert wait_for(fut.done, 60)
    assert fut.result().success and fut.result().version == 'v0002-adapt'
    trainer.engine.adapt = real_adapt
    assert any(m.version == 'v0002-adapt' for m in models)
    # The ADAPT is followed by a consolidation in the background: the full model trained
    # further on every stored example, published as the next version.
    assert wait_for(lambda: models[-1].version == 'v0003-consolidate', 60)
    assert json.loads(models[-1].metrics_json)['base_version'] == 'v0001-full'
    assert json.loads(models[-1].metrics_json)['n_train'] == 13
    assert sorted(os.listdir(tmp_path / 'models')) == [
        'v0001-full.safetensors', 'v0002-adapt.safetensors', 'v0003-consolidate.safetensors']
    res = call(Retrain.Request.CONSOLIDATE)
    assert res.success and res.version == 'v0004-consolidate'
    assert wait_for(lambda: models[-1].version == 'v0004-consolidate')
    res = call(7)
    assert not res.success and 'unknown mode' in res.message
    # A restarted trainer starts from the newest version.
    trainer2 = add(ros, TrainerNode(context=ctx, parameter_overrides=[
        rclpy.parameter.Parameter('dataset_dir', value=str(tmp_path / 'trainer')),
        rclpy.parameter.Parameter('models_dir', value=str(tmp_path / 'models')),
        rclpy.parameter.Parameter('consolidate_epochs', value=0)]))
    assert trainer2.engine.current[1].version == 'v0004-consolidate'
    assert trainer2.engine.consolidate_epochs == CONSOLIDATE_EPOCHS  # 0 refused: the default
    assert trainer2.engine.preprocessing == PREPROCESSING
    # The previous preprocessing stays reachable; an unknown one falls back with an error.
    trainer3 = add(ros, TrainerNode(context=ctx, parameter_overrides=[
        rclpy.parameter.Parameter('dataset_dir', value=str(tmp_path / 'trainer')),
        rclpy.parameter.Parameter('models_dir', value=str(tmp_path / 'models3')),
        rclpy.parameter.Parameter('preprocessing', value=EXPOSURE_PREPROCESSING)]))
    assert trainer3.engine.preprocessing == EXPOSURE_PREPROCESSING
    trainer4 = add(ros, TrainerNode(context=ctx, parameter_overrides=[
        rclpy.parameter.Parameter('dataset_dir', value=str(tmp_path / 'trainer')),
        rclpy.parameter.Parameter('models_dir', value=str(tmp_path / 'models4')),
        rclpy.parameter.Parameter('preprocessing', value='sharpest')]))
    assert trainer4.engine.preprocessing == PREPROCESSING
    for n in (rec, trainer, trainer2, trainer3, trainer4):
        executor.remove_node(n)
        n.destroy_node()


def test_camera_publishes_a_folder_and_survives_absent_device(ros, tmp_path):
    ctx, executor, helper = ros
    for i in range(3):
        (tmp_path / f'{i}.png').write_bytes(encode_png(np.full((48, 64, 3), 40 * i, np.uint8)))
    frames = []
    helper.create_subscription(Image, '/camera/image_raw', frames.append,
                               qos_profile_sensor_data)
    cam = add(ros, CameraNode(context=ctx, parameter_overrides=[
        rclpy.parameter.Parameter('source', value=str(tmp_path)),
        rclpy.parameter.Parameter('rate', value=50.0)]))
    assert wait_for(lambda: len(frames) >= 5)
    f = frames[0]
    assert (f.encoding, f.width, f.height, f.header.frame_id) == ('rgb8', 64, 48, 'palm_camera')
    assert {bytes(fr.data)[0] for fr in frames[:5]} >= {0, 40, 80}
    executor.remove_node(cam)
    cam.destroy_node()
    absent = add(ros, CameraNode(context=ctx, parameter_overrides=[
        rclpy.parameter.Parameter('source', value='/dev/video_amph_missing'),
        rclpy.parameter.Parameter('rate', value=50.0),
        rclpy.parameter.Parameter('reconnect_period', value=0.1)]))
    time.sleep(0.5)
    assert absent.published == 0 and not absent.source.is_open and rclpy.ok(context=ctx)
    executor.remove_node(absent)
    absent.destroy_node()
