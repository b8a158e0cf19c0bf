"""Test support: real rclpy nodes in one process, spun in a background thread."""

import threading
import time

from amph_common.spinning import ExecutorThread
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


class Harness:
    """A fresh Context with an executor spinning in a thread; add nodes, wait on conditions."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self.lock = threading.Lock()
        self._spinner = ExecutorThread(self.executor).start()

    def add(self, node):
        """Add a node to the executor and return it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def wait_for(self, condition, timeout=5.0, period=0.005):
        """Poll `condition` until true or the deadline; return its last value."""
        deadline = time.monotonic() + timeout
        while True:
            value = condition()
            if value or time.monotonic() > deadline:
                return value
            time.sleep(period)

    def close(self):
        """Stop spinning, destroy the nodes and shut the context down."""
        self._spinner.stop()
        for node in self.nodes:
            node.destroy_node()
        rclpy.shutdown(context=self.context)
