"""amph_common.spinning.ExecutorThread: stopping waits for callbacks in flight.

The demo's driver and the GUI destroy their node right after stopping its executor thread;
with rclpy's own executor.shutdown() a callback still running then failed inside the
destroyed node (the demo printed "The following exception was never retrieved: cannot use
Destroyable because destruction was requested").
"""

import threading
import time

from amph_common.spinning import ExecutorThread
import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String


def _node(context, name):
    return Node(name, context=context)


def test_stop_waits_for_a_running_callback_of_a_multithreaded_executor():
    context = Context()
    rclpy.init(context=context)
    node = _node(context, 'slow_callback')
    started, finished, errors = threading.Event(), threading.Event(), []

    def slow():
        started.set()
        time.sleep(0.4)
        try:  # touches the node: fails if the node was destroyed under it
            node.get_clock().now()
            pub.publish(String(data='done'))
        except Exception as exc:  # noqa: BLE001 - recorded and asserted below
            errors.append(exc)
        finished.set()

    pub = node.create_publisher(String, 'spinning_test', 1)
    timer = node.create_timer(0.01, slow)
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    executor.add_node(node)
    spinner = ExecutorThread(executor).start()
    try:
        assert started.wait(5.0)
        timer.cancel()
        assert spinner.stop(timeout=5.0)
        assert finished.is_set(), 'stop() returned while the callback still ran'
        assert not spinner.alive
        node.destroy_node()
        assert errors == []
    finally:
        rclpy.try_shutdown(context=context)


def test_spins_until_stopped_and_ends_when_the_context_is_shut_down_elsewhere():
    context = Context()
    rclpy.init(context=context)
    node = _node(context, 'ticker')
    ticks = []
    node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = ExecutorThread(executor).start()
    try:
        deadline = time.monotonic() + 5.0
        while len(ticks) < 5 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(ticks) >= 5, 'the executor spins its timer'
        rclpy.shutdown(context=context)          # from outside the thread
        deadline = time.monotonic() + 5.0
        while spinner.alive and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not spinner.alive, 'the loop ends with its context'
        spinner.stop(timeout=1.0)                # still safe afterwards
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
