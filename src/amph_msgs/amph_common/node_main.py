"""Run a node from its console script: one-line errors on bad start-up, clean Ctrl-C.

Every node's ``main()`` calls ``run_node``, so they all fail and stop the same way. rclpy is
imported only when it is called: the rest of amph_common stays plain Python.
"""

import sys

#: Exceptions a node's constructor raises for bad parameters, files or absent hardware.
START_ERRORS = (ValueError, RuntimeError, OSError)


def run_node(make_node, name, threads=1, errors=(), args=None):
    """Create the node with `make_node()` and spin it until shut down; return an exit code.

    threads > 1 spins a MultiThreadedExecutor (for nodes whose callbacks wait on others);
    a constructor error in START_ERRORS or `errors` prints "name: reason" on stderr and
    returns 1, without a traceback.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                                 SingleThreadedExecutor)
    rclpy.init(args=args)
    try:
        node = make_node()
    # ParameterException: a value of the wrong type (`-p camera_fps:=15` for a double, or
    # `-p rate_hz:=abc`) was a traceback from every node
    except START_ERRORS + (ParameterException,) + tuple(errors) as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    executor = (MultiThreadedExecutor(num_threads=threads) if threads > 1
                else SingleThreadedExecutor())
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
