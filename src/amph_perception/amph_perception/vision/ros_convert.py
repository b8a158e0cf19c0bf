"""Conversions between sensor_msgs/amph_msgs messages and vision core types (no rclpy)."""

from amph_common import GRASPS
import numpy as np
from sensor_msgs.msg import Image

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
