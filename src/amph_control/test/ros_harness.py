"""Test support: real rclpy nodes in one process, spun in a background thread."""

import threading
import time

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
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._running = True
        self._thread.start()

    def _spin(self):
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutting down
                if not self._running:
                    return
                raise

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
        self._running = False
        self._thread.join(timeout=5.0)
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)
