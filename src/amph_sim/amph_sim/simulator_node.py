"""Simulator node: the PyBullet tendon hand standing in for the motor driver and the camera.

Subscribes /hand/setpoints (six motor targets), /hand/command (STOP freezes the motors at
once) and /hand/status (motors_enabled=false disables them); publishes /hand/motor_states,
/joint_states, /camera/image_raw and /sim/object; serves /sim/place_object and /sim/reset.
/sim/place_object offers objects and /sim/check_hold judges the hand as grasp_trial does
(amph_sim.trial.offer, check_hold: no sooner than trial.SETTLE_S after /hand/status said
holding, as a trial waits). Physics runs in real time at `physics_rate_hz`,
headless unless `gui` is true.

With `publish_clock` the simulator is the system's clock: it publishes its physics time on
/clock and stamps everything it publishes with it, and the other nodes run with
use_sim_time (the sim mode of config/system.yaml does this). When the physics falls behind
the wall clock on a busy machine, the controller's ramps and timeouts, the prediction ages
and the demo's waits then slow down with it instead of out-running the fingers.
"""

import math
import time

from amph_common.node_main import run_node
from amph_msgs.msg import HandCommand, HandStatus
from amph_msgs.srv import PlaceObject
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from rclpy.time import Time
from rcl_interfaces.msg import ParameterDescriptor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from amph_control.postures import MOTOR_NAMES, load_postures

from amph_sim.objects import OBJECT_NAMES


def validate_setpoints(names, positions, limits):
    """Return a dict motor -> target, or raise ValueError with a one-line reason.

    names may be empty (then positions are in MOTOR_NAMES order); every value must be
    finite and within the motor's limits.
    """
    names = list(names) or list(MOTOR_NAMES)
    positions = list(positions)
    if len(names) != len(positions):
        raise ValueError(f'{len(names)} names but {len(positions)} positions')
    out = {}
    for name, value in zip(names, positions):
        if name not in MOTOR_NAMES:
            raise ValueError(f'unknown motor {name!r}; valid: {", ".join(MOTOR_NAMES)}')
        if not math.isfinite(value):
            raise ValueError(f'setpoint for {name} is not finite ({value})')
        low, high = limits[name]
        if not (low - 1e-9 <= value <= high + 1e-9):
            raise ValueError(f'setpoint {value:.3f} for {name} is outside [{low}, {high}]')
        out[name] = float(value)
    return out


class SimulatorNode(Node):
    """Thin ROS wrapper around amph_sim.world.World."""

    def __init__(self, **kwargs):
        super().__init__('simulator', **kwargs)

        def param(name, default, text):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text)).value

        self.rate = float(param('physics_rate_hz', 240.0, 'physics steps per simulated second'))
        gui = bool(param('gui', False, 'open the PyBullet GUI instead of running headless'))
        # 160x120 is what render_dataset renders the training images at; 320x240 costs four
        # times the CPU (23 vs 6 ms a frame here) and starved the physics on a busy machine.
        self.width = int(param('camera_width', 160, 'palm camera image width (px)'))
        self.height = int(param('camera_height', 120, 'palm camera image height (px)'))
        fps = float(param('camera_fps', 30.0, 'palm camera frames per second (0: off)'))
        state_hz = float(param('state_rate_hz', 50.0,
                               'rate of /hand/motor_states and /joint_states'))
        self.aim = float(param(
            'camera_aim', 0.5, 'while the hand is open, render the palm camera turned this '
            'fraction of the way towards the offered object, as the wearer points the palm '
            'at it before closing (0: fixed to the palm; the gelatin box, offered at the '
            'thumb, is then out of view)'))
        initial = str(param('object', '', 'object placed at start-up (YCB name, empty: none)'))
        self.speed = float(param('real_time_factor', 1.0,
                                 'simulated seconds per wall-clock second'))
        iterations = int(param('solver_iterations', 50,
                               'pybullet solver iterations at most (grasps measured with 50)'))
        residual = float(param('solver_residual', 0.1,          # world.SOLVER_RESIDUAL
                               'pybullet solver stops iterating once the squares of the '
                               'velocity changes of an iteration sum to less than this '
                               '((m/s)^2; 1e-3 before; 1e-7 = always all iterations)'))
        friction = bool(param('hinge_friction', True,
                              'model the finger hinges\' friction (costs a third of the '
                              'step; the dice pinch needs it)'))
        self.publish_clock = bool(param(
            'publish_clock', False, 'publish the physics time on /clock and stamp every '
            'message with it, for nodes running with use_sim_time (the sim mode of '
            'config/system.yaml sets this)'))
        if self.publish_clock and self.get_parameter('use_sim_time').value:
            raise ValueError('publish_clock: the simulator is the clock; it cannot itself '
                             'run with use_sim_time')
        if not (0 < self.rate < math.inf and 0 < self.speed < math.inf):
            raise ValueError('physics_rate_hz and real_time_factor must be finite and > 0')
        # render_dataset's range; a 5 px wide camera published frames the classifier refused
        if not (8 <= self.width <= 2048 and 8 <= self.height <= 2048):
            raise ValueError(f'camera size must be 8..2048 px, got {self.width}x{self.height}')
        if not 0 < state_hz < math.inf:     # NaN: "cannot convert float NaN"; inf: spun
            raise ValueError(f'state_rate_hz must be finite and > 0, got {state_hz}')
        if not 0 <= fps < math.inf:     # NaN ran with no camera and said "at nan fps"
            raise ValueError(f'camera_fps must be finite and >= 0 (0: off), got {fps}')
        if not (0.0 <= self.aim <= 1.0):
            raise ValueError('camera_aim must be within [0, 1]')
        if not (iterations > 0 and math.isfinite(residual) and residual >= 0):
            raise ValueError('solver_iterations must be > 0 and solver_residual >= 0')
        from amph_sim.world import World   # pybullet starts here, after the parameters
        from amph_sim import trial
        self.trial = trial                 # offer and check_hold, as grasp_trial does
        self.world = World(gui=gui, timestep=1.0 / self.rate, solver_iterations=iterations,
                           hinge_friction=friction, solver_residual=residual)
        self.limits = load_postures().limits
        self._warned = {}
        self._holding_since = None         # physics time the controller reported holding

        self.pub_motors = self.create_publisher(JointState, '/hand/motor_states',
                                                qos_profile_sensor_data)
        self.pub_joints = self.create_publisher(JointState, '/joint_states',
                                                qos_profile_sensor_data)
        self.pub_image = self.create_publisher(Image, '/camera/image_raw',
                                               qos_profile_sensor_data)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_object = self.create_publisher(String, '/sim/object', latched)
        if self.publish_clock:       # as rclpy's TimeSource subscribes to it
            self.pub_clock = self.create_publisher(Clock, '/clock', QoSProfile(depth=1))
        self.create_subscription(JointState, '/hand/setpoints', self._on_setpoints,
                                 qos_profile_sensor_data)
        self.create_subscription(HandCommand, '/hand/command', self._on_command,
                                 QoSProfile(depth=10))
        self.create_subscription(HandStatus, '/hand/status', self._on_status,
                                 QoSProfile(depth=10))
        self.create_service(PlaceObject, '/sim/place_object', self._on_place)
        self.create_service(Trigger, '/sim/reset', self._on_reset)
        self.create_service(Trigger, '/sim/check_hold', self._on_check_hold)

        self._start_wall = time.monotonic()
        self._start_sim = self.world.sim_time
        self.offered_at = None
        self.create_timer(1.0 / 120.0, self._on_physics)
        self.create_timer(1.0 / state_hz, self._publish_states)
        if fps > 0:
            self.create_timer(1.0 / fps, self._publish_image)
        self.frames = 0
        self.frames_skipped = 0
        self._behind = self._skipped_last = False
        # more physics steps due at one physics tick than this: behind (render none now)
        self._frame_steps = max(2, int(2 * self.rate / 120.0))
        if initial:
            ok, text = self.place(initial, False, 0)
            if not ok:
                raise ValueError(text)
        else:
            self._publish_object()
        self.get_logger().info(
            f'simulator ready: {self.rate:.0f} Hz physics, camera {self.width}x{self.height} '
            f'at {fps:.0f} fps, {"GUI" if gui else "headless"}')

    # ----------------------------------------------------------- inputs
    def _warn(self, key, text, period=2.0):
        now = time.monotonic()
        if now - self._warned.get(key, -1e9) >= period:
            self._warned[key] = now
            self.get_logger().warning(text)

    def _on_setpoints(self, msg):
        try:
            targets = validate_setpoints(msg.name, msg.position, self.limits)
        except ValueError as exc:
            self._warn('setpoints', f'rejected /hand/setpoints: {exc}')
            return
        self.world.set_setpoints(targets)

    def _on_command(self, msg):
        if msg.action == HandCommand.STOP:
            self.world.model.freeze()

    def _on_status(self, msg):
        holding = msg.state == 'holding'
        if holding and self._holding_since is None:
            self._holding_since = self.world.sim_time    # /sim/check_hold waits from here
        elif not holding:
            self._holding_since = None
        if msg.motors_enabled != self.world.model.enabled:
            self.get_logger().info(
                'motors ' + ('enabled' if msg.motors_enabled else 'disabled') + ' by status')
        self.world.model.set_enabled(msg.motors_enabled)

    def place(self, name, randomize, seed):
        """Place (or with '' remove) the object; return (success, message).

        As a grasp trial does (amph_sim.trial.offer): the hand opens at once, the object
        stands at its own offer pose (jittered by `seed` when randomize) and rests 0.1 s.
        """
        name = str(name).strip()
        if not name:
            self.world.remove_object()
            self._publish_object()
            return True, 'object removed'
        if name not in OBJECT_NAMES:
            return False, f'unknown object {name!r}; valid: {", ".join(OBJECT_NAMES)}'
        self.trial.offer(self.world, name, seed, randomize=randomize)
        #: The simulated time (s) at which the last object was offered (trial.offer's end).
        self.offered_at = self.world.sim_time
        self._resync()
        self._publish_object()
        return True, f'placed {name}' + (f' (random pose, seed {seed})' if randomize else '')

    def _on_place(self, request, response):
        response.success, response.message = self.place(request.object_name,
                                                        request.randomize, request.seed)
        if not response.success:
            self.get_logger().error(response.message)
        return response

    def _on_reset(self, request, response):
        del request
        name = self.world.object_name
        if name:
            self.trial.offer(self.world, name, 0, randomize=False)
        else:
            self.world.reset_hand()
        self._resync()
        response.success, response.message = True, 'hand opened' + (
            f', {name} back at its nominal pose' if name else '')
        return response

    def _on_check_hold(self, request, response):
        del request
        response.success, response.message = self.trial.check_hold(
            self.world, holding_since=self._holding_since)
        self._resync()                            # the check ran physics itself
        return response

    def _resync(self):
        self._start_wall = time.monotonic()
        self._start_sim = self.world.sim_time
        self._publish_clock()           # placing or judging ran physics: time moved on

    # ---------------------------------------------------------- outputs
    def _on_physics(self):
        wanted = self._start_sim + (time.monotonic() - self._start_wall) * self.speed
        steps = int((wanted - self.world.sim_time) * self.rate)
        if steps > int(0.1 * self.rate):     # fell behind (busy machine): do not spiral
            self._start_wall = time.monotonic()
            self._start_sim = self.world.sim_time
            steps = int(0.1 * self.rate)
        if steps > 0:
            self.world.step(steps)
            self._publish_clock()
        # physics first: a frame is rendered only while the physics keeps up with the clock
        self._behind = steps > self._frame_steps

    def stamp(self):
        """Return the stamp for outgoing messages: physics time with publish_clock, else now."""
        if self.publish_clock:
            return Time(nanoseconds=int(round(self.world.sim_time * 1e9))).to_msg()
        return self.get_clock().now().to_msg()

    def _publish_clock(self):
        if self.publish_clock:
            self.pub_clock.publish(Clock(clock=self.stamp()))

    def _publish_object(self):
        self.pub_object.publish(String(data=self.world.object_name))

    def _publish_states(self):
        stamp = self.stamp()
        positions, velocities, duties = self.world.motor_states()
        motors = JointState(name=list(MOTOR_NAMES), position=positions, velocity=velocities,
                            effort=duties)
        motors.header.stamp = stamp
        self.pub_motors.publish(motors)
        angles = self.world.read_joints()
        joints = JointState(name=list(angles), position=list(angles.values()))
        joints.header.stamp = stamp
        joints.header.frame_id = 'palm'
        self.pub_joints.publish(joints)

    def _publish_image(self):
        if self.pub_image.get_subscription_count() == 0:
            return                      # nobody is looking: do not render
        if self._behind and not self._skipped_last:   # the physics fell behind: it goes
            self.frames_skipped += 1                   # first, but never two frames in a row
            self._skipped_last = True
            self._warn('behind', f'physics behind real time: {self.frames_skipped} camera '
                       'frame(s) skipped so far', period=10.0)
            return
        self._skipped_last = False
        eye, rot = self.world.aimed_camera_pose(self.aim)
        image = self.world.render(self.width, self.height, eye=eye, rot=rot)
        msg = Image(height=self.height, width=self.width, encoding='rgb8', is_bigendian=0,
                    step=self.width * 3, data=image.tobytes())
        msg.header.stamp = self.stamp()
        msg.header.frame_id = 'palm_camera'
        self.pub_image.publish(msg)
        self.frames += 1

    def destroy_node(self):
        """Disconnect pybullet with the node."""
        self.world.close()
        return super().destroy_node()


def main(args=None):
    """Run the simulator until interrupted."""
    return run_node(SimulatorNode, 'simulator', args=args)


if __name__ == '__main__':
    main()
