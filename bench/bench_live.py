"""Live grasps over the real nodes: the hand controller and the simulator as processes.

    python bench/bench_live.py [--seeds 0-5] [--objects all] [--settings sim:1.0,wall:0.6]

A grasp trial (grasp_trial) steps the physics and the grasp posture in one loop. Live, as in
`make demo`, the hand controller ramps its setpoints on its own clock and the simulator steps
the physics against the wall clock; when the physics falls behind (a busy machine), a
controller on wall-clock time closes the fingers faster in simulated time than a trial does.
This bench starts the two nodes from the system plan (`bringup`'s code), offers each object
on the trial poses (/sim/place_object, seed = trial seed), commands its paper grasp
(/hand/command GRASP), waits for "holding" and asks the simulator whether it holds
(/sim/check_hold: lift and shake, as a trial judges). Settings CLOCK:SPEED: CLOCK `sim` is
the sim mode of config/system.yaml (the simulator publishes /clock, the controller runs with
use_sim_time), `wall` the previous wall-clock controller; SPEED is the simulator's
real_time_factor (0.6 stands for physics lagging the wall clock by 40 %). Camera off.
Prints a table and writes out/bench/live.json.
"""

import argparse
import math
import os
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
TOP = os.path.dirname(HERE)
sys.path.insert(0, HERE)

from benchlib import machine, write_json  # noqa: E402

DEFAULT_SETTINGS = 'wall:1.0,sim:1.0,wall:0.6,sim:0.6'


def parse_seeds(text):
    """Return the seeds of '0-5' or '1,3,7'."""
    try:
        if '-' in text:
            first, last = (int(v) for v in text.split('-', 1))
            seeds = list(range(first, last + 1))
        else:
            seeds = [int(v) for v in text.split(',') if v.strip()]
    except ValueError:
        seeds = []
    if not seeds:
        raise SystemExit(f"bench_live: bad --seeds {text!r}; expected '0-5' or '1,3,7'")
    return seeds


def parse_settings(text):
    """Return [(clock, speed)] from 'sim:1.0,wall:0.6'."""
    out = []
    for item in text.split(','):
        clock, _, speed = item.strip().partition(':')
        try:
            value = float(speed)
        except ValueError:
            value = math.nan
        if clock not in ('sim', 'wall') or not value > 0 or math.isinf(value):
            raise SystemExit(f'bench_live: bad setting {item!r}; expected sim:SPEED or '
                             'wall:SPEED with SPEED > 0')
        out.append((clock, value))
    return out


class Probe:
    """The bench's node: commands, status and the simulator's services."""

    def __init__(self, use_sim_time):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from amph_msgs.msg import HandCommand, HandStatus
        from amph_msgs.srv import PlaceObject
        from std_srvs.srv import Trigger
        self.rclpy, self.HandCommand = rclpy, HandCommand
        self.PlaceObject, self.Trigger = PlaceObject, Trigger
        rclpy.init()
        self.node = Node('bench_live', parameter_overrides=[
            Parameter('use_sim_time', Parameter.Type.BOOL, use_sim_time)])
        self.lock = threading.Lock()
        self.statuses = []
        qos = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(HandStatus, '/hand/status', self._on_status, qos)
        self.cmd = self.node.create_publisher(HandCommand, '/hand/command', QoSProfile(depth=10))
        self.place_client = self.node.create_client(PlaceObject, '/sim/place_object')
        self.hold_client = self.node.create_client(Trigger, '/sim/check_hold')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self.spinner.start()

    def _on_status(self, msg):
        with self.lock:
            self.statuses.append((time.monotonic(), msg.state))

    def wait_state(self, states, since, timeout):
        """Wait for a status in `states` published after `since`; return it or None."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                for stamp, state in reversed(self.statuses):
                    if stamp <= since:
                        break
                    if state in states:
                        return state
            time.sleep(0.01)
        return None

    def call(self, client, request, timeout=30.0):
        if not client.wait_for_service(timeout_sec=timeout):
            raise RuntimeError(f'service {client.srv_name} is not available')
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        if not future.done():
            raise RuntimeError(f'no answer from {client.srv_name} in {timeout:.0f} s')
        return future.result()

    def command(self, action, grasp=''):
        self.cmd.publish(self.HandCommand(action=action, grasp=grasp, source='bench'))

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def run_setting(clock, speed, objects, seeds, log):
    """Grasp every object at every seed with the two nodes; return the per-trial rows."""
    from amph_control.bringup import command_line, Supervisor
    from amph_control.system_plan import plan
    overrides = {'simulator': {'real_time_factor': speed, 'camera_fps': 0.0}}
    if clock == 'wall':
        overrides['simulator']['publish_clock'] = False
        overrides['hand_controller'] = {'use_sim_time': False}
    entries = plan('sim', only={'simulator', 'hand_controller'}, overrides=overrides)
    sup = Supervisor(entries, out=log, argv_for=command_line)
    probe = None
    rows = []
    try:
        sup.start_all()
        probe = Probe(use_sim_time=clock == 'sim')
        from amph_sim.objects import OBJECTS
        if probe.wait_state(('open',), 0.0, 60.0) is None:
            raise RuntimeError('the hand controller never reported an open hand')
        for name in objects:
            grasp = OBJECTS[name].grasp
            for seed in seeds:
                res = probe.call(probe.place_client, probe.PlaceObject.Request(
                    object_name=name, randomize=True, seed=seed))
                if not res.success:
                    raise RuntimeError(res.message)
                time.sleep(0.3 / speed)                 # the wearer aims, as the demo waits
                t = time.monotonic()
                probe.command(probe.HandCommand.GRASP, grasp)
                state = probe.wait_state(('holding',), t, 20.0)
                wall = time.monotonic() - t
                held, message = False, f'no "holding" status (state {state})'
                if state == 'holding':
                    hold = probe.call(probe.hold_client, probe.Trigger.Request())
                    held, message = bool(hold.success), hold.message
                rows.append({'object': name, 'grasp': grasp, 'seed': seed, 'held': held,
                             'message': message, 'grasp_wall_s': round(wall, 2)})
                print(f'  {clock}:{speed:g} {name:<18} {grasp:<12} seed {seed}: '
                      f'{"held" if held else "DROPPED"} ({message}; {wall:.1f} s wall)',
                      flush=True)
                t = time.monotonic()
                probe.command(probe.HandCommand.OPEN)
                probe.wait_state(('open',), t, 20.0)
    finally:
        if probe is not None:
            probe.close()
        sup.stop_all(timeout=5.0)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', default='0-5', help="trial seeds, '0-5' or '1,3'")
    parser.add_argument('--objects', default='all', help='comma-separated YCB names')
    parser.add_argument('--settings', default=DEFAULT_SETTINGS,
                        help=f'CLOCK:SPEED list (default {DEFAULT_SETTINGS})')
    parser.add_argument('--out', default=os.path.join(TOP, 'out', 'bench', 'live.json'))
    args = parser.parse_args(argv)
    from amph_common.testing import isolate_ros_domain
    from amph_sim.objects import OBJECT_NAMES
    isolate_ros_domain()                     # the nodes it starts inherit the domain
    objects = list(OBJECT_NAMES) if args.objects == 'all' else [
        o.strip() for o in args.objects.split(',') if o.strip()]
    unknown = [o for o in objects if o not in OBJECT_NAMES]
    if unknown:
        parser.error(f'unknown object(s) {", ".join(unknown)}; valid: '
                     f'{", ".join(OBJECT_NAMES)}')
    seeds = parse_seeds(args.seeds)
    settings = parse_settings(args.settings)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    log_path = os.path.splitext(args.out)[0] + '_nodes.log'
    result = {'machine': machine(), 'seeds': seeds, 'objects': objects, 'settings': {}}
    with open(log_path, 'w') as log:
        for clock, speed in settings:
            key = f'{clock}:{speed:g}'
            load = os.getloadavg()[0]
            rows = run_setting(clock, speed, objects, seeds, log)
            result['settings'][key] = {'rows': rows, 'load_before': round(load, 2),
                                       'load_after': round(os.getloadavg()[0], 2)}
    print(f'\nlive grasps held (seeds {args.seeds}; load average at start '
          f'{result["machine"]["load_average_1_5_15"]})')
    keys = list(result['settings'])
    print(f'{"object":<18} {"grasp":<12} ' + ' '.join(f'{k:>9}' for k in keys))
    for name in objects:
        cells = []
        for k in keys:
            rows = [r for r in result['settings'][k]['rows'] if r['object'] == name]
            cells.append(f'{sum(r["held"] for r in rows):>4}/{len(rows):<4}')
        grasp = next(r['grasp'] for r in result['settings'][keys[0]]['rows']
                     if r['object'] == name)
        print(f'{name:<18} {grasp:<12} ' + ' '.join(f'{c:>9}' for c in cells))
    totals = []
    for k in keys:
        rows = result['settings'][k]['rows']
        result['settings'][k]['held'] = sum(r['held'] for r in rows)
        result['settings'][k]['trials'] = len(rows)
        totals.append(f'{sum(r["held"] for r in rows):>4}/{len(rows):<4}')
    print(f'{"all":<18} {"":<12} ' + ' '.join(f'{c:>9}' for c in totals))
    write_json(result, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
