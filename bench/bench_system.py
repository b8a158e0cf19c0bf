"""End-to-end system figures: EMG onset, sentence and STOP -> setpoints; writes system.json.

    python bench/bench_system.py [--pairs N] [--trials N] [--minutes M | --no-soak]
        [--mode processes|inprocess] [--also-inprocess] [--kill NODE,...] [--plot PNG]

Latencies (one process): the real nodes (emg_source replaying libemg's Myo recordings,
gesture_node trained on the other repetitions, nlu_node, hand_controller), each spun by its
own executor thread as bench_control.py does (the gesture node by a MultiThreadedExecutor,
as its main() does), talking through the middleware; the bench's probe node publishes
/nlu/text and /hand/command and receives /hand/setpoints, /emg/gesture and /hand/command.

The EMG source sends Myo-sized packets (2 samples, every 10 ms), each at its last sample's
time.

1. Gesture onset in the replayed EMG stream (sample time of the first sample of a scripted
   fist or spread segment) -> first changed /hand/setpoints received (CLOSE on fist, OPEN on
   spread). Split at the deciding window's last sample (the Gesture stamp): "window" =
   onset -> that sample (EMG window and classifier), "after" = that sample -> setpoints
   received (pacing of the chunk, gesture node, command hop, hand controller, setpoint hop).
   Goals: median <= 100 ms in all, <= 10 ms after the window.
2. Sentence on /nlu/text -> first changed setpoints received. Goal <= 20 ms.
3. STOP on /hand/command mid-grasp -> first setpoints equal to the frozen ones. Goal <= 20 ms.
Baseline, same run: one std_msgs/String hop between two executor threads.

Soak (separate processes through amph_control.bringup.Supervisor, the real path): simulator
(physics; its own camera renders only ~7 fps here, so a synthetic 30 fps camera process
stands in), example_collector, dataset_recorder (into out/bench/system_soak_dataset),
emg_source (200 Hz, looping), gesture, nlu, hand_controller, for --minutes; every second a
command (sentence / OPEN / CLOSE / STOP in turn); every 5 s the RSS of each node process,
the command -> setpoints latency and the age of /camera/image_raw and /emg/raw messages on
receipt; growth = mean of the last third minus the first third, after 15 s of settling.
--kill NODE[,NODE]: SIGKILL each at evenly spaced times and restart it 2 s later: the others
must stay alive, a restarted hand controller must not resume the grasp it was killed in,
and no example may be lost: the bench labels a frame every 5 s (and three while a killed
dataset recorder is down); the restarted recorder must store those from the collector's
transient-local history, none twice.
"""

import argparse
import json
import os
import statistics
import sys
import threading
import time

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from amph_common.testing import SpunNodes, wait_until  # noqa: E402
from bench_control import summary  # noqa: E402  (same statistics as the control bench)
from benchlib import machine, save_figure, write_json  # noqa: E402

ONSET_GESTURES = ('fist', 'spread')          # the gesture node's default command map
SENTENCES = ('perform a tripod grasp', 'open the hand')
GRASPS = ('cylindrical', 'spherical', 'hook', 'lateral', 'pinch', 'tripod')


def emg_script(pairs, seed=0, rest_s=1.0, hold_s=1.0):
    """rest, fist, rest, spread ...; rests jitter in 5 ms steps (onsets off the 25 ms grid)."""
    import numpy as np
    rng = np.random.default_rng(seed)
    parts = ['rest:1.5']
    for i in range(pairs):
        for g in ONSET_GESTURES:
            parts.append(f'{g}:{hold_s}')
            parts.append(f'rest:{rest_s + 0.005 * int(rng.integers(0, 40)):.3f}')
    return ','.join(parts)


class System:
    """The real nodes (in this process or as processes), a probe and an echo node."""

    NODES = ('gesture', 'nlu', 'hand_controller')

    def __init__(self, mode='processes', data_dir=None, train_reps='1,2,3', repetition=0,
                 log=None):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import qos_profile_sensor_data, QoSProfile
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from amph_common.testing import isolate_ros_domain
        from amph_control.hand_controller_node import STATUS_QOS
        from amph_msgs.msg import EmgSamples, Gesture, HandCommand, HandStatus
        from amph_perception.emg.dataset import default_data_dir

        isolate_ros_domain()         # this process and its children: own domain, localhost
        self.rclpy = rclpy
        self.mode = mode
        self.HandCommand = HandCommand
        self.String = String
        self.data_dir = data_dir or default_data_dir()
        self.repetition = repetition
        self.train_reps = train_reps
        self.context = Context()
        rclpy.init(context=self.context)
        ctx = self.context
        self.lock = threading.Lock()
        self.setpoints = []            # (time.time(), positions)
        self.gestures = []             # (time.time(), name, stamp seconds)
        self.commands = []             # (time.time(), action, source)
        self.echoes = []               # (time.time(), data)
        self.status = []               # (time.time(), state, active_grasp)
        self.emg = []                  # (time.time(), sequence, stamp of 1st sample, samples)
        self.spun = SpunNodes(ctx)
        self._SingleThreadedExecutor = SingleThreadedExecutor
        self.supervisor = None
        if mode == 'inprocess':
            self._start_inprocess(MultiThreadedExecutor)
        else:
            self._start_processes(log)
        self.probe = Node('bench_system_probe', context=ctx)
        qos = QoSProfile(depth=10)
        self.text_pub = self.probe.create_publisher(String, '/nlu/text', qos)
        self.command_pub = self.probe.create_publisher(HandCommand, '/hand/command', qos)
        self.ping_pub = self.probe.create_publisher(String, '/bench/ping', qos)
        self.probe.create_subscription(JointState, '/hand/setpoints', self._on_setpoints,
                                       qos_profile_sensor_data)
        self.probe.create_subscription(Gesture, '/emg/gesture', self._on_gesture, qos)
        self.probe.create_subscription(HandCommand, '/hand/command', self._on_command, qos)
        self.probe.create_subscription(HandStatus, '/hand/status', self._on_status,
                                       STATUS_QOS)
        self.probe.create_subscription(EmgSamples, '/emg/raw', self._on_emg,
                                       qos_profile_sensor_data)
        self.echo = Node('bench_system_echo', context=ctx)
        self.echo.create_subscription(String, '/bench/ping', self._on_ping, qos)
        for node in (self.probe, self.echo):
            self._spin(node, SingleThreadedExecutor(context=ctx))

    def _start_inprocess(self, MultiThreadedExecutor):
        from rclpy.parameter import Parameter
        from amph_control.hand_controller_node import HandControllerNode
        from amph_language.nlu_node import NluNode
        from amph_perception.gesture_node import GestureNode
        ctx = self.context
        self.controller = HandControllerNode(context=ctx, parameter_overrides=[
            Parameter('startup_wait_s', value=0.0)])
        for node in (self.controller, NluNode(context=ctx)):
            self._spin(node, self._SingleThreadedExecutor(context=ctx))
        gesture = GestureNode(context=ctx, parameter_overrides=[
            Parameter('train_data', value=self.data_dir),
            Parameter('train_repetitions', value=self.train_reps)])
        self._spin(gesture, MultiThreadedExecutor(num_threads=3, context=ctx))

    def _start_processes(self, log):
        from amph_control.bringup import Supervisor
        from amph_control.system_plan import plan
        entries = plan('sim', only=list(self.NODES), overrides={
            'gesture': {'train_data': self.data_dir, 'train_repetitions': self.train_reps},
            'hand_controller': {'startup_wait_s': 0.0}})
        self._log = open(log or os.devnull, 'w', encoding='utf-8')
        self.supervisor = Supervisor(entries, out=self._log)
        self.supervisor.start_all()

    def _spin(self, node, executor):
        self.spun.add(node, executor)

    # ---------------------------------------------------------------- callbacks
    def _on_setpoints(self, msg):
        with self.lock:
            self.setpoints.append((time.time(), tuple(msg.position)))

    def _on_gesture(self, msg):
        with self.lock:
            self.gestures.append((time.time(), msg.name,
                                  msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))

    def _on_command(self, msg):
        with self.lock:
            self.commands.append((time.time(), int(msg.action), msg.source))

    def _on_status(self, msg):
        with self.lock:
            self.status.append((time.time(), msg.state, msg.active_grasp))

    def _on_emg(self, msg):
        with self.lock:
            self.emg.append((time.time(), int(msg.sequence),
                             msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                             len(msg.data) // max(1, int(msg.channel_count))))

    def _on_ping(self, msg):
        with self.lock:
            self.echoes.append((time.time(), msg.data))

    # ---------------------------------------------------------------- helpers
    @staticmethod
    def wait(condition, timeout=5.0):
        return wait_until(condition, timeout, period=0.0005)

    def ready(self, timeout=60.0):
        """Every node discovered (the gesture node trains first) and setpoints flowing."""
        return self.wait(lambda: self.command_pub.get_subscription_count() >= 2
                         and self.text_pub.get_subscription_count() >= 1
                         and self.ping_pub.get_subscription_count() >= 1
                         and self.probe.count_subscribers('/emg/raw') >= 2
                         and self.probe.count_publishers('/emg/gesture') >= 1
                         and bool(self.setpoints) and bool(self.status), timeout)

    def state(self):
        with self.lock:
            return self.status[-1][1:] if self.status else (None, None)

    def last_setpoints(self):
        with self.lock:
            return self.setpoints[-1][1] if self.setpoints else None

    def first_change(self, since, reference, tol=1e-6):
        """First setpoints received after `since` that differ from `reference`."""
        with self.lock:
            for t, pos in self.setpoints:
                if t > since and any(abs(a - b) > tol for a, b in zip(pos, reference)):
                    return t, pos
        return None

    def first_frozen(self, since, hold=3):
        """First setpoints after `since` repeated unchanged by the next `hold` messages."""
        with self.lock:
            after = [(t, p) for t, p in self.setpoints if t > since]
        for i in range(len(after) - hold):
            if all(after[i + k][1] == after[i][1] for k in range(1, hold + 1)):
                return after[i]
        return None

    def settled(self, target=None, quiet_s=0.1):
        """Setpoints static for quiet_s (and equal to target if given)."""
        now = time.time()
        with self.lock:
            recent = [p for t, p in self.setpoints if t > now - quiet_s]
        if len(recent) < 2 or any(p != recent[0] for p in recent):
            return False
        return target is None or all(abs(a - b) < 1e-6 for a, b in zip(recent[0], target))

    def send_text(self, text):
        start = time.time()
        self.text_pub.publish(self.String(data=text))
        return start

    def send_command(self, action, grasp=''):
        start = time.time()
        self.command_pub.publish(self.HandCommand(action=action, grasp=grasp, source='bench'))
        return start

    def open_and_settle(self, via_text=False, timeout=5.0):
        if via_text:
            self.send_text(SENTENCES[1])
        else:
            self.send_command(self.HandCommand.OPEN)
        return self.wait(lambda: self.state()[0] == 'open' and self.settled([0.0] * 6),
                         timeout)

    def start_emg(self, script):
        """Start a replaying emg_source (real-time pacing, no loop); returns its onsets."""
        from amph_perception.emg.sources import ReplaySource
        with self.lock:
            self.emg.clear()
        params = {'source': 'replay', 'repetition': self.repetition, 'loop': False,
                  'script': script, 'data_dir': self.data_dir}
        if self.mode == 'inprocess':
            # every node shares one GIL here: 100 Myo-sized packets a second starve the
            # executors for up to a second at a time (samples lost, the window emptied), so
            # the in-process wiring check replays 8-sample chunks; the processes mode (the
            # figures) and the demo send Myo packets
            params['chunk_size'] = 8
            from rclpy.parameter import Parameter
            from amph_perception.emg_source_node import EmgSourceNode
            node = EmgSourceNode(context=self.context, parameter_overrides=[
                Parameter(k, value=v) for k, v in params.items()])
            self._spin(node, self._SingleThreadedExecutor(context=self.context))
        else:
            from amph_control.system_plan import plan
            entry = plan('sim', only=['emg_source'], overrides={'emg_source': params})[0]
            self.supervisor.entries[entry.name] = entry
            self.supervisor.start(entry.name)
        return ReplaySource(self.data_dir, script, repetition=self.repetition, loop=False)

    def stream_start(self):
        """Time of sample 0 of the EMG stream (ROS clock), from any chunk received."""
        with self.lock:
            if not self.emg:
                return None
            _, sequence, stamp, _ = self.emg[0]
        return stamp - sequence / 200.0

    def pids(self):
        if self.supervisor is None:
            return {'bench (all nodes)': os.getpid()}
        return {n: p.pid for n, p in self.supervisor.procs.items()}

    def close(self):
        self.spun.close()
        if self.supervisor is not None:
            codes = self.supervisor.stop_all()
            self._log.close()
            return codes
        return None


# -------------------------------------------------------------------- measurements

def baseline_hop(system, trials):
    hops = []
    for i in range(trials):
        token = f'{i}:{time.time()}'
        start = time.time()
        system.ping_pub.publish(system.String(data=token))
        if system.wait(lambda: system.echoes and system.echoes[-1][1] == token, 2.0):
            hops.append(system.echoes[-1][0] - start)
        time.sleep(0.01)
    return summary(hops)


def sentence_latency(system, trials):
    """Sentence -> first changed setpoints; the hand is opened and settled before each."""
    delays, missed = [], 0
    for i in range(trials):
        system.open_and_settle(via_text=True)
        time.sleep(0.02 + 0.013 * (i % 7) / 7)
        reference = system.last_setpoints()
        start = system.send_text(SENTENCES[0])
        got = None
        if system.wait(lambda: system.first_change(start, reference) is not None, 2.0):
            got = system.first_change(start, reference)
        system.wait(lambda: system.state() == ('grasping', 'tripod'), 1.0)
        if got is None or system.state()[1] != 'tripod':
            missed += 1
            continue
        delays.append(got[0] - start)
    out = summary(delays)
    out['missed'] = missed
    out['sentence'] = SENTENCES[0]
    return out


def stop_latency(system, trials):
    """STOP mid-grasp -> first setpoints that stay frozen (and are not moving any more)."""
    HC = system.HandCommand
    delays, missed, drift = [], 0, 0
    for trial in range(trials):
        system.open_and_settle()
        system.send_command(HC.GRASP, 'cylindrical')
        time.sleep(0.08 + 0.002 * (trial % 10))
        start = system.send_command(HC.STOP)
        if not (system.wait(lambda: system.state()[0] == 'stopped', 2.0)
                and system.wait(lambda: system.first_frozen(start) is not None, 2.0)):
            missed += 1
            continue
        t, frozen = system.first_frozen(start)
        if all(abs(v) < 1e-9 for v in frozen):
            missed += 1                      # STOP came before the grasp moved: not a trial
            continue
        delays.append(t - start)
        time.sleep(0.15)                     # more ticks: still frozen?
        with system.lock:
            later = [p for tt, p in system.setpoints if tt > t]
        if any(p != frozen for p in later):
            drift += 1
    out = summary(delays)
    out['missed'] = missed
    out['moved_after_freeze'] = drift
    return out


def emg_latency(system, pairs):
    """Replay a scripted session; onset -> first changed setpoints, split at the window."""
    script = emg_script(pairs)
    src = system.start_emg(script)
    rate = src.sample_rate_hz
    duration = len(src.samples) / rate
    system.wait(lambda: system.stream_start() is not None, 30.0)
    system.wait(lambda: time.time() > system.stream_start() + duration + 1.0, duration + 30.0)
    t0 = system.stream_start()
    bounds = [s for s, _ in src.onsets[1:]] + [len(src.samples)]
    rows, skipped_moving = [], 0
    with system.lock:
        setpoints = list(system.setpoints)
        gestures = list(system.gestures)
        commands = list(system.commands)
        chunks = list(system.emg)
    for (start, g), end in zip(src.onsets, bounds):
        if g not in ONSET_GESTURES:
            continue
        onset, seg_end = t0 + start / rate, t0 + end / rate
        before = [p for t, p in setpoints if onset - 0.1 <= t <= onset]
        if len(before) < 2 or any(p != before[-1] for p in before):
            skipped_moving += 1                 # the hand was still ramping: no clean change
            continue
        reference = before[-1]
        change = next((t for t, p in setpoints if onset < t < seg_end
                       and any(abs(a - b) > 1e-6 for a, b in zip(p, reference))), None)
        decided = next(((t, stamp) for t, name, stamp in gestures
                        if onset <= stamp < seg_end and name == g), None)
        action = system.HandCommand.CLOSE if g == 'fist' else system.HandCommand.OPEN
        command = next((t for t, a, s in commands if onset < t < seg_end and a == action
                        and s == 'emg'), None)
        chunk = None
        if decided is not None:
            # the chunk holding the window's last sample, as the probe received it
            last = int(round((decided[1] - t0) * rate))
            chunk = next((t for t, seq, _, n in chunks if seq <= last < seq + n), None)
        rows.append({'gesture': g, 'onset_s': round(onset - t0, 3),
                     'total_s': None if change is None else change - onset,
                     'window_s': None if decided is None else decided[1] - onset,
                     'after_window_s': (None if change is None or decided is None
                                        else change - decided[1]),
                     'chunk_received_s': (None if chunk is None or decided is None
                                          else chunk - decided[1]),
                     'chunk_to_gesture_s': (None if chunk is None or decided is None
                                            else decided[0] - chunk),
                     'gesture_received_s': None if decided is None else decided[0] - onset,
                     'command_received_s': None if command is None else command - onset,
                     'command_to_setpoints_s': (None if command is None or change is None
                                                else change - command)})
    out = {'script_s': round(duration, 2), 'onsets': len(rows),
           'skipped_hand_still_moving': skipped_moving,
           'missed': sum(r['total_s'] is None for r in rows)}
    for key in ('total_s', 'window_s', 'after_window_s', 'chunk_received_s',
                'chunk_to_gesture_s', 'gesture_received_s', 'command_received_s',
                'command_to_setpoints_s'):
        out[key[:-2]] = summary([r[key] for r in rows if r[key] is not None])
    out['by_gesture'] = {g: summary([r['total_s'] for r in rows
                                     if r['gesture'] == g and r['total_s'] is not None])
                         for g in ONSET_GESTURES}
    out['rows'] = rows
    return out


# -------------------------------------------------------------------- soak

def rss_kb(pid):
    try:
        with open(f'/proc/{pid}/status', encoding='ascii') as stream:
            for line in stream:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def growth(series):
    """Mean of the last third minus the mean of the first third (None if too short)."""
    vals = [v for v in series if v is not None]
    if len(vals) < 6:
        return None
    k = len(vals) // 3
    return statistics.fmean(vals[-k:]) - statistics.fmean(vals[:k])


def camera_publisher(fps, width=320, height=240):
    """Synthetic palm camera: rgb8 frames stamped at publication, at `fps`, until SIGINT."""
    import numpy as np
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image
    rclpy.init()
    node = Node('synthetic_camera')
    pub = node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    frames = [np.random.default_rng(i).integers(0, 255, (height, width, 3), np.uint8)
              .tobytes() for i in range(4)]
    count = [0]

    def tick():
        msg = Image(height=height, width=width, encoding='rgb8', step=3 * width)
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.header.frame_id = 'palm_camera'
        msg.data = frames[count[0] % len(frames)]
        count[0] += 1
        pub.publish(msg)
    node.create_timer(1.0 / fps, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def stored_examples(folder):
    """Paths of the PNGs the dataset recorder stored under folder."""
    out = set()
    for root, _, files in os.walk(folder):
        out.update(os.path.join(root, f) for f in files if f.endswith('.png'))
    return out


def stored_keys(folder):
    """(example stamp, image stamp) of every stored example, one per PNG (duplicates kept)."""
    from amph_perception.vision.dataset import example_key, list_examples
    if not os.path.isdir(folder):
        return []
    return [example_key(e.meta) for e in list_examples(folder)]


def soak(minutes, log_path, settle_s=15.0, kill=''):
    """Nodes as processes (Supervisor); probe in this process; RSS and latency over time."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data, QoSProfile
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import String

    from amph_common.testing import isolate_ros_domain
    from amph_control.bringup import command_line, Supervisor
    from amph_control.system_plan import NodeEntry, plan
    from amph_msgs.msg import EmgSamples, GraspExample, GraspLabel, HandCommand
    from amph_perception.vision.ros_convert import stamp_ns

    isolate_ros_domain()                 # the children inherit ROS_DOMAIN_ID / localhost
    names = ['simulator', 'example_collector', 'dataset_recorder', 'emg_source', 'gesture',
             'nlu', 'hand_controller']
    dataset = os.path.join(os.path.dirname(log_path), 'system_soak_dataset')
    if os.path.isdir(dataset):
        import shutil
        shutil.rmtree(dataset)
    victims = [v.strip() for v in kill.split(',') if v.strip()]
    unknown = [v for v in victims if v not in names]
    if unknown:
        raise ValueError(f'--kill: unknown node(s) {unknown}; choose from {names}')
    # the simulator's own camera renders ~7 fps on this loaded 2-core machine: physics
    # only, and a synthetic 30 fps camera process instead
    entries = plan('sim', only=names, overrides={
        'simulator': {'camera_fps': 0.0},
        'dataset_recorder': {'dataset_dir': dataset},
        'emg_source': {'source': 'replay', 'loop': True,
                       'script': 'rest:6,fist:1.5,rest:6,spread:1.5'}})
    entries.append(NodeEntry('synthetic_camera', 'bench', 'bench_system.py'))
    names.append('synthetic_camera')

    def argv_for(entry):
        if entry.name == 'synthetic_camera':
            return [sys.executable, os.path.abspath(__file__), '--camera-publisher', '30']
        return command_line(entry)
    os.makedirs(os.path.dirname(log_path), exist_ok=True)
    log = open(log_path, 'w', encoding='utf-8')
    sup = Supervisor(entries, out=log, argv_for=argv_for)
    context = Context()
    rclpy.init(context=context)
    probe = Node('bench_system_soak', context=context)
    lock = threading.Lock()
    ev = {'setpoints': [], 'camera_age': [], 'emg_age': [], 'frames': 0, 'chunks': 0,
          'examples': 0, 'commands': [], 'example_keys': []}

    def now_s():
        return time.time()

    def stamp_s(msg):
        return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    def on_setpoints(msg):
        with lock:
            ev['setpoints'].append((now_s(), tuple(msg.position)))
            if len(ev['setpoints']) > 2000:
                del ev['setpoints'][:1000]

    def on_image(msg):
        with lock:
            ev['camera_age'].append((now_s(), now_s() - stamp_s(msg)))
            ev['frames'] += 1

    def on_emg(msg):
        t = now_s()
        with lock:
            # age of the chunk's last sample on receipt
            n = len(msg.data) // max(int(msg.channel_count), 1)
            ev['emg_age'].append((t, t - stamp_s(msg) - (n - 1) / msg.sample_rate_hz))
            ev['chunks'] += 1

    def on_example(msg):
        with lock:
            ev['examples'] += 1
            ev['example_keys'].append((stamp_ns(msg.header.stamp),
                                       stamp_ns(msg.image.header.stamp)))

    def on_command(msg):
        with lock:
            ev['commands'].append((now_s(), int(msg.action), msg.source))
    qos = QoSProfile(depth=10)
    probe.create_subscription(HandCommand, '/hand/command', on_command, qos)
    probe.create_subscription(GraspExample, '/grasp/example', on_example, qos)
    probe.create_subscription(JointState, '/hand/setpoints', on_setpoints,
                              qos_profile_sensor_data)
    probe.create_subscription(Image, '/camera/image_raw', on_image, qos_profile_sensor_data)
    probe.create_subscription(EmgSamples, '/emg/raw', on_emg, qos_profile_sensor_data)
    cmd_pub = probe.create_publisher(HandCommand, '/hand/command', qos)
    text_pub = probe.create_publisher(String, '/nlu/text', qos)
    label_pub = probe.create_publisher(GraspLabel, '/grasp/label', qos)

    def send_label(k):
        label_pub.publish(GraspLabel(grasp=GRASPS[k % len(GRASPS)], source='bench'))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    samples = []          # per 5 s: t, rss per node, command latencies, ages
    cmd_lat = []          # (t, latency s, kind)
    t_start = time.time()
    try:
        sup.start_all()
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline and not (
                ev['frames'] > 30 and ev['chunks'] > 40 and ev['setpoints']
                and cmd_pub.get_subscription_count() >= 1
                and text_pub.get_subscription_count() >= 1):
            time.sleep(0.2)
        warm = time.time() - t_start
        end = time.monotonic() + minutes * 60.0
        cycle = [('text', SENTENCES[0]), ('cmd', HandCommand.OPEN),
                 ('cmd', HandCommand.CLOSE), ('cmd', HandCommand.STOP),
                 ('text', SENTENCES[1])]
        i = 0
        next_sample = time.monotonic()
        kill_at = [time.monotonic() + minutes * 60.0 * (k + 1) / (len(victims) + 1)
                   for k in range(len(victims))]
        kills = []
        while time.monotonic() < end:
            if victims and len(kills) < len(victims) and time.monotonic() >= kill_at[
                    len(kills)]:
                kills.append(kill_and_restart(sup, victims[len(kills)], probe, ev, lock,
                                              dataset, t_start, cmd_pub, send_label))
                continue
            kind, what = cycle[i % len(cycle)]
            i += 1
            if i % 5 == 0:
                send_label(i // 5)              # an example every 5 s (the current frame)
            with lock:
                ref = ev['setpoints'][-1][1] if ev['setpoints'] else None
            start = now_s()
            if kind == 'text':
                text_pub.publish(String(data=what))
            else:
                cmd_pub.publish(HandCommand(action=what, source='bench'))
            # latency: first setpoints received that differ (or, for STOP, the next one)
            got = None
            limit = time.monotonic() + 0.9
            while got is None and time.monotonic() < limit:
                with lock:
                    for t, p in ev['setpoints']:
                        if t > start and (ref is None or p != ref or what == HandCommand.STOP
                                          and kind == 'cmd'):
                            got = t
                            break
                time.sleep(0.001)
            if got is not None:
                cmd_lat.append((start - t_start, got - start, f'{kind}:{what}'))
            if time.monotonic() >= next_sample:
                next_sample += 5.0
                with lock:
                    cam = [a for t, a in ev['camera_age'] if t > now_s() - 5.0]
                    emg = [a for t, a in ev['emg_age'] if t > now_s() - 5.0]
                    ev['camera_age'] = [x for x in ev['camera_age'] if x[0] > now_s() - 10]
                    ev['emg_age'] = [x for x in ev['emg_age'] if x[0] > now_s() - 10]
                recent = [lat for t, lat, _ in cmd_lat if t > now_s() - t_start - 5.0]
                samples.append({
                    't_s': round(now_s() - t_start, 1),
                    'rss_kb': {n: rss_kb(p.pid) for n, p in sup.procs.items()},
                    'alive': {n: p.poll() is None for n, p in sup.procs.items()},
                    'camera_fps': round(len(cam) / 5.0, 1),
                    'camera_age_median_ms': (round(1e3 * statistics.median(cam), 2)
                                             if cam else None),
                    'emg_chunks_per_s': round(len(emg) / 5.0, 1),
                    'emg_age_median_ms': (round(1e3 * statistics.median(emg), 2)
                                          if emg else None),
                    'command_latency_median_ms': (round(1e3 * statistics.median(recent), 2)
                                                  if recent else None)})
            time.sleep(max(0.0, 1.0 - (now_s() - start)))
    finally:
        codes = sup.stop_all()
        executor.shutdown()
        spinner.join(timeout=5)
        probe.destroy_node()
        rclpy.try_shutdown(context=context)
        log.close()
    out = {'minutes': minutes, 'warm_up_s': round(warm, 1), 'nodes': names,
           'exit_codes': codes, 'samples': samples, 'examples_published': ev['examples'],
           'growth_from_s': round(warm + settle_s, 1), 'kills': kills,
           'examples_stored': len(stored_examples(dataset)),
           'commands_sent': i, 'commands_with_setpoint_response': len(cmd_lat),
           'command_latency': summary([lat for _, lat, _ in cmd_lat]), 'growth': {}}
    steady = [s for s in samples if s['t_s'] >= warm + settle_s] or samples
    out['rss_kb_first_last'] = {n: [steady[0]['rss_kb'].get(n), steady[-1]['rss_kb'].get(n)]
                                for n in names} if steady else {}
    for n in names:
        series = [s['rss_kb'].get(n) for s in steady]
        g = None if n in victims else growth(series)      # a restarted process starts anew
        out['growth'][f'rss_{n}_kb'] = None if g is None else round(g, 1)
    for key in ('camera_age_median_ms', 'emg_age_median_ms', 'command_latency_median_ms',
                'camera_fps'):
        g = growth([s[key] for s in steady])
        out['growth'][key] = None if g is None else round(g, 2)
    return out


def kill_and_restart(sup, name, probe, ev, lock, dataset, t_start, cmd_pub, send_label,
                     quiet_s=3.0):
    """SIGKILL one node, restart it after 2 s; the others live, no stale move, no loss.

    The hand controller is killed 0.1 s into a grasp the bench commanded: its restarted
    process must not resume that (stale) grasp, i.e. no setpoint may rise before the next
    command it receives (EMG commands keep coming from the replayed stream). While the
    dataset recorder is down three frames are labelled: the restarted recorder must store
    them (from the collector's transient-local history) and nothing twice.
    """
    import signal
    from amph_msgs.msg import HandCommand
    before = stored_examples(dataset)
    others = [n for n in sup.procs if n != name]
    if name == 'hand_controller':
        # right after an EMG command, so the next one is ~7 s away
        seen = len(ev['commands'])
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            with lock:
                if any(src == 'emg' for _, _, src in ev['commands'][seen:]):
                    break
            time.sleep(0.01)
        cmd_pub.publish(HandCommand(action=HandCommand.GRASP, grasp='cylindrical',
                                    source='bench'))
        time.sleep(0.1)
    t_kill = time.time()
    os.killpg(sup.procs[name].pid, signal.SIGKILL)
    alive_during = True
    deadline = time.monotonic() + 2.0
    labels_at = [0.3, 0.9, 1.5] if name == 'dataset_recorder' else []
    sent_down = 0
    while time.monotonic() < deadline:
        alive_during &= all(sup.procs[n].poll() is None for n in others)
        if labels_at and time.monotonic() >= deadline - 2.0 + labels_at[0]:
            labels_at.pop(0)
            send_label(100 + sent_down)
            sent_down += 1
        time.sleep(0.05)
    code = sup.procs[name].poll()
    sup.start(name)
    t_restart = time.time()
    if name == 'hand_controller':           # until the new process publishes setpoints
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            with lock:
                if ev['setpoints'] and ev['setpoints'][-1][0] > t_restart:
                    break
            time.sleep(0.05)
    time.sleep(quiet_s)
    with lock:
        after_restart = [(t, p) for t, p in ev['setpoints'] if t >= t_restart]
        commands = [(t, a, src) for t, a, src in ev['commands'] if t >= t_kill]
    out = {'node': name, 'killed_at_s': round(t_kill - t_start, 1), 'exit_code': code,
           'others_alive_while_down': alive_during,
           'others_alive_after': all(sup.procs[n].poll() is None for n in others),
           'commands_seen_since_kill': [(round(t - t_start, 2), a, src)
                                        for t, a, src in commands]}
    if name == 'hand_controller':
        first_cmd = min([t for t, _, _ in commands if t >= t_restart] or [float('inf')])
        fresh = [p for t, p in after_restart if t < first_cmd]
        out['first_setpoints_after_restart_s'] = (
            round(after_restart[0][0] - t_restart, 2) if after_restart else None)
        out['setpoints_before_next_command'] = len(fresh)
        out['rose_before_next_command (stale move)'] = any(
            b[j] > a[j] + 1e-9 for a, b in zip(fresh, fresh[1:]) for j in range(len(a)))
    if name == 'dataset_recorder':
        with lock:
            published = list(ev['example_keys'])
        wait_until(lambda: set(published) <= set(stored_keys(dataset)), 20.0, period=0.2)
        keys = stored_keys(dataset)
        with lock:
            down = [k for k in ev['example_keys'] if t_kill * 1e9 <= k[0] <= t_restart * 1e9]
        out['labels_sent_while_down'] = sent_down
        out['examples_published_while_down'] = len(down)
        out['examples_published_total'] = len(published)
        out['examples_missing_on_disk'] = len(set(published) - set(keys))
        out['examples_stored_twice'] = len(keys) - len(set(keys))
    after = stored_examples(dataset)
    out['examples_stored_before'] = len(before)
    out['examples_lost'] = len(before - after)
    return out


def plot_soak(result, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    samples = result['samples']
    t = [s['t_s'] for s in samples]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.6))
    for n in result['nodes']:
        a.plot(t, [(s['rss_kb'].get(n) or 0) / 1024 for s in samples], label=n)
    a.set_xlabel('time (s)')
    a.set_ylabel('RSS (MiB)')
    a.set_title('memory of each node process')
    a.legend(fontsize=6, loc='lower right', ncol=2)
    for key, label in (('command_latency_median_ms', 'command -> setpoints'),
                       ('camera_age_median_ms', 'camera frame age'),
                       ('emg_age_median_ms', 'EMG chunk age')):
        b.plot(t, [s[key] for s in samples], label=label)
    for k in result.get('kills', []):
        for ax in (a, b):
            ax.axvline(k['killed_at_s'], color='grey', ls=':', lw=1)
        a.text(k['killed_at_s'], a.get_ylim()[1], f" kill {k['node']}", fontsize=6,
               va='top', rotation=90)
    b.set_xlabel('time (s)')
    b.set_ylabel('ms (median per 5 s)')
    b.set_title('queue latency')
    b.legend(fontsize=7)
    save_figure(fig, path, dpi=80)


def plot_latencies(lat, path):
    """Per-onset EMG latency split (window / after) and the sentence and STOP figures."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    rows = [r for r in lat['emg_onset_to_setpoints']['rows'] if r['total_s'] is not None
            and r['window_s'] is not None]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.6),
                               gridspec_kw={'width_ratios': [2.2, 1]})
    x = range(len(rows))
    win = [1e3 * r['window_s'] for r in rows]
    after = [1e3 * r['after_window_s'] for r in rows]
    a.bar(x, win, color='tab:blue', label='onset -> deciding window end')
    a.bar(x, after, bottom=win, color='tab:orange', label='window end -> setpoints')
    a.axhline(100, color='k', ls='--', lw=1, label='goal 100 ms')
    a.set_xticks(list(x))
    a.set_xticklabels([r['gesture'][0] for r in rows], fontsize=6)
    a.set_xlabel('onset (f = fist -> CLOSE, s = spread -> OPEN)')
    a.set_ylabel('ms')
    a.set_title(f"replayed EMG onset -> changed setpoints ({lat['nodes']})")
    a.legend(fontsize=7)
    names = ['String hop', 'sentence', 'STOP', 'EMG after window']
    keys = [lat['baseline_string_hop'], lat['sentence_to_setpoints'],
            lat['stop_to_frozen_setpoints'], lat['emg_onset_to_setpoints']['after_window']]
    med = [k.get('median_ms', 0) for k in keys]
    p95 = [k.get('p95_ms', 0) for k in keys]
    b.bar(range(4), p95, color='lightgrey', label='p95')
    b.bar(range(4), med, color='tab:green', label='median')
    b.axhline(20, color='k', ls='--', lw=1, label='goal 20 ms (sentence, STOP)')
    b.set_xticks(range(4))
    b.set_xticklabels(names, fontsize=7, rotation=15)
    b.set_ylabel('ms')
    b.set_title('-> setpoints received')
    b.legend(fontsize=7)
    save_figure(fig, path, dpi=80)


# -------------------------------------------------------------------- main

def fmt(s):
    if not s or not s.get('n'):
        return f"{'-':>10s} {'-':>9s} {'-':>9s} {0:>4d}"
    return f"{s['median_ms']:10.2f} {s['p95_ms']:9.2f} {s['max_ms']:9.2f} {s['n']:>4d}"


def latencies(mode, args):
    """Measure the three paths and the baseline, nodes as processes or in this process."""
    out = {'nodes': mode}
    system = System(mode, log=os.path.join(TOP, 'out', 'bench', 'system_nodes.log'))
    try:
        if not system.ready():
            raise RuntimeError('the nodes did not come up')
        time.sleep(0.5)
        out['baseline_string_hop'] = baseline_hop(system, args.trials)
        out['sentence_to_setpoints'] = sentence_latency(system, args.trials)
        out['stop_to_frozen_setpoints'] = stop_latency(system, args.trials)
        system.open_and_settle()
        out['emg_onset_to_setpoints'] = emg_latency(system, args.pairs)
        out['baseline_string_hop_after'] = baseline_hop(system, args.trials)
        out['rss_kb'] = {n: rss_kb(pid) for n, pid in system.pids().items()}
    finally:
        out['exit_codes'] = system.close()
    return out


def print_latencies(lat):
    print(f"latencies: nodes {'as processes' if lat['nodes'] == 'processes' else 'in-process'}")
    print(f"{'path':46s} {'median ms':>10s} {'p95 ms':>9s} {'max ms':>9s} {'n':>4s}")
    emg = lat['emg_onset_to_setpoints']
    rows = [('baseline: one String hop', lat['baseline_string_hop']),
            ('EMG onset -> changed setpoints (goal 100)', emg['total']),
            ('  onset -> deciding window end', emg['window']),
            ('  window end -> setpoints (goal 10)', emg['after_window']),
            ('    window end -> its chunk received', emg['chunk_received']),
            ('    chunk -> /emg/gesture received', emg['chunk_to_gesture']),
            ('    /hand/command -> setpoints received', emg['command_to_setpoints']),
            ('  onset -> /emg/gesture received', emg['gesture_received']),
            ('  onset -> /hand/command received', emg['command_received']),
            ('sentence -> changed setpoints (goal 20)', lat['sentence_to_setpoints']),
            ('STOP -> frozen setpoints (goal 20)', lat['stop_to_frozen_setpoints']),
            ('baseline again, after', lat['baseline_string_hop_after'])]
    for name, s in rows:
        print(f'{name:46s} {fmt(s)}')
    print(f"EMG: {emg['onsets']} onsets, {emg['missed']} missed, "
          f"{emg['skipped_hand_still_moving']} skipped (hand still moving)")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--pairs', type=int, default=10,
                        help='fist/spread pairs in the replayed EMG script')
    parser.add_argument('--trials', type=int, default=30, help='sentence and STOP trials')
    parser.add_argument('--minutes', type=float, default=1.0, help='soak length')
    parser.add_argument('--no-soak', action='store_true')
    parser.add_argument('--mode', choices=('processes', 'inprocess'), default='processes',
                        help='latencies with the nodes as processes (bringup.Supervisor, '
                        'the real path) or in this process')
    parser.add_argument('--also-inprocess', action='store_true',
                        help='measure the latencies in-process too, for comparison')
    parser.add_argument('--kill', default='',
                        help='soak: SIGKILL this node half-way and restart it 2 s later')
    parser.add_argument('--out', default=os.path.join(TOP, 'out', 'bench', 'system.json'))
    parser.add_argument('--plot', default='',
                        help='draw the soak to this PNG (docs/img/system_soak.png)')
    parser.add_argument('--latency-plot', default='',
                        help='draw the latencies to this PNG (docs/img/system_latency.png)')
    parser.add_argument('--replot', default='', metavar='JSON',
                        help='only redraw --plot / --latency-plot from a written report')
    parser.add_argument('--camera-publisher', type=float, default=0.0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.camera_publisher:
        return camera_publisher(args.camera_publisher)
    if args.replot:
        with open(args.replot, encoding='utf-8') as stream:
            old = json.load(stream)
        if args.plot and 'soak' in old:
            plot_soak(old['soak'], args.plot)
        if args.latency_plot:
            plot_latencies(old['latencies'], args.latency_plot)
        return 0
    report = {'machine': machine(),
              'goals_ms': {'emg_onset_to_setpoints_median': 100.0,
                           'emg_after_window_median': 10.0,
                           'sentence_to_setpoints': 20.0, 'stop_to_frozen_setpoints': 20.0},
              'latency_nodes': args.mode,
              'how': 'real nodes, as processes through amph_control.bringup.Supervisor '
                     '(processes) or in this process with one executor thread each '
                     '(inprocess); the probe runs in this process; soak: processes'}
    os.makedirs(os.path.join(TOP, 'out', 'bench'), exist_ok=True)
    report['latencies'] = latencies(args.mode, args)
    if args.also_inprocess and args.mode != 'inprocess':
        report['latencies_inprocess'] = latencies('inprocess', args)
    report['machine']['load_average_after_latencies'] = [
        round(v, 2) for v in os.getloadavg()]
    if args.latency_plot:
        plot_latencies(report['latencies'], args.latency_plot)
    if not args.no_soak and args.minutes > 0:
        report['soak'] = soak(args.minutes, os.path.join(TOP, 'out', 'bench',
                                                         'system_soak.log'), kill=args.kill)
        if args.plot:
            plot_soak(report['soak'], args.plot)

    m = report['machine']
    m = report['machine']
    print(f"machine: {m['processor']}, {m['cpus']} CPUs, load {m['load_average_1_5_15']}")
    print_latencies(report['latencies'])
    if 'latencies_inprocess' in report:
        print_latencies(report['latencies_inprocess'])
    if 'soak' in report:
        s = report['soak']
        last = s['samples'][-1] if s['samples'] else {}
        print(f"soak: camera {last.get('camera_fps')} fps, EMG {last.get('emg_chunks_per_s')} "
              f"chunks/s, examples published {s['examples_published']}")
        print('RSS kB (first, last after settling):', s['rss_kb_first_last'])
        print(f"soak {s['minutes']} min: {s['commands_sent']} commands, "
              f"command->setpoints {fmt(s['command_latency'])}")
        print('growth (last third - first third):',
              {k: v for k, v in s['growth'].items()})
        print('exit codes:', s['exit_codes'])
        print(f"examples: {s['examples_published']} published, {s['examples_stored']} stored")
        for k in s['kills']:
            print('kill/restart:', {key: v for key, v in k.items()
                                    if key != 'commands_seen_since_kill'})
    write_json(report, args.out, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
