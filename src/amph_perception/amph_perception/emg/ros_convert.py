"""ROS plumbing of the EMG stream (the core modules beside it import no rclpy)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def stream_qos(depth=100):
    """Return the QoS of /emg/raw: sensor data (best effort, volatile) with a deep queue.

    A Myo sends a 2-sample packet every 10 ms; rclpy's sensor-data profile keeps 5 messages,
    50 ms, which a busy executor overruns (samples lost, windows emptied). 100 is one second.
    """
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
