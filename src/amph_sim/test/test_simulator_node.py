"""The simulator node in one process: setpoints, states, camera, services, STOP, disable."""

import math
import time

from amph_common.spinning import ExecutorThread
from amph_common.testing import wait_until
from amph_msgs.msg import HandCommand, HandStatus
from amph_msgs.srv import PlaceObject
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from amph_control.postures import MOTOR_NAMES

from amph_sim.simulator_node import SimulatorNode, validate_setpoints
from amph_sim.world import aimed_rotation


class Probe(Node):
    """Publishes commands and records what the simulator publishes."""

    def __init__(self, context):
        super().__init__('probe', context=context)
        self.motors = None
        self.joints = None
        self.images = []
        self.objects = []
        self.pub_set = self.create_publisher(JointState, '/hand/setpoints',
                                             qos_profile_sensor_data)
        self.pub_cmd = self.create_publisher(HandCommand, '/hand/command', QoSProfile(depth=10))
        self.pub_status = self.create_publisher(HandStatus, '/hand/status',
                                                QoSProfile(depth=10))
        self.create_subscription(JointState, '/hand/motor_states',
                                 lambda m: setattr(self, 'motors', m), qos_profile_sensor_data)
        self.create_subscription(JointState, '/joint_states',
                                 lambda m: setattr(self, 'joints', m), qos_profile_sensor_data)
        self.create_subscription(Image, '/camera/image_raw', self.images.append,
                                 qos_profile_sensor_data)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, '/sim/object', lambda m: self.objects.append(m.data),
                                 latched)
        self.place = self.create_client(PlaceObject, '/sim/place_object')
        self.reset = self.create_client(Trigger, '/sim/reset')
        self.check_hold = self.create_client(Trigger, '/sim/check_hold')

    def setpoints(self, **targets):
        self.pub_set.publish(JointState(name=list(targets), position=list(targets.values())))

    def motor(self, name):
        return None if self.motors is None else self.motors.position[
            list(self.motors.name).index(name)]


@pytest.fixture(scope='module')
def ros():
    context = Context()
    rclpy.init(context=context)
    sim = SimulatorNode(context=context, parameter_overrides=[
        Parameter('camera_width', value=80), Parameter('camera_height', value=60),
        Parameter('camera_fps', value=10.0)])
    probe = Probe(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(sim)
    executor.add_node(probe)
    spinner = ExecutorThread(executor).start()
    yield sim, probe
    spinner.stop()
    sim.destroy_node()
    probe.destroy_node()
    rclpy.shutdown(context=context)


def wait_for(condition, timeout=10.0):
    return wait_until(condition, timeout, period=0.01)


def call(client, request, timeout=10.0):
    assert client.wait_for_service(timeout_sec=timeout)
    future = client.call_async(request)
    assert wait_for(future.done, timeout)
    return future.result()


def test_validate_setpoints():
    limits = {m: (0.0, 7.0) for m in MOTOR_NAMES}
    assert validate_setpoints([], [1.0] * 6, limits) == dict.fromkeys(MOTOR_NAMES, 1.0)
    for names, values in ((['index_flex'], [math.nan]), (['index_flex'], [9.0]),
                          (['wrist'], [1.0]), (['index_flex'], [1.0, 2.0])):
        with pytest.raises(ValueError):
            validate_setpoints(names, values, limits)


def test_aimed_rotation_turns_the_camera_towards_the_object():
    import numpy as np
    rot = np.eye(3)
    towards = np.array([1.0, 0.0, 1.0])
    assert np.allclose(aimed_rotation(rot, towards, 0.0), rot)
    full = aimed_rotation(rot, towards, 1.0)
    assert np.allclose(full[:, 0], towards / np.linalg.norm(towards))
    half = aimed_rotation(rot, towards, 0.5)
    for r in (full, half):
        assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) > 0.99
    angle = math.degrees(math.acos(half[:, 0] @ rot[:, 0]))
    assert 15 < angle < 30                      # part of the way to the 45 deg target


def test_publishes_states_camera_and_object(ros):
    sim, probe = ros
    assert wait_for(lambda: probe.motors is not None and probe.joints is not None)
    assert list(probe.motors.name) == list(MOTOR_NAMES)
    assert 'index_mcp' in probe.joints.name and len(probe.joints.name) == 15
    assert wait_for(lambda: probe.images)
    image = probe.images[-1]
    assert (image.width, image.height, image.encoding) == (80, 60, 'rgb8')
    assert len(image.data) == 80 * 60 * 3
    assert wait_for(lambda: probe.objects) and probe.objects[-1] == ''


def test_setpoints_move_motor_and_fingers_and_bad_ones_are_rejected(ros):
    sim, probe = ros
    probe.setpoints(index_flex=3.0)
    assert wait_for(lambda: abs(probe.motor('index_flex') - 3.0) < 0.05, 15)
    mcp = list(probe.joints.name).index('index_mcp')
    assert wait_for(lambda: probe.joints.position[mcp] > 0.4)
    probe.setpoints(index_flex=float('nan'))
    probe.setpoints(index_flex=50.0)
    time.sleep(0.5)
    assert sim.world.model.setpoints['index_flex'] == 3.0
    assert abs(probe.motor('index_flex') - 3.0) < 0.05
    probe.setpoints(index_flex=0.0)
    assert wait_for(lambda: abs(probe.motor('index_flex')) < 0.05, 15)


def test_place_object_and_reset(ros):
    sim, probe = ros
    bad = call(probe.place, PlaceObject.Request(object_name='teapot'))
    assert not bad.success and '013_apple' in bad.message and '025_mug' in bad.message
    ok = call(probe.place, PlaceObject.Request(object_name='013_apple', randomize=True, seed=4))
    assert ok.success
    assert wait_for(lambda: probe.objects and probe.objects[-1] == '013_apple')
    assert sim.world.object_name == '013_apple'
    # The object sits on its stand in front of the palm and stays there.
    start = sim.world.object_position()
    time.sleep(0.5)
    assert math.dist(start, sim.world.object_position()) < 0.01
    assert call(probe.reset, Trigger.Request()).success
    assert call(probe.place, PlaceObject.Request(object_name='')).success
    assert wait_for(lambda: probe.objects[-1] == '')


def test_place_offers_the_object_as_a_grasp_trial_does(ros):
    from amph_sim import trial
    from amph_sim.world import World
    sim, probe = ros
    assert wait_for(lambda: probe.motors is not None)
    probe.setpoints(index_flex=3.0, thumb_rotation=1.0)      # a hand left half closed
    assert wait_for(lambda: probe.motor('index_flex') > 1.0, 15)
    assert call(probe.place, PlaceObject.Request(object_name='009_gelatin_box',
                                                 randomize=True, seed=7)).success
    # The hand opened at once (motors and fingers), and the box stands where a trial
    # with the same seed offers it, in the palm frame.
    assert all(abs(v) < 1e-6 for v in sim.world.model.setpoints.values())
    # The live physics runs on after the offer (the node's timer): read a consistent state
    # (no step in between) and how many steps it is past the offer, and take the offline
    # world as far, so the comparison does not depend on when the test got to look.
    for _ in range(50):
        t = sim.world.sim_time
        live, angles = trial._palm_relative(sim.world), sim.world.read_joints()
        if sim.world.sim_time == t:
            break
    after = int(round((t - sim.offered_at) / sim.world.timestep))
    assert after >= 0
    world = World()
    try:
        trial.offer(world, '009_gelatin_box', 7)
        world.step(after)
        offline, open_angles = trial._palm_relative(world), world.read_joints()
    finally:
        world.close()
    assert math.dist(live, offline) < 0.003
    moved = {j: round(angles[j] - open_angles[j], 3) for j in angles}
    # Not exactly 0: Bullet's broadphase keeps the hand's mutual pairs in an order that
    # depends on what the hand did (test_world_base: with World(hand_group=True) a thumb
    # rotation leaves no trace), so the fingers touching the box differ by up to 0.05 rad
    # 0.1 s later (offline too: a World that rotated its thumb to 1.0 rad before the offer,
    # middle_dip 0.048; one that only stepped open, 0). The half-closed index stood at
    # 0.4-0.8 rad.
    assert max(abs(v) for v in moved.values()) < 0.1, moved
    assert call(probe.place, PlaceObject.Request(object_name='')).success


def test_stop_freezes_at_once_and_status_disables(ros):
    sim, probe = ros
    probe.setpoints(middle_flex=6.0)
    assert wait_for(lambda: probe.motor('middle_flex') > 1.5, 15)
    probe.pub_cmd.publish(HandCommand(action=HandCommand.STOP, source='test'))
    assert wait_for(lambda: sim.world.model.setpoints['middle_flex'] < 5.0)
    frozen = sim.world.model.setpoints['middle_flex']
    time.sleep(0.5)
    assert abs(probe.motor('middle_flex') - frozen) < 0.3 and frozen < 5.0
    probe.pub_status.publish(HandStatus(state='powered_down', motors_enabled=False))
    assert wait_for(lambda: not sim.world.model.enabled)
    probe.setpoints(middle_flex=0.0)
    time.sleep(0.3)
    assert all(d == 0.0 for d in probe.motors.effort)
    probe.pub_status.publish(HandStatus(state='open', motors_enabled=True))
    assert wait_for(lambda: abs(probe.motor('middle_flex')) < 0.05, 15)


def test_check_hold_judges_the_live_hand(ros):
    sim, probe = ros
    res = call(probe.place, PlaceObject.Request(object_name=''))
    assert res.success
    res = call(probe.check_hold, Trigger.Request())
    assert not res.success and 'no object' in res.message
    res = call(probe.place, PlaceObject.Request(object_name='025_mug'))
    assert res.success
    start = sim.world.hand_position
    res = call(probe.check_hold, Trigger.Request(), timeout=30.0)
    # An open hand lifts away from the mug, which stays on its stand: dropped (judged as
    # a grasp trial judges: lifted and shaken).
    assert not res.success and res.message.startswith('dropped') and 'shaken' in res.message
    assert math.dist(sim.world.hand_position, start) < 1e-3, 'the hand is lowered back'


def test_camera_frames_give_way_to_physics_that_fell_behind():
    context = Context()
    rclpy.init(context=context)
    sim = SimulatorNode(context=context, parameter_overrides=[
        Parameter('camera_width', value=80), Parameter('camera_height', value=60),
        Parameter('camera_fps', value=0.0)])          # frames only when the test asks
    viewer = Node('viewer', context=context)
    viewer.create_subscription(Image, '/camera/image_raw', lambda m: None,
                               qos_profile_sensor_data)
    try:
        assert wait_for(lambda: sim.pub_image.get_subscription_count() > 0)
        sim._start_wall -= 0.1                    # 24 physics steps due at once: behind
        sim._on_physics()
        assert sim._behind
        sim._publish_image()
        assert (sim.frames, sim.frames_skipped) == (0, 1)
        sim._publish_image()                      # never two frames skipped in a row
        assert (sim.frames, sim.frames_skipped) == (1, 1)
        sim._resync()
        sim._on_physics()                         # on time again: every frame rendered
        assert not sim._behind
        sim._publish_image()
        assert (sim.frames, sim.frames_skipped) == (2, 1)
    finally:
        viewer.destroy_node()
        sim.destroy_node()
        rclpy.shutdown(context=context)


def test_publish_clock_makes_the_physics_time_the_systems_clock():
    from rosgraph_msgs.msg import Clock
    context = Context()
    rclpy.init(context=context)
    sim = SimulatorNode(context=context, parameter_overrides=[
        Parameter('camera_width', value=80), Parameter('camera_height', value=60),
        Parameter('camera_fps', value=20.0), Parameter('publish_clock', value=True),
        Parameter('real_time_factor', value=0.5)],     # physics at half the wall clock
        # the module's simulator still publishes /camera/image_raw (wall-clock stamps)
        cli_args=['--ros-args', '-r', '/camera/image_raw:=/clock_test/image'])
    follower = Node('follower', context=context, parameter_overrides=[
        Parameter('use_sim_time', value=True)])
    clocks, stamps = [], []
    follower.create_subscription(Clock, '/clock', lambda m: clocks.append(
        m.clock.sec + 1e-9 * m.clock.nanosec), QoSProfile(depth=50))
    follower.create_subscription(Image, '/clock_test/image', lambda m: stamps.append(
        m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec), qos_profile_sensor_data)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(sim)
    executor.add_node(follower)

    def catch_up(timeout=2.0):
        # On a loaded machine ticks queue up: spin until the latest received /clock is the
        # physics' own time (within 0.02 s, about 5 steps), at most `timeout` seconds.
        deadline = time.monotonic() + timeout
        while abs(clocks[-1] - sim.world.sim_time) >= 0.02 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        return abs(clocks[-1] - sim.world.sim_time) < 0.02
    try:
        wall = time.monotonic()
        while time.monotonic() - wall < 2.0:
            executor.spin_once(timeout_sec=0.01)
        assert len(clocks) > 20 and stamps
        assert all(b >= a for a, b in zip(clocks, clocks[1:])), 'time never runs backwards'
        assert 0.6 < clocks[-1] < 1.4, 'physics time, at half the wall clock'
        assert catch_up(), 'the latest /clock is the physics time'
        assert all(0 < s <= sim.world.sim_time for s in stamps), 'frames in physics time'
        now = follower.get_clock().now().nanoseconds * 1e-9
        assert abs(now - clocks[-1]) < 0.05, 'a use_sim_time node follows the physics'
        before = sim.world.sim_time
        sim.place('062_dice', False, 0)                # the offer rests the dice in physics
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
        assert clocks[-1] > before + 0.05, 'the offer moved the clock on'
        assert catch_up(), 'the latest /clock is the physics time after the offer'
    finally:
        executor.shutdown()
        follower.destroy_node()
        sim.destroy_node()
        rclpy.shutdown(context=context)
    context = Context()
    rclpy.init(context=context)
    try:
        with pytest.raises(ValueError, match='the simulator is the clock'):
            SimulatorNode(context=context, parameter_overrides=[
                Parameter('publish_clock', value=True), Parameter('use_sim_time', value=True)])
    finally:
        rclpy.shutdown(context=context)
