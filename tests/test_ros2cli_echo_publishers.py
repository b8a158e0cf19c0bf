"""`ros2 topic echo` chooses its QoS from the publishers, also when a subscriber came first."""

import argparse
import os
import sys
import time

from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..', 'tools', 'ros2cli'))

from amph_ros2cli import topic_echo  # noqa: E402


class Info:
    """What get_publishers_info_by_topic returns, reduced to the QoS."""

    def __init__(self, profile):
        self.qos_profile = profile


class Graph:
    """A node whose graph learns of the latched publisher `delay` s after the topic's type."""

    def __init__(self, delay):
        self.start = time.monotonic()
        self.delay = delay

    def get_topic_names_and_types(self):
        """Know the type at once, from the topic's subscriber."""
        return [('/hand/status', ['amph_msgs/msg/HandStatus'])]

    def get_publishers_info_by_topic(self, topic):
        """Know the transient-local publisher only after the delay."""
        if time.monotonic() - self.start < self.delay:
            return []
        return [Info(QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                                durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))]


def args():
    """Echo's options with no --qos-* given."""
    return argparse.Namespace(qos_depth=None, qos_reliability=None, qos_durability=None)


def test_a_latched_publisher_found_after_the_type_is_subscribed_latched(monkeypatch):
    monkeypatch.setattr(topic_echo, 'spin_for', lambda node, seconds: time.sleep(seconds))
    node = Graph(delay=0.3)
    assert topic_echo.wait_for_topic_type(node, '/hand/status', 1.0)
    infos = topic_echo.wait_for_publishers(node, '/hand/status', 1.0)
    assert len(infos) == 1
    profile = topic_echo.choose_qos(node, '/hand/status', args())
    assert profile.durability == QoSDurabilityPolicy.TRANSIENT_LOCAL
    assert profile.reliability == QoSReliabilityPolicy.RELIABLE


def test_no_publisher_gives_up_after_the_timeout(monkeypatch):
    monkeypatch.setattr(topic_echo, 'spin_for', lambda node, seconds: time.sleep(seconds))
    began = time.monotonic()
    assert topic_echo.wait_for_publishers(Graph(delay=60), '/hand/status', 0.3) == []
    assert 0.3 <= time.monotonic() - began < 1.0
