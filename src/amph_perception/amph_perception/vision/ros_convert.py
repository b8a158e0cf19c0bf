"""Conversions between sensor_msgs/amph_msgs messages and vision core types (no rclpy)."""

from amph_common import GRASPS
import numpy as np
from sensor_msgs.msg import Image

from amph_perception.vision.dataset import example_key
from amph_perception.vision.preprocess import image_from_fields


def stamp_ns(stamp):
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def msg_to_rgb(msg):
    """Return the RGB array of a sensor_msgs/Image (ValueError if unsupported)."""
    return image_from_fields(msg.encoding, msg.height, msg.width, msg.step, msg.data)


def rgb_to_msg(rgb, header=None):
    """Return a sensor_msgs/Image (rgb8) of an RGB uint8 array."""
    arr = np.ascontiguousarray(rgb, dtype=np.uint8)
    msg = Image()
    if header is not None:
        msg.header = header
    msg.height, msg.width = int(arr.shape[0]), int(arr.shape[1])
    msg.encoding = 'rgb8'
    msg.is_bigendian = 0
    msg.step = int(arr.shape[1] * 3)
    msg.data = arr.tobytes()
    return msg


def prediction_to_dict(pred):
    """Return a JSON-able dict of an amph_msgs/GraspPrediction."""
    return {'grasp': pred.grasp, 'grasp_id': int(pred.grasp_id),
            'posteriors': {g: float(p) for g, p in zip(GRASPS, pred.posteriors)},
            'model_version': pred.model_version, 'image_stamp_ns': stamp_ns(pred.header.stamp)}


def example_meta(msg):
    """Return the sidecar metadata of an amph_msgs/GraspExample."""
    meta = {'source': msg.source, 'object': msg.object_name or None,
            'image_stamp_ns': stamp_ns(msg.image.header.stamp),
            'example_stamp_ns': stamp_ns(msg.header.stamp),
            'frame_id': msg.image.header.frame_id,
            'prediction': prediction_to_dict(msg.prediction) if msg.has_prediction else None}
    return meta


def store_example(store, msg):
    """Store an amph_msgs/GraspExample in a DatasetStore; ValueError when refused."""
    rgb = msg_to_rgb(msg.image)
    return store.add(rgb, msg.grasp, example_meta(msg))


class ExampleIntake:
    """Stores /grasp/example messages in a DatasetStore, each once.

    The example collector publishes transient local with a history, so a subscriber that
    (re)starts receives examples again; those already on disk (same example and image stamp,
    read from the sidecars at start) are skipped. Used by the dataset recorder and the trainer.
    """

    def __init__(self, store):
        """Read the keys of what `store` holds already."""
        self.store = store
        self.known = store.stored_keys()
        self.stored = 0
        self.duplicates = 0

    def take(self, msg):
        """Store `msg` unless known; return (kind, line): kind is stored, duplicate or refused."""
        key = example_key({'example_stamp_ns': stamp_ns(msg.header.stamp),
                           'image_stamp_ns': stamp_ns(msg.image.header.stamp)})
        if key is not None and key in self.known:
            self.duplicates += 1
            return 'duplicate', f'example {msg.grasp}@{key[0]} already stored: skipped'
        try:
            ex = store_example(self.store, msg)
        except (ValueError, OSError) as exc:
            return 'refused', f'example refused: {exc}'
        if key is not None:
            self.known.add(key)
        self.stored += 1
        return 'stored', f'stored {ex.grasp}/{ex.id}'


def example_qos(depth):
    """Return the QoS of /grasp/example: reliable, transient local, `depth` of history."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=max(1, int(depth)), reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def log_intake(logger, kind, line):
    """Log an ExampleIntake result: refusals as warnings, the rest as info.

    Two call sites, not one: rclpy refuses a second severity from the same line of code
    (ValueError), which killed the recorder and the trainer on a refusal after a store.
    """
    if kind == 'refused':
        logger.warning(line)
    else:
        logger.info(line)
