"""`ros2 topic pub --once` waits for every subscriber being discovered, not only the first."""

import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..', 'tools', 'ros2cli'))

from amph_ros2cli.topic_pub import _wait_for_subscriptions  # noqa: E402


class Publisher:
    """A publisher whose matched subscriptions appear at the given delays (s)."""

    def __init__(self, delays):
        self.start = time.monotonic()
        self.delays = delays

    def get_subscription_count(self):
        """Count the subscriptions matched so far."""
        return sum(time.monotonic() - self.start >= d for d in self.delays)


def test_a_second_subscriber_matched_later_is_waited_for():
    pub = Publisher([0.0, 0.3])     # the simulator first, the hand controller 0.3 s later
    assert _wait_for_subscriptions(pub, 1, None, settle=0.5) is None
    assert pub.get_subscription_count() == 2   # the old loop returned at the first match


def test_the_wait_is_bounded_and_nothing_waits_without_a_wanted_count():
    pub = Publisher([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    began = time.monotonic()
    assert _wait_for_subscriptions(pub, 1, 0.5, settle=0.5) is None
    assert time.monotonic() - began < 0.7            # --max-wait-time-secs bounds it
    began = time.monotonic()
    assert _wait_for_subscriptions(Publisher([5.0]), 0, None) is None
    assert time.monotonic() - began < 0.1            # -w 0 publishes at once
    assert _wait_for_subscriptions(Publisher([]), 1, 0.2).startswith('Timed out')
