"""Hand controller + simulator: the real nodes over the real topics, no hardware.

The controller ramps postures on /hand/setpoints and reads /hand/motor_states; the
simulator's tendon hand executes them; STOP and POWER_DOWN reach the simulated motors.
"""

import time

from amph_control.postures import load_postures, MOTOR_NAMES
from amph_msgs.msg import HandCommand, HandStatus
from amph_msgs.srv import PlaceObject
from hand_rig import HandRig, near
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from std_srvs.srv import Trigger

from amph_sim.simulator_node import SimulatorNode

TABLE = load_postures()


class System(HandRig):
    """Controller, simulator and a probe, each spun on its own thread."""

    probe_name = 'sim_probe'
    timeout = 15.0
    period = 0.01

    def build(self):
        self.sim = SimulatorNode(context=self.context, parameter_overrides=[
            Parameter('camera_fps', value=0.0)])
        self.status = None
        self.probe.create_subscription(HandStatus, '/hand/status',
                                       lambda m: setattr(self, 'status', m),
                                       QoSProfile(depth=10))
        self.place = self.probe.create_client(PlaceObject, '/sim/place_object')
        self.reset = self.probe.create_client(Trigger, '/sim/reset')
        return [self.sim]

    def measured(self):
        return [self.sim.world.model.measured[m] for m in MOTOR_NAMES]


@pytest.fixture
def system():
    with System() as s:
        yield s


def test_grasp_reaches_the_posture_and_open_returns(system):
    targets = TABLE['pinch'].targets
    system.command(HandCommand.GRASP, 'pinch')
    assert system.wait(lambda: near(system.measured(), targets, 0.05))
    assert system.wait(lambda: system.status and system.status.state == 'holding')
    angles = system.sim.world.read_joints()
    assert angles['index_mcp'] > 0.5 and angles['thumb_rotation'] > 1.2
    assert abs(angles['ring_mcp']) < 0.05                 # pinch leaves the ring finger open
    system.command(HandCommand.OPEN)
    assert system.wait(lambda: near(system.measured(), [0.0] * 6, 0.05))
    assert system.wait(lambda: system.status.state == 'open')


def test_the_mug_stops_the_fingers(system):
    future = system.place.call_async(PlaceObject.Request(object_name='025_mug'))
    assert system.wait(future.done) and future.result().success
    system.command(HandCommand.GRASP, 'cylindrical')
    assert system.wait(lambda: system.status and system.status.state == 'holding')
    time.sleep(0.5)
    angles = system.sim.world.read_joints()
    # Free, this posture curls the index to ~1.5 rad at the MCP; the mug blocks it, and
    # the stretched cord pulls on it instead.
    assert angles['index_mcp'] < 1.2
    assert system.sim.world.model.tension['index_flex'] > 5.0


def test_stop_freezes_the_simulated_motors_and_power_down_disables_them(system):
    system.command(HandCommand.GRASP, 'lateral')
    assert system.wait(lambda: system.measured()[1] > 1.5)
    system.command(HandCommand.STOP)
    assert system.wait(lambda: system.status and system.status.state == 'stopped')
    time.sleep(0.3)
    held = system.measured()
    time.sleep(0.5)
    assert near(system.measured(), held, 0.05)
    assert max(held[:5]) < TABLE['lateral'].targets[1] - 0.5
    system.command(HandCommand.POWER_DOWN)
    assert system.wait(lambda: system.status.state == 'powered_down', timeout=20)
    assert system.wait(lambda: not system.sim.world.model.enabled)
    assert near(system.measured(), [0.0] * 6, 0.15)
    # From the next physics step on, the disabled drivers output nothing.
    assert system.wait(lambda: all(d == 0.0 for d in system.sim.world.model.duty.values()),
                       timeout=1.0)
    time.sleep(0.3)
    assert all(d == 0.0 for d in system.sim.world.model.duty.values())
