"""The hand controller with the nodes under it and a probe, for the workspace's hand tests.

A rig starts the real HandControllerNode, whatever a subclass puts beneath it (the simulator,
or the motor driver with a pretend hand) and a probe node that publishes /hand/command, each
spun on its own thread in one isolated context:

    class SimRig(HandRig):
        probe_name = 'sim_probe'

        def build(self):
            self.sim = SimulatorNode(context=self.context)
            return [self.sim]
"""

from amph_common.testing import SpunNodes, wait_until
from amph_control.hand_controller_node import HandControllerNode
from amph_msgs.msg import HandCommand
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile


class HandRig:
    """The controller, the nodes a subclass builds and a probe, torn down by close()."""

    probe_name = 'hand_probe'
    timeout = 8.0            # seconds wait() polls by default
    period = 0.002

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.controller = HandControllerNode(context=self.context)
        self.probe = Node(self.probe_name, context=self.context)
        self.command_pub = self.probe.create_publisher(HandCommand, '/hand/command',
                                                       QoSProfile(depth=10))
        nodes = self.build()
        self.spun = SpunNodes(self.context, (self.controller, *nodes, self.probe))
        # The controller and the node beneath it both listen to /hand/command.
        assert self.wait(lambda: self.command_pub.get_subscription_count() >= 2)

    def build(self):
        """Create the nodes under the controller (and the probe's own endpoints); return them."""
        raise NotImplementedError

    def wait(self, condition, timeout=None):
        return wait_until(condition, self.timeout if timeout is None else timeout,
                          period=self.period)

    def command(self, action, grasp=''):
        self.command_pub.publish(HandCommand(action=action, grasp=grasp, source='test'))

    def close(self):
        self.spun.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def near(values, targets, tol):
    """Whether every value is within tol of its target."""
    return all(abs(v - t) <= tol for v, t in zip(values, targets))
