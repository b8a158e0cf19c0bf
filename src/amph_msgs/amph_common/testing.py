"""Test support shared by every package: an isolated ROS domain with localhost-only discovery.

Use from a conftest.py::

    from amph_common.testing import isolate_ros_domain
    isolate_ros_domain()          # at import time, before rclpy.init()

or the context manager ``ros_domain()`` around a block. Plain Python: it only sets the
environment that rmw reads when a context is initialised, so parallel test runs on one
machine (colcon test, pytest tests/, CI) never see each other's nodes.
"""

import contextlib
import os

_HELD = []


def _claim_domain():
    """Reserve a free ROS domain id for this process (domain_coordinator, if available)."""
    try:
        import domain_coordinator
    except ImportError as exc:  # a missing dependency is a failure, not a silent skip
        raise RuntimeError(
            'domain_coordinator is not installed: run `make setup` '
            '(ros-jazzy-domain-coordinator)') from exc
    ctx = domain_coordinator.domain_id()
    value = ctx.__enter__()
    _HELD.append(ctx)
    return int(value)


def isolate_ros_domain():
    """Give this process its own ROS domain and localhost-only discovery; returns the id."""
    if 'AMPH_TEST_DOMAIN' in os.environ:
        domain = int(os.environ['AMPH_TEST_DOMAIN'])
    else:
        domain = _claim_domain()
        os.environ['AMPH_TEST_DOMAIN'] = str(domain)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    return domain


@contextlib.contextmanager
def ros_domain():
    """Context manager form of isolate_ros_domain(), restoring the environment after."""
    saved = {k: os.environ.get(k) for k in
             ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'AMPH_TEST_DOMAIN')}
    try:
        yield isolate_ros_domain()
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@contextlib.contextmanager
def ros_context():
    """Yield an rclpy Context of its own, initialised, and shut it down after the block."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.shutdown(context=ctx)


def wait_until(condition, timeout, period=0.01):
    """Poll `condition()` until it is truthy or `timeout` seconds pass; return its last value.

    The one polling loop of the tests, benchmarks and experiments (a deadline, never a bare
    sleep as the assertion).
    """
    import time
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(period)


class SpunNodes:
    """Spin each node of one rclpy context on its own executor thread, for multi-node tests.

    close() stops each thread (spinning.ExecutorThread: the loop ends, callbacks in flight
    finish, then the executor shuts down), destroys the nodes and shuts the context down, so
    a test leaves no rclpy state behind.
    """

    def __init__(self, context, nodes=()):
        self.context = context
        self.nodes, self.threads = [], []
        for node in nodes:
            self.add(node)

    def add(self, node, executor=None):
        """Spin `node` on `executor` (default: a new SingleThreadedExecutor) in a thread."""
        from rclpy.executors import SingleThreadedExecutor
        from amph_common.spinning import ExecutorThread
        executor = executor or SingleThreadedExecutor(context=self.context)
        executor.add_node(node)
        self.nodes.append(node)
        self.threads.append(ExecutorThread(executor, name=f'spin-{node.get_name()}').start())
        return node

    def close(self):
        import rclpy
        for thread in self.threads:
            thread.stop()
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
