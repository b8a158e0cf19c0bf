"""Grasp, action and gesture names: the one place that defines them and their order."""

#: The six grasps of the paper, in the order of GraspPrediction's constants and posteriors.
GRASPS = ('cylindrical', 'spherical', 'hook', 'lateral', 'pinch', 'tripod')
POWER_GRASPS = ('cylindrical', 'spherical', 'hook')
PRECISION_GRASPS = ('lateral', 'pinch', 'tripod')

#: HandCommand actions, in the order of HandCommand's constants.
ACTIONS = ('open', 'close', 'grasp', 'stop', 'power_down')

#: EMG gestures, in the order of Gesture's constants.
GESTURES = ('rest', 'fist', 'spread', 'wave_in', 'wave_out', 'tap')


def grasp_index(name):
    """Return the index of grasp `name` (case-insensitive); ValueError lists the valid ones."""
    key = str(name).strip().lower()
    if key not in GRASPS:
        raise ValueError(f'unknown grasp {name!r}; valid grasps: {", ".join(GRASPS)}')
    return GRASPS.index(key)
