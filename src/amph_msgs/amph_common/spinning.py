"""Spin an rclpy executor on a background thread, and stop it without a teardown race.

The demo's driver, the operator GUI and the multi-node tests each spin their nodes on a
thread of their own while another thread does the work. Stopping such a thread by calling
``executor.shutdown()`` while it is inside ``spin()`` races with it: shutdown destroys the
executor's guard condition while the spinning thread may still trigger it ("cannot use
Destroyable because destruction was requested", an InvalidHandle in the thread), and in the
rclpy of these wheels ``shutdown()`` does not wait for callbacks still running (it sets
``_is_shutdown`` just before it tests it), so a node destroyed right after can fail inside
a callback of a MultiThreadedExecutor ("The following exception was never retrieved").

ExecutorThread spins with ``spin_once`` in a loop that ``stop()`` ends; stop() then waits
for the callbacks in flight, and only then shuts the executor down, so the node can be
destroyed safely after it. rclpy is imported only when a thread is started.
"""

import threading


class ExecutorThread:
    """One executor spun on a daemon thread; stop() ends it in a safe order."""

    #: How long one spin_once waits for work (s): the most stop() waits for the loop.
    PERIOD = 0.05

    def __init__(self, executor, name='amph-spin'):
        self.executor = executor
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)

    def start(self):
        """Start spinning; returns self."""
        self._thread.start()
        return self

    def _spin(self):
        from rclpy.executors import ExternalShutdownException, ShutdownException
        context = self.executor.context
        try:
            while not self._stop.is_set() and context.ok():
                self.executor.spin_once(timeout_sec=self.PERIOD)
        except (ExternalShutdownException, ShutdownException):
            pass    # the context was shut down elsewhere: nothing more to spin

    @property
    def alive(self):
        """Whether the spinning thread is still running."""
        return self._thread.is_alive()

    def stop(self, timeout=5.0):
        """End the loop, wait for callbacks in flight, shut the executor down.

        Returns whether everything stopped within `timeout` seconds (each wait gets it).
        The executor's nodes are left to the caller, to destroy after this returns.
        """
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)
        stopped = not self._thread.is_alive()
        tracker = getattr(self.executor, '_work_tracker', None)    # see the module doc
        if tracker is not None:
            stopped = tracker.wait(timeout) and stopped
        # A MultiThreadedExecutor's handlers wait in its thread pool before they count as
        # work: one that started after shutdown() would trigger the executor's destroyed
        # guard condition ("never retrieved" InvalidHandle). Cancel those, wait for the rest,
        # and only then shut the executor down.
        pool = getattr(self.executor, '_executor', None)  # MultiThreadedExecutor's workers
        if pool is not None and hasattr(pool, 'shutdown'):
            pool.shutdown(wait=True, cancel_futures=True)
        self.executor.shutdown(timeout_sec=timeout)
        return stopped
