"""Shared vocabulary of the AMPH workspace, in plain Python (no rclpy).

The message constants in amph_msgs (GraspPrediction.CYLINDRICAL, HandCommand.STOP,
Gesture.FIST, ...) use the same order; amph_msgs' tests check that they agree.
"""

from amph_common.vocabulary import (  # noqa: F401
    ACTIONS,
    GESTURES,
    GRASPS,
    POWER_GRASPS,
    PRECISION_GRASPS,
    grasp_index,
)
