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


def test_stop_leaves_no_submitted_handler_to_start_after_shutdown(capfd):
    # A MultiThreadedExecutor hands each ready callback to its thread pool; until a worker
    # starts it, it is not work in flight. Each start is delayed 0.2 s here, so stop() comes
    # between the hand-over and the start: started after executor.shutdown() the handler
    # triggers the destroyed guard condition ("never retrieved": InvalidHandle), which the
    # gesture node's test printed about one run in three.
    import gc
    context = Context()
    rclpy.init(context=context)
    node = _node(context, 'late_handlers')
    calls = []
    node.create_timer(0.05, lambda: calls.append(1))
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    pool_submit, handed = executor._executor.submit, threading.Event()

    def late_submit(fn, *args, **kwargs):
        def late():
            time.sleep(0.2)
            return fn(*args, **kwargs)
        handed.set()
        return pool_submit(late)
    executor._executor.submit = late_submit
    executor.add_node(node)
    spinner = ExecutorThread(executor).start()
    try:
        assert handed.wait(5.0)
        assert spinner.stop(timeout=5.0)
        node.destroy_node()
        time.sleep(0.4)                  # a handler left to start would have run by now
        del executor, spinner
        gc.collect()
    finally:
        rclpy.try_shutdown(context=context)
    assert 'never retrieved' not in capfd.readouterr().err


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
