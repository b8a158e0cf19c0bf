"""Vision core of the grasp classifier (no rclpy).

preprocess: image conversion and the one preprocessing path (80x60 RGB full view and the
native-resolution centre of the 160x120 frame, auto-exposed, normalised); models: the paper's
MLP and the default CNN; model_io: safetensors (de)serialisation; classifier: inference;
dataset: the example store; collector: label-to-frame pairing; trainer: training, evaluation
and fast adaptation; camera: frame sources over OpenCV.
"""

#: Objects of the paper and the grasp the paper assigns to each.
PAPER_OBJECT_GRASPS = {
    '013_apple': 'spherical',
    '025_mug': 'cylindrical',
    '019_pitcher_base': 'hook',
    '009_gelatin_box': 'lateral',
    '031_spoon': 'tripod',
    '062_dice': 'pinch',
    '011_banana': 'tripod',
}
