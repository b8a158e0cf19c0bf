"""EMG core of amph_perception: features, gesture classifier, re-alignment, sources.

Plain Python (numpy, scikit-learn); no rclpy. The nodes emg_source_node and gesture_node
wrap it.
"""
