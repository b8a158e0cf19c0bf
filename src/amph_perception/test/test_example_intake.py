"""ExampleIntake: what the recorder and the trainer do with each /grasp/example."""

from amph_msgs.msg import GraspExample
import numpy as np

from amph_perception.vision.dataset import DatasetStore
from amph_perception.vision.ros_convert import ExampleIntake, rgb_to_msg


def example(grasp, sec, image_sec):
    msg = GraspExample(grasp=grasp, source='gui')
    msg.header.stamp.sec = sec
    msg.image = rgb_to_msg(np.full((60, 80, 3), sec % 255, np.uint8))
    msg.image.header.stamp.sec = image_sec
    return msg


def test_each_example_is_stored_once_even_across_restarts(tmp_path):
    intake = ExampleIntake(DatasetStore(str(tmp_path)))
    assert intake.take(example('pinch', 10, 9))[0] == 'stored'
    assert intake.take(example('pinch', 10, 9))[0] == 'duplicate'   # re-sent history
    assert intake.take(example('pinch', 11, 9))[0] == 'stored'      # a new label, same frame
    restarted = ExampleIntake(DatasetStore(str(tmp_path)))
    kinds = [restarted.take(example('pinch', s, 9))[0] for s in (10, 11, 12)]
    assert kinds == ['duplicate', 'duplicate', 'stored']
    assert len(DatasetStore(str(tmp_path))) == 3
    assert (restarted.stored, restarted.duplicates) == (1, 2)


def test_bad_label_is_refused_in_one_line_and_nothing_is_stored(tmp_path):
    intake = ExampleIntake(DatasetStore(str(tmp_path)))
    kind, line = intake.take(example('fist', 10, 9))
    assert kind == 'refused' and 'fist' in line and '\n' not in line
    assert len(DatasetStore(str(tmp_path))) == 0 and intake.stored == 0


def test_a_refusal_after_a_store_is_logged_not_raised(tmp_path):
    from rclpy.logging import get_logger

    from amph_perception.vision.ros_convert import log_intake
    intake = ExampleIntake(DatasetStore(str(tmp_path)))
    logger = get_logger('test_intake_log_severities')
    for msg in (example('pinch', 10, 9), example('fist', 11, 9), example('pinch', 10, 9),
                example('tripod', 12, 9), example('banana', 13, 9)):
        log_intake(logger, *intake.take(msg))   # rclpy raised on the second severity
    assert (intake.stored, intake.duplicates) == (2, 1)
