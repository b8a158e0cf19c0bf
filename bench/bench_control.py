"""Control benchmark: stop latency, decision time, PID tracking; writes out/bench/control.json.

    python bench/bench_control.py [--trials N] [--no-ros]

1. Stop latency (goal median <= 20 ms): STOP published on /hand/command -> every duty zero
   at the motor driver (MockFactory pins, read back when the driver's stop returns), and ->
   the hand controller publishing frozen setpoints (and a subscriber receiving them). Nodes
   are the real ones, each spun by its own executor thread in this process; the baseline is
   a plain std_msgs/String hop between two of these threads.
2. Decision time from CLOSE (a fresh confident prediction present) to the first setpoint
   towards the grasp (goal <= 5 ms): the state machine alone, and through ROS.
3. PID tracking per grasp on the simulated motor: the real MotorDriver (shared PID, gpiozero
   RotaryEncoder counting MockFactory quadrature edges) drives amph_sim's DC gear-motor model
   (amph_sim.tendon.GearMotor: 130 RPM, 0.39 N m stall, back-EMF, friction) loaded by its
   tendon (amph_sim.tendon.Tendon at the finger's static equilibrium, in free air: no object,
   joint limits ignored; thumb rotation: the gear train's inertia only). Step response
   (setpoint jumps from open to the grasp): 10-90 % rise time, overshoot, 2 % settling, for
   the driver's PID and, as baseline, P only; ramped (the hand controller's setpoints at the
   posture speed): arrival time and worst tracking lag.
"""

import argparse
import os
import statistics
import sys
import threading
import time

from amph_common.testing import wait_until
from benchlib import machine, write_json

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def summary(values_s):
    ms = sorted(v * 1e3 for v in values_s)
    if not ms:
        return {'n': 0}
    return {'n': len(ms), 'median_ms': round(statistics.median(ms), 3),
            'p95_ms': round(ms[min(len(ms) - 1, int(0.95 * len(ms)))], 3),
            'max_ms': round(ms[-1], 3)}


# ------------------------------------------------------------------ decision time (core)

def core_decision(n=2000):
    from amph_control.hand_controller import HandController
    from amph_control.postures import load_postures
    table = load_postures()
    times = []
    for i in range(n):
        ctrl = HandController(table, now=0.0)
        ctrl.add_prediction('tripod', 0.9, stamp=1.0, now=1.0)
        start = time.perf_counter()
        ctrl.command('close', source='emg', now=1.01)
        setpoints = ctrl.step(1.01 + 1e-4)
        times.append(time.perf_counter() - start)
        assert ctrl.active_grasp == 'tripod' and any(s > 0 for s in setpoints)
    return summary(times)


# ------------------------------------------------------------------ ROS latencies

def ros_latencies(trials):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data, QoSProfile
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from amph_control.hand_controller_node import HandControllerNode
    from amph_control.mock_hand import MockHand
    from amph_control.motor_driver import make_pin_factory
    from amph_control.motor_driver_node import MotorDriverNode
    from amph_msgs.msg import GraspPrediction, HandCommand

    context = Context()
    rclpy.init(context=context)
    factory = make_pin_factory('mock')
    controller = HandControllerNode(context=context)
    driver = MotorDriverNode(pin_factory=factory, context=context)
    hand = MockHand(driver.core, factory).couple()   # motors turn in the driver's steps

    events = {'setpoint_pub': [], 'stop_done': [], 'probe_setpoints': [], 'echo': []}
    lock = threading.Lock()

    real_publish = controller.setpoint_pub.publish

    def recording_publish(msg):
        real_publish(msg)
        with lock:
            events['setpoint_pub'].append((time.perf_counter(), tuple(msg.position)))
    controller.setpoint_pub.publish = recording_publish

    real_stop = driver.core.stop

    def recording_stop():
        real_stop()
        with lock:
            events['stop_done'].append((time.perf_counter(), tuple(hand.outputs())))
    driver.core.stop = recording_stop

    probe = Node('bench_probe', context=context)
    command_pub = probe.create_publisher(HandCommand, '/hand/command', QoSProfile(depth=10))
    prediction_pub = probe.create_publisher(GraspPrediction, '/grasp/prediction',
                                            QoSProfile(depth=10))
    ping_pub = probe.create_publisher(String, '/bench/ping', QoSProfile(depth=10))

    def on_setpoints(msg):
        with lock:
            events['probe_setpoints'].append((time.perf_counter(), tuple(msg.position)))
    probe.create_subscription(JointState, '/hand/setpoints', on_setpoints,
                              qos_profile_sensor_data)
    echo = Node('bench_echo', context=context)

    def on_ping(msg):
        with lock:
            events['echo'].append((time.perf_counter(), float(msg.data)))
    echo.create_subscription(String, '/bench/ping', on_ping, QoSProfile(depth=10))

    executors, threads = [], []
    for node in (controller, driver, probe, echo):
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        executors.append(executor)
        threads.append(thread)

    def wait(condition, timeout=5.0):
        return wait_until(condition, timeout, period=0.0005)

    def command(action, grasp=''):
        msg = HandCommand(action=action, grasp=grasp, source='bench')
        start = time.perf_counter()
        command_pub.publish(msg)
        return start

    def predict(grasp='tripod', confidence=0.9):
        from amph_common import grasp_index
        msg = GraspPrediction(grasp_id=grasp_index(grasp), grasp=grasp)
        msg.posteriors = [confidence if i == grasp_index(grasp) else (1 - confidence) / 5
                          for i in range(6)]
        msg.header.stamp = probe.get_clock().now().to_msg()
        prediction_pub.publish(msg)

    results = {}
    try:
        assert wait(lambda: command_pub.get_subscription_count() >= 2
                    and ping_pub.get_subscription_count() >= 1
                    and prediction_pub.get_subscription_count() >= 1)
        time.sleep(0.5)
        # baseline: one String hop between two executor threads
        hops = []
        for _ in range(trials):
            start = time.perf_counter()
            ping_pub.publish(String(data=repr(start)))
            assert wait(lambda: events['echo'] and events['echo'][-1][1] == start)
            hops.append(events['echo'][-1][0] - start)
            time.sleep(0.01)
        results['baseline_string_hop'] = summary(hops)

        stop_driver, stop_published, stop_received = [], [], []
        decide_published, decide_received = [], []
        open_targets = controller.core.table['open'].targets
        for trial in range(trials):
            command(HandCommand.OPEN)
            assert wait(lambda: controller.core.state == 'open')
            driver.core.release()
            predict()
            assert wait(lambda: controller.core.predictions
                        and time.time() - controller.core.predictions[-1].stamp < 0.5)
            time.sleep(0.02)
            with lock:
                n_pub = len(events['setpoint_pub'])
                n_probe = len(events['probe_setpoints'])

            def moved(entries, since):
                for t, position in entries[since:]:
                    if t > start and any(abs(p - o) > 1e-9
                                         for p, o in zip(position, open_targets)):
                        return t
                return None
            start = command(HandCommand.CLOSE)
            assert wait(lambda: moved(events['probe_setpoints'], n_probe) is not None)
            with lock:
                decide_published.append(moved(events['setpoint_pub'], n_pub) - start)
                decide_received.append(moved(events['probe_setpoints'], n_probe) - start)
            assert controller.core.active_grasp == 'tripod'
            # let it move, then STOP mid-grasp
            time.sleep(0.08 + 0.002 * (trial % 10))
            assert any(abs(o) > 0 for o in hand.outputs())
            with lock:
                n_stop = len(events['stop_done'])
                n_pub = len(events['setpoint_pub'])
                n_probe = len(events['probe_setpoints'])
            start = command(HandCommand.STOP)
            assert wait(lambda: len(events['stop_done']) > n_stop
                        and controller.core.state == 'stopped')
            done, outputs = events['stop_done'][n_stop]
            assert outputs == (0.0,) * 6
            stop_driver.append(done - start)
            frozen = tuple(controller.core.setpoints)

            def frozen_at(entries, since):
                for t, position in entries[since:]:
                    if t > start and position == frozen:
                        return t
                return None
            assert wait(lambda: frozen_at(events['probe_setpoints'], n_probe) is not None)
            with lock:
                stop_published.append(frozen_at(events['setpoint_pub'], n_pub) - start)
                stop_received.append(frozen_at(events['probe_setpoints'], n_probe) - start)
        results['stop_to_zero_duty_at_driver'] = summary(stop_driver)
        results['stop_to_frozen_setpoints_published'] = summary(stop_published)
        results['stop_to_frozen_setpoints_received'] = summary(stop_received)
        results['close_to_first_setpoint_published'] = summary(decide_published)
        results['close_to_first_setpoint_received'] = summary(decide_received)
    finally:
        for executor in executors:
            executor.shutdown()
        for thread in threads:
            thread.join(timeout=5)
        for node in (controller, driver, probe, echo):
            node.destroy_node()
        rclpy.shutdown(context=context)
    return results


# ------------------------------------------------------------------ PID tracking

class SimMotor:
    """amph_sim's gear motor with its tendon's (or gear train's) load, for MockHand."""

    def __init__(self, motor_name):
        from amph_sim.tendon import GearMotor, HandParams, Tendon
        params = HandParams()
        self.motor = GearMotor(params.motor)
        self.tendon = None
        if motor_name != 'thumb_rotation':
            self.tendon = Tendon(params.tendon_params(motor_name), params.spring)
        self.substeps = 5

    def step(self, duty, dt):
        h = dt / self.substeps
        for _ in range(self.substeps):
            load = 0.0
            if self.tendon is not None:
                tension, _ = self.tendon.static_equilibrium(self.motor.angle)
                load = tension * self.tendon.params.spool_radius
            self.motor.step(duty, load, h)
        return self.motor.angle


def step_metrics(times, trace, start, target, band=0.02):
    """Rise time 10-90 %, overshoot (% of the step and rad), 2 % settling (s)."""
    span = target - start
    if abs(span) < 1e-9:
        return None
    t10 = t90 = None
    peak = 0.0
    for t, x in zip(times, trace):
        frac = (x - start) / span
        if t10 is None and frac >= 0.1:
            t10 = t
        if t90 is None and frac >= 0.9:
            t90 = t
        peak = max(peak, frac)
    settle = None
    tol = band * abs(span)
    for i in range(len(trace) - 1, -1, -1):
        if abs(trace[i] - target) > tol:
            settle = times[i + 1] if i + 1 < len(times) else None
            break
    else:
        settle = times[0]
    return {'rise_s': None if t10 is None or t90 is None else round(t90 - t10, 4),
            'overshoot_pct': round(max(0.0, peak - 1.0) * 100, 2),
            'overshoot_rad': round(max(0.0, peak - 1.0) * abs(span), 4),
            'settle_s': None if settle is None else round(settle, 4),
            'final_error_rad': round(trace[-1] - target, 4)}


def run_driver(table, grasp, mode, gains, seconds=2.5, control_dt=0.005, ctrl_dt=0.02):
    from amph_control.hand_controller import HandController
    from amph_control.mock_hand import MockHand
    from amph_control.motor_driver import load_pin_map, make_pin_factory, MotorDriver
    from amph_control.motor_driver_node import default_pins_path
    from amph_control.postures import MOTOR_NAMES

    factory = make_pin_factory('mock')
    driver = MotorDriver(load_pin_map(default_pins_path()), table.limits, factory,
                         counts_per_rev=3.0, gear_ratio=250.0, stall_time_s=10.0, **gains)
    hand = MockHand(driver, factory, models=[SimMotor(m) for m in MOTOR_NAMES])
    ctrl = HandController(table, now=0.0)
    target = table[grasp].targets
    if mode == 'ramp':
        ctrl.command('grasp', grasp, 'bench', now=0.0)
    now, next_ctrl = 0.0, 0.0
    times, traces, setpoint_traces = [], [[] for _ in MOTOR_NAMES], [[] for _ in MOTOR_NAMES]
    setpoints = target if mode == 'step' else ctrl.step(0.0)
    try:
        while now < seconds - 1e-9:
            if mode == 'ramp' and now >= next_ctrl - 1e-12:
                setpoints = ctrl.step(now)
                next_ctrl += ctrl_dt
            driver.set_setpoints([], setpoints, now)
            now += control_dt
            driver.step(now)
            hand.advance(control_dt)
            positions = driver.states()[1]
            times.append(now)
            for i, p in enumerate(positions):
                traces[i].append(p)
                setpoint_traces[i].append(setpoints[i])
        edges = hand.edges_driven
    finally:
        driver.close()
    per_motor = {}
    for i, name in enumerate(MOTOR_NAMES):
        if mode == 'step':
            metrics = step_metrics(times, traces[i], 0.0, target[i])
        else:
            if abs(target[i]) < 1e-9:
                continue
            arrive = next((t for t, x in zip(times, traces[i])
                           if abs(x - target[i]) <= 0.05), None)
            lag = max(abs(s - x) for s, x in zip(setpoint_traces[i], traces[i]))
            metrics = {'arrival_s': None if arrive is None else round(arrive, 4),
                       'ramp_end_s': round(target[i] / table[grasp].speed, 4),
                       'max_lag_rad': round(lag, 4),
                       'final_error_rad': round(traces[i][-1] - target[i], 4)}
        if metrics is not None:
            per_motor[name] = metrics
    return per_motor, edges


def worst(per_motor, key, absolute=False):
    values = [m[key] for m in per_motor.values() if m.get(key) is not None]
    if not values:
        return None
    return max(values, key=abs) if absolute else max(values)


def pid_tracking():
    from amph_common import GRASPS
    from amph_control.postures import load_postures
    from amph_sim.tendon import DEFAULT_PID
    table = load_postures()
    driver_gains = dict(kp=2.5, ki=1.5, kd=0.04, integral_limit=0.4, derivative_filter_s=0.01)
    p_only = dict(kp=2.5, ki=0.0, kd=0.0, integral_limit=0.4, derivative_filter_s=0.01)
    out = {'model': 'amph_sim.tendon.GearMotor + Tendon static load (free air)',
           'driver_gains': driver_gains,
           'sim_default_pid': {k: DEFAULT_PID[k] for k in driver_gains},
           'grasps': {}}
    edges_total = 0
    for grasp in GRASPS:
        step_pid, e1 = run_driver(table, grasp, 'step', driver_gains)
        step_p, e2 = run_driver(table, grasp, 'step', p_only)
        ramp, e3 = run_driver(table, grasp, 'ramp', driver_gains)
        edges_total += e1 + e2 + e3
        out['grasps'][grasp] = {
            'step_pid': {'per_motor': step_pid,
                         'worst_rise_s': worst(step_pid, 'rise_s'),
                         'worst_overshoot_pct': worst(step_pid, 'overshoot_pct'),
                         'worst_settle_s': worst(step_pid, 'settle_s'),
                         'worst_final_error_rad': worst(step_pid, 'final_error_rad', True)},
            'step_p_only': {'worst_rise_s': worst(step_p, 'rise_s'),
                            'worst_overshoot_pct': worst(step_p, 'overshoot_pct'),
                            'worst_final_error_rad': worst(step_p, 'final_error_rad', True)},
            'ramp_pid': {'per_motor': ramp,
                         'worst_arrival_s': worst(ramp, 'arrival_s'),
                         'worst_lag_rad': worst(ramp, 'max_lag_rad')},
        }
    out['encoder_edges_simulated'] = edges_total
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trials', type=int, default=40)
    parser.add_argument('--no-ros', action='store_true', help='skip the ROS latencies')
    args = parser.parse_args(argv)
    report = {'machine': machine(), 'goals': {'stop_latency_median_ms': 20.0,
                                              'decision_ms': 5.0}}
    report['decision_core'] = core_decision()
    if not args.no_ros:
        report['ros'] = ros_latencies(args.trials)
    report['pid_tracking'] = pid_tracking()

    print(f"machine: {report['machine']['processor']}, {report['machine']['cpus']} CPUs")
    print(f"{'measure':44s} {'median ms':>10s} {'p95 ms':>9s} {'max ms':>9s}")
    rows = [('decision (state machine only)', report['decision_core'])]
    for key, value in report.get('ros', {}).items():
        rows.append((key.replace('_', ' '), value))
    for name, s in rows:
        print(f"{name:44s} {s['median_ms']:10.3f} {s['p95_ms']:9.3f} {s['max_ms']:9.3f}")
    print()
    print(f"{'grasp':12s} {'rise s':>7s} {'overshoot %':>12s} {'settle s':>9s} "
          f"{'P-only err rad':>15s} {'PID err rad':>12s} {'ramp arrive s':>14s} {'lag rad':>8s}")
    for grasp, g in report['pid_tracking']['grasps'].items():
        s, p, r = g['step_pid'], g['step_p_only'], g['ramp_pid']
        print(f"{grasp:12s} {s['worst_rise_s']:7.3f} {s['worst_overshoot_pct']:12.2f} "
              f"{s['worst_settle_s']:9.3f} {p['worst_final_error_rad']:15.4f} "
              f"{s['worst_final_error_rad']:12.4f} {r['worst_arrival_s']:14.3f} "
              f"{r['worst_lag_rad']:8.3f}")
    write_json(report, os.path.join(TOP, 'out', 'bench', 'control.json'), indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
