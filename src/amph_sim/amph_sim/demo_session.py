"""`make demo`: a scripted session of the whole system, headless, in simulation.

    ros2 run amph_sim demo [--out out/demo] [--per-object 40] [--seed 0] [--json]
        [--objects 013_apple,011_banana] [--corrections 1]     (a shorter session)

1. Prepares (cached): palm-camera images of the seven YCB objects from render_dataset, and
   a first grasp model trained on six of them (no banana), as the paper's adaptation
   experiment starts.
2. Starts the system's nodes as processes from the shared plan (amph_control's
   config/system.yaml, as `bringup` does): simulator, classifier, example collector, dataset
   recorder, trainer, gesture node, speech and NLU nodes, hand controller. The EMG source is
   this tool itself: it replays the real Myo recordings (libemg's tests/data), rest by
   default and a fist or spread segment when the script says so.
3. For each object: place it; EMG fist closes; the classifier's grasp is executed; the
   simulator judges whether the object is held (stand removed); EMG spread opens.
4. Corrections: the object the first model grasped wrongly (the banana first) is met again
   on --corrections new poses; when it got all of them right, or the hand did the wanted
   grasp on every new pose anyway, the wearer's own preference (--prefer, default: the
   banana held in a pinch rather than the classifier's grasp) is taught the same way.
   Each time the hand closes with the classifier's grasp; only when that is not the
   wanted one does the wearer speak a correction synthesised by espeak-ng ("hand, no,
   perform a pinch grasp"), which the speech node hears, the NLU node understands, the
   controller executes and the collector uses to label the pre-grasp image. The trainer
   adapts on the corrections; the classifier hot-swaps the model; the object on unseen
   poses shows whether the new model now picks the wanted grasp (reported either way).
5. Prints the timeline and a summary table; writes report.json, report.md and PNG
   snapshots of the palm camera to --out.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np


PAPER_GRASPS = {
    '013_apple': 'spherical', '025_mug': 'cylindrical', '019_pitcher_base': 'hook',
    '009_gelatin_box': 'lateral', '031_spoon': 'tripod', '062_dice': 'pinch',
    '011_banana': 'tripod',
}
OBJECTS = tuple(PAPER_GRASPS)
NEW_OBJECT = '011_banana'
NODES = ('simulator', 'classifier_node', 'example_collector', 'dataset_recorder',
         'trainer_node', 'gesture', 'speech', 'nlu', 'hand_controller')
CORRECTION = 'no, perform a {grasp} grasp'
#: The wearer's preference taught when the first model already grasps everything as the
#: paper does: the banana by its end in a pinch (held in 3 of 4 grasp trials) instead of
#: the tripod the classifier picks for it.
PREFERENCE = '011_banana:pinch'
UNSEEN_POSES = 3     # poses of the corrected object that no correction labelled
SETTLE_VIEW_S = 0.5   # a placed object rests 0.1 s already (trial.offer); then in view


class DemoError(RuntimeError):
    """The session cannot go on (one-line reason)."""


class Timeline:
    """Timestamped lines of what happened, printed as they come."""

    def __init__(self, out=sys.stdout):
        self.t0 = time.monotonic()
        self.rows = []
        self.out = out

    def log(self, subject, text):
        row = {'t': round(time.monotonic() - self.t0, 2), 'subject': subject, 'event': text}
        self.rows.append(row)
        self.out.write(f'  t={row["t"]:7.2f}s  {subject:<17} {text}\n')
        self.out.flush()
        return row


def _run(argv, what):
    proc = subprocess.run(argv, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ['no output']
        raise DemoError(f'{what} failed: {tail[0]}')
    return proc.stdout


def _exe(package, name):
    from amph_control.bringup import executable_path
    return executable_path(package, name)


def _vision_code_key():
    """Fingerprint of the vision networks' code and shipped backbone.

    A cached model of older code may not load, and one trained from another backbone is not
    the model the current recipe makes.
    """
    import hashlib
    import amph_perception.vision as vision
    from amph_perception.vision.pretrain import default_backbone_path
    digest = hashlib.sha256()
    folder = os.path.dirname(vision.__file__)
    paths = [os.path.join(folder, name)
             for name in ('models.py', 'trainer.py', 'preprocess.py', 'pretrain.py')]
    for path in paths + [default_backbone_path()]:
        if os.path.exists(path):
            with open(path, 'rb') as stream:
                digest.update(stream.read())
    return digest.hexdigest()[:10]


def prepare(cache, per_object, seed, timeline):
    """Render the images and train the first (six-object) model, reusing the cache."""
    render_dir = os.path.join(cache, f'render-{per_object}-{seed}')
    if not os.path.exists(os.path.join(render_dir, '.complete')):
        timeline.log('prepare', f'rendering {per_object} palm-camera images per object')
        shutil.rmtree(render_dir, ignore_errors=True)
        _run([_exe('amph_sim', 'render_dataset'), '--out', render_dir, '--per-object',
              str(per_object), '--seed', str(seed)], 'render_dataset')
        open(os.path.join(render_dir, '.complete'), 'w').close()
    six_dir = os.path.join(cache, f'six-{per_object}-{seed}')
    if not os.path.isdir(six_dir):
        tmp = six_dir + '.partial'
        shutil.rmtree(tmp, ignore_errors=True)
        for grasp in os.listdir(render_dir):
            src = os.path.join(render_dir, grasp)
            if not os.path.isdir(src):
                continue
            os.makedirs(os.path.join(tmp, grasp), exist_ok=True)
            for name in os.listdir(src):
                if not name.startswith(NEW_OBJECT):
                    shutil.copy2(os.path.join(src, name), os.path.join(tmp, grasp, name))
        os.replace(tmp, six_dir)
    model = os.path.join(cache, f'model-six-{per_object}-{seed}-{_vision_code_key()}'
                                '.safetensors')
    if not os.path.exists(model):
        timeline.log('prepare', 'training the first grasp model on six objects (no banana)')
        out = _run([_exe('amph_perception', 'train'), '--data', six_dir, '--out', model,
                    '--seed', str(seed), '--quiet', '--json', '--version', 'v0001-six'],
                   'train')
        try:
            acc = json.loads(out.strip().splitlines()[-1]).get('accuracy')
            timeline.log('prepare', f'first model trained (held-out accuracy {acc})')
        except (ValueError, IndexError, AttributeError):
            timeline.log('prepare', 'first model trained')
    return six_dir, model


class EmgPlayer(threading.Thread):
    """Publishes real Myo recordings on /emg/raw in real time: rest unless told otherwise."""

    def __init__(self, publish, data_dir, chunk=2, rate=200.0):   # a Myo BLE packet
        super().__init__(daemon=True)
        from amph_perception.emg.sources import ReplaySource
        self._make = lambda script, loop: ReplaySource(data_dir, script, repetition=0,
                                                       loop=loop)
        self.publish = publish
        self.chunk = chunk
        self.rate = rate
        self.rest = self._make('rest:10', True)
        self.segment = None
        self.lock = threading.Lock()
        self.running = True
        self.sent = 0
        self.onsets = []

    def play(self, gesture, seconds):
        """Replay `seconds` of `gesture`, then rest again; returns the onset sample index."""
        with self.lock:
            self.segment = self._make(f'{gesture}:{seconds}', False)
            self.onsets.append((self.sent, gesture, time.monotonic()))
            return self.sent

    def run(self):
        period = self.chunk / self.rate
        next_t = time.monotonic()
        while self.running:
            with self.lock:
                block = self.segment.read(self.chunk) if self.segment else np.zeros((0, 8))
                if len(block) < self.chunk:
                    self.segment = None
                    block = np.vstack([block, self.rest.read(self.chunk - len(block))])
                first = self.sent
                self.sent += len(block)
            self.publish(block, first)
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.monotonic()

    def stop(self):
        self.running = False


def synthesize(text, voice='en-us', speed=150):
    """Speak `text` with espeak-ng into 16 kHz mono int16 samples."""
    import soundfile
    with tempfile.TemporaryDirectory() as tmp:
        wav = os.path.join(tmp, 'say.wav')
        _run(['espeak-ng', '-v', voice, '-s', str(speed), '-w', wav, text], 'espeak-ng')
        audio, rate = soundfile.read(wav, dtype='int16')
    if audio.ndim > 1:
        audio = audio[:, 0]
    if rate != 16000:
        x = np.arange(0, len(audio) * 16000 // rate) * (rate / 16000)
        audio = np.interp(x, np.arange(len(audio)), audio).astype(np.int16)
    silence = np.zeros(8000, dtype=np.int16)
    return np.concatenate([silence, audio, silence])


class Driver:
    """The demo's own ROS node: EMG and audio out; status, predictions, models in."""

    def __init__(self, data_dir):
        import rclpy
        from amph_common.spinning import ExecutorThread
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import (DurabilityPolicy, qos_profile_sensor_data, QoSProfile,
                               ReliabilityPolicy)
        from amph_msgs.msg import (EmgSamples, GraspModel, GraspPrediction, HandStatus,
                                   Understanding)
        from amph_msgs.srv import PlaceObject, Retrain
        from sensor_msgs.msg import Image
        from std_msgs.msg import Int16MultiArray
        from std_srvs.srv import Trigger

        from rclpy.parameter import Parameter

        self.rclpy = rclpy
        rclpy.init()
        # on the simulator's /clock, as the sim-mode nodes are (config/system.yaml): the
        # frames' stamps, the EMG stamps and "now" are all physics time
        self.node = Node('demo_session', parameter_overrides=[
            Parameter('use_sim_time', Parameter.Type.BOOL, True)])
        self.EmgSamples = EmgSamples
        self.Int16MultiArray = Int16MultiArray
        self.Retrain = Retrain
        self.PlaceObject = PlaceObject
        self.Trigger = Trigger
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)
        status_qos = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                reliability=ReliabilityPolicy.RELIABLE)
        self.emg_pub = self.node.create_publisher(EmgSamples, '/emg/raw',
                                                  qos_profile_sensor_data)
        self.audio_pub = self.node.create_publisher(Int16MultiArray, '/speech/audio',
                                                    QoSProfile(depth=10))
        self.lock = threading.Lock()
        self.status = None
        self.statuses = []
        self.prediction = None
        self.image = None
        self.model_version = ''
        self.results = []
        self.node.create_subscription(HandStatus, '/hand/status', self._on_status, status_qos)
        self.node.create_subscription(GraspPrediction, '/grasp/prediction',
                                      self._on_prediction, QoSProfile(depth=10))
        self.node.create_subscription(Image, '/camera/image_raw', self._on_image,
                                      qos_profile_sensor_data)
        self.node.create_subscription(GraspModel, '/grasp/model', self._on_model, latched)
        self.node.create_subscription(Understanding, '/nlu/result', self._on_result,
                                      QoSProfile(depth=10))
        self.place_client = self.node.create_client(PlaceObject, '/sim/place_object')
        self.hold_client = self.node.create_client(Trigger, '/sim/check_hold')
        self.retrain_client = self.node.create_client(Retrain, '/trainer/retrain')
        self.executor = MultiThreadedExecutor(num_threads=2)
        self.executor.add_node(self.node)
        self.spinner = ExecutorThread(self.executor, name='demo-driver').start()
        self.emg = EmgPlayer(self._publish_emg, data_dir)
        self.emg.start()

    # -- subscriptions ------------------------------------------------------------------
    def _on_status(self, msg):
        with self.lock:
            self.status = msg
            self.statuses.append((time.monotonic(), msg.state, msg.active_grasp, msg.message))

    def _on_prediction(self, msg):
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self.lock:
            self.prediction = (time.monotonic(), msg, stamp)

    def ros_now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _on_image(self, msg):
        with self.lock:
            self.image = msg

    def _on_model(self, msg):
        with self.lock:
            self.model_version = msg.version

    def _on_result(self, msg):
        with self.lock:
            self.results.append(msg)

    def _publish_emg(self, block, first):
        msg = self.EmgSamples()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = 'demo_replay'
        msg.sequence = int(first)
        msg.sample_rate_hz = 200.0
        msg.channel_count = 8
        msg.data = [float(v) for v in np.asarray(block, dtype=np.float32).ravel()]
        self.emg_pub.publish(msg)

    # -- helpers ------------------------------------------------------------------------
    def wait_for(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                value = predicate()
            if value:
                return value
            time.sleep(0.02)
        raise DemoError(f'timed out after {timeout:.0f} s waiting for {what}')

    def call(self, client, request, timeout, what):
        if not client.wait_for_service(timeout_sec=timeout):
            raise DemoError(f'{what}: service {client.srv_name} is not available')
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        if not future.done():
            raise DemoError(f'{what}: no answer from {client.srv_name} in {timeout:.0f} s')
        return future.result()

    def place(self, name, seed):
        req = self.PlaceObject.Request(object_name=name, randomize=True, seed=seed)
        res = self.call(self.place_client, req, 20.0, f'placing {name}')
        if not res.success:
            raise DemoError(f'placing {name}: {res.message}')

    def check_hold(self):
        res = self.call(self.hold_client, self.Trigger.Request(), 20.0, 'checking the hold')
        return bool(res.success), res.message

    def say(self, text):
        audio = synthesize(text)
        msg = self.Int16MultiArray()
        msg.data = audio.tolist()
        self.audio_pub.publish(msg)
        return len(audio) / 16000.0

    def snapshot(self, path):
        with self.lock:
            img = self.image
        if img is None:
            return None
        import cv2
        arr = np.frombuffer(bytes(img.data), dtype=np.uint8)
        channels = max(1, img.step // max(1, img.width))
        arr = arr.reshape(img.height, img.width, channels)
        if img.encoding == 'rgb8':
            arr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
        cv2.imwrite(path, cv2.resize(arr, (img.width * 2, img.height * 2),
                                     interpolation=cv2.INTER_NEAREST))
        return path

    def close(self):
        self.emg.stop()
        self.spinner.stop()
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def fresh_prediction(drv, name, version=None):
    """Return the first prediction of a camera frame taken SETTLE_VIEW_S after now.

    Frames are told by their stamp (the simulator's render time), not by when the
    prediction arrived, so a frame still queued from before the placement never counts.
    """
    after = drv.ros_now() + SETTLE_VIEW_S
    drv.wait_for(lambda: drv.prediction and drv.prediction[2] >= after
                 and (version is None or drv.prediction[1].model_version == version),
                 10.0, f'a grasp prediction of {name}')
    with drv.lock:
        return drv.prediction[1]


def close_and_judge(drv, timeline, name, label):
    """EMG fist -> wait for the hold -> ask the simulator whether the object is held."""
    pred = fresh_prediction(drv, name)
    p = max(pred.posteriors) if len(pred.posteriors) else 0.0
    timeline.log(name, f'classifier ({pred.model_version}): {pred.grasp} p={p:.2f}')
    timeline.log(name, 'EMG: fist (replayed Myo recording)')
    status = play_gesture(drv, timeline, name, 'fist', ('grasping', 'holding'),
                          lambda t: lambda: drv.status if drv.status
                          and drv.status.state == 'holding' and drv.statuses[-1][0] > t
                          else None, f'the hand to hold {name}')
    timeline.log(name, f'hand: holding, {status.active_grasp} ("{status.message}")')
    return pred, status


def play_gesture(drv, timeline, name, gesture, reacted, done, what, tries=3):
    """Replay `gesture` until the hand reacts (a state in `reacted`), then wait for done(t).

    On a busy machine the EMG stream can lose packets and the gesture node miss a
    gesture; the wearer then makes it again (logged), as a wearer would.
    """
    def seen_since(t):
        for stamp, state, *_ in reversed(drv.statuses):
            if stamp <= t:
                return False
            if state in reacted:
                return True
        return False
    for attempt in range(tries):
        t = time.monotonic()
        drv.emg.play(gesture, 1.0)
        if attempt:
            timeline.log(name, f'EMG: {gesture} again (the hand did not react)')
        try:
            drv.wait_for(lambda: seen_since(t), 4.0, f'the hand to react to {gesture}')
        except DemoError:
            continue
        return drv.wait_for(done(t), 10.0, what)
    raise DemoError(f'{what}: the hand did not react to {tries} {gesture} gestures')


def open_hand(drv, timeline, name):
    play_gesture(drv, timeline, name, 'spread', ('opening', 'open'),
                 lambda t: lambda: drv.status and drv.status.state == 'open'
                 and drv.statuses[-1][0] > t, 'the hand to open')
    timeline.log(name, 'EMG: spread -> hand open')


def correction_targets(rows, preference):
    """Return the (object, wanted grasp, why) the wearer corrects, in the order tried.

    First the object whose executed grasp was not the paper's (the new object first), then
    the wearer's own preference (object, grasp), unless that is the same target.
    """
    wrong = [r['object'] for r in rows if r['executed'] != r['desired']]
    targets = []
    if wrong:
        name = NEW_OBJECT if NEW_OBJECT in wrong else wrong[0]
        targets.append((name, PAPER_GRASPS[name],
                        f'its grasp was wrong; the wearer wants {PAPER_GRASPS[name]}'))
    pref_name, pref_grasp = preference
    if (pref_name, pref_grasp) not in [t[:2] for t in targets]:
        why = (f'the wearer prefers {pref_grasp} for it' if targets else
               f'every grasp was right; the wearer prefers {pref_grasp} for it')
        targets.append((pref_name, pref_grasp, why))
    return targets


def correct_on_new_poses(drv, timeline, name, want, seed, corrections):
    """Meet `name` on new poses; speak a correction wherever the grasp is not `want`.

    Returns the first prediction, the spoken corrections and the last NLU result.
    """
    first, spoken, result = None, [], None
    for k in range(corrections):
        # The wearer meets the object again (another pose) and corrects the grasp if needed.
        drv.place(name, seed + 200 + k)
        timeline.log(name, f'placed again ({k + 1} of {corrections}; wearer wants {want})')
        pred, status = close_and_judge(drv, timeline, name, want)
        first = first or pred
        if status.active_grasp == want:
            timeline.log(name, f'{want} is the wanted grasp: nothing to correct')
            open_hand(drv, timeline, name)
            continue
        n_results = len(drv.results)
        sentence = CORRECTION.format(grasp=want)
        secs = drv.say('hand ' + sentence)
        timeline.log('speech', f'spoken (espeak-ng, {secs:.1f} s): "hand, {sentence}"')
        result = drv.wait_for(lambda: len(drv.results) > n_results and drv.results[-1],
                              30.0, 'the NLU result of the spoken correction')
        timeline.log('nlu', f'heard "{result.text}" -> action={result.action or "-"} '
                     f'grasp={result.grasp or "-"} failure={result.failure or "-"}')
        if result.action != 'grasp' or result.grasp != want:
            raise DemoError(f'the correction was not understood as a {want} grasp: '
                            f'{result.failure_reason or result.action}')
        drv.wait_for(lambda: drv.status and drv.status.active_grasp == want, 10.0,
                     f'the {want} grasp to execute')
        timeline.log(name, f'hand: {status.active_grasp} -> {want} grasp executed (override); '
                     'the pre-grasp image labelled')
        spoken.append({'pose_seed': seed + 200 + k, 'executed': status.active_grasp,
                       'heard': result.text})
        open_hand(drv, timeline, name)
    return first, spoken, result


def session(drv, timeline, out_dir, seed, corrections=5, objects=OBJECTS,
            preference=('011_banana', 'pinch')):
    """Run the scripted session; return the summary rows and the adaptation outcome."""
    from amph_sim.trial import SETTLE_S    # judged as long after 'holding' as in a trial
    rows = []
    drv.wait_for(lambda: drv.model_version, 60.0, 'the first grasp model on /grasp/model')
    timeline.log('trainer', f'model {drv.model_version} published; classifier loads it')
    drv.wait_for(lambda: drv.status is not None, 30.0, 'the hand controller')
    for k, name in enumerate(objects):
        drv.place(name, seed + k)
        timeline.log(name, 'placed in front of the palm')
        pred, status = close_and_judge(drv, timeline, name, PAPER_GRASPS[name])
        time.sleep(SETTLE_S)
        held, why = drv.check_hold()
        timeline.log(name, f'{"HELD" if held else "DROPPED"} ({why})')
        snap = drv.snapshot(os.path.join(out_dir, f'{k}_{name}.png'))
        rows.append({'object': name, 'desired': PAPER_GRASPS[name], 'predicted': pred.grasp,
                     'executed': status.active_grasp, 'held': held,
                     'model': pred.model_version, 'snapshot': snap})
        open_hand(drv, timeline, name)

    # Correct by voice the first object whose grasp was not the wearer's (the new object,
    # the banana, first); when every grasp was right, or the hand already did the wanted
    # grasp on every new pose (a low-confidence prediction falls back on the last grasp,
    # which can be the wanted one), the wearer teaches a preference.
    passed_over, spoken = [], []
    for name, want, why in correction_targets(rows, preference):
        timeline.log(name, f'corrections on {corrections} new poses ({why})')
        before = drv.model_version
        first, spoken, result = correct_on_new_poses(drv, timeline, name, want,
                                                     seed, corrections)
        if spoken:
            break
        passed_over.append({'object': name, 'wanted': want, 'reason': why})
        timeline.log(name, f'the hand did {want} on every new pose: nothing was corrected')
    adaptation = {'object': name, 'wanted': want, 'reason': why,
                  'before': {'model': first.model_version, 'grasp': first.grasp},
                  'corrections': spoken, 'correction': result.text if result else '',
                  'retrained': False, 'uses_new_model': False,
                  'passed_over': passed_over[:-1] if not spoken else passed_over}
    if not spoken:
        timeline.log(name, 'no correction was needed: the model is not retrained')
        adaptation['after'] = dict(adaptation['before'])
        return rows, adaptation
    time.sleep(0.5)  # let the examples reach the trainer's store
    res = drv.call(drv.retrain_client, drv.Retrain.Request(mode=1, newest=0), 120.0,
                   'retraining')
    timeline.log('trainer', f'adapt: {res.message} ({res.duration_s:.2f} s)')
    if not res.success:
        raise DemoError(f'retraining failed: {res.message}')
    drv.wait_for(lambda: drv.model_version != before and drv.model_version, 20.0,
                 'the new model')
    new = drv.model_version
    timeline.log('classifier', f'hot-swapped to {new}')
    # Poses none of the corrections labelled: what does the new model pick now?
    unseen = []
    for k in range(1, UNSEEN_POSES):
        drv.place(name, seed + 300 + k)
        pred = fresh_prediction(drv, name, new)
        unseen.append(pred.grasp)
        timeline.log(name, f'unseen pose {k}: classifier ({pred.model_version}): '
                     f'{pred.grasp} p={max(pred.posteriors):.2f}')
    drv.place(name, seed + 300)
    timeline.log(name, f'placed in an unseen pose {UNSEEN_POSES}: closing on it')
    fresh_prediction(drv, name, new)
    pred2, status2 = close_and_judge(drv, timeline, name, want)
    unseen.append(pred2.grasp)
    time.sleep(SETTLE_S)
    held2, why2 = drv.check_hold()
    timeline.log(name, f'{"HELD" if held2 else "DROPPED"} ({why2})')
    snap = drv.snapshot(os.path.join(out_dir, f'{len(objects)}_{name}_adapted.png'))
    rows.append({'object': name + ' (adapted)', 'desired': want, 'predicted': pred2.grasp,
                 'executed': status2.active_grasp, 'held': held2,
                 'model': pred2.model_version, 'snapshot': snap})
    open_hand(drv, timeline, name)
    adaptation.update({
        'after': {'model': pred2.model_version, 'grasp': pred2.grasp},
        'unseen_predictions': unseen, 'unseen_wanted': sum(g == want for g in unseen),
        'learned': pred2.grasp == want, 'retrained': True,
        'uses_new_model': pred2.model_version != before, 'retrain_s': res.duration_s})
    return rows, adaptation


def verdict_line(a):
    """Return the one-line, honest outcome of the corrections."""
    head = (f'adaptation: {a["object"]}, wearer wants {a["wanted"]} ({a["reason"]}); '
            f'{len(a["corrections"])} spoken correction(s)')
    if not a['retrained']:
        return head + '; no retraining needed'
    outcome = ('now picks the wanted grasp' if a['learned'] else
               f'still does not pick {a["wanted"]}')
    return (head + f'; {a["before"]["grasp"]} ({a["before"]["model"]}) -> '
            f'{a["after"]["grasp"]} ({a["after"]["model"]}): the adapted model {outcome} '
            f'on an unseen pose ({a["unseen_wanted"]} of {len(a["unseen_predictions"])} '
            f'unseen poses predicted {a["wanted"]})')


def summary_table(rows):
    head = f'{"object":<24} {"desired":<12} {"predicted":<12} {"executed":<12} held'
    lines = [head, '-' * len(head)]
    for r in rows:
        lines.append(f'{r["object"]:<24} {r["desired"]:<12} {r["predicted"]:<12} '
                     f'{r["executed"]:<12} {"yes" if r["held"] else "no"}')
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='demo', description=__doc__.split('\n')[0])
    parser.add_argument('--out', default=os.path.join('out', 'demo'), help='output folder')
    parser.add_argument('--cache', default='', help='cache of images and the first model '
                        '(default: OUT/cache)')
    parser.add_argument('--per-object', type=int, default=120, help='rendered images per '
                        'object for the first model')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--corrections', type=int, default=10, help='new poses on which the '
                        'wearer meets the corrected object before the model adapts (a '
                        'correction is spoken on each where the grasp is not the wanted one; '
                        'with the six-object model calling the banana tripod at p 0.91, 5 '
                        'left it tripod at p 0.51-0.60 and 10 made it pinch at p 0.68-0.74)')
    parser.add_argument('--emg-data', default='', help='Myo recordings (default '
                        '$AMPH_DATA/libemg/myo_dataset)')
    parser.add_argument('--objects', default=','.join(OBJECTS),
                        help='objects to place in turn, comma-separated (default: all seven)')
    parser.add_argument('--prefer', default=PREFERENCE, help='OBJECT:GRASP the wearer '
                        'teaches when the first model grasps every object as the paper does')
    parser.add_argument('--json', action='store_true', help='print the report as JSON')
    args = parser.parse_args(argv)
    from amph_common import GRASPS
    preference = tuple(args.prefer.strip().split(':', 1)) if ':' in args.prefer else ()
    if len(preference) != 2 or preference[0] not in PAPER_GRASPS \
            or preference[1] not in GRASPS or preference[1] == PAPER_GRASPS[preference[0]]:
        parser.error(f'--prefer: expected OBJECT:GRASP with a grasp other than the paper\'s, '
                     f'got {args.prefer!r}')
    if args.corrections < 1 or args.per_object < 5:
        parser.error('--corrections must be >= 1 and --per-object >= 5')
    objects = tuple(o.strip() for o in args.objects.split(',') if o.strip())
    unknown = [o for o in objects if o not in PAPER_GRASPS]
    if unknown or not objects:
        parser.error(f'--objects: unknown {", ".join(unknown) or "(none given)"}; choose from '
                     f'{", ".join(OBJECTS)}')
    from amph_control.bringup import command_line, Supervisor
    from amph_control.system_plan import plan, PlanError
    from amph_perception.emg.dataset import default_data_dir

    out_dir = os.path.abspath(args.out)
    run_dir = os.path.join(out_dir, 'run')
    cache = os.path.abspath(args.cache or os.path.join(out_dir, 'cache'))
    shutil.rmtree(run_dir, ignore_errors=True)
    os.makedirs(run_dir)
    os.makedirs(cache, exist_ok=True)
    timeline = Timeline()
    t0 = time.monotonic()
    sup = drv = None
    report = {'ok': False}
    log = open(os.path.join(out_dir, 'nodes.log'), 'w')
    import amph_sim.trial  # noqa: F401  (pybullet prints its banner here, not mid-timeline)
    try:
        print('AMPH demo: scripted session in simulation (headless)')
        six_dir, model = prepare(cache, args.per_object, args.seed, timeline)
        overrides = {
            'trainer_node': {'dataset_dir': os.path.join(run_dir, 'trainer', 'dataset'),
                             'models_dir': os.path.join(run_dir, 'trainer', 'models'),
                             'initial_model': model},
            'dataset_recorder': {'dataset_dir': os.path.join(run_dir, 'dataset')},
        }
        shutil.copytree(six_dir, overrides['trainer_node']['dataset_dir'])
        entries = plan('sim', only=set(NODES), overrides=overrides)
        sup = Supervisor(entries, out=log, argv_for=command_line)
        sup.start_all()
        timeline.log('bringup', f'{len(entries)} nodes started: '
                     + ', '.join(e.name for e in entries))
        drv = Driver(args.emg_data or default_data_dir())
        rows, adaptation = session(drv, timeline, out_dir, args.seed, args.corrections,
                                   objects, preference)
        report = {'ok': True, 'rows': rows, 'adaptation': adaptation,
                  'timeline': timeline.rows, 'seconds': round(time.monotonic() - t0, 1)}
    except (DemoError, PlanError, OSError) as exc:
        timeline.log('demo', f'FAILED: {exc}')
        report = {'ok': False, 'error': str(exc), 'timeline': timeline.rows,
                  'seconds': round(time.monotonic() - t0, 1)}
    finally:
        if drv is not None:
            drv.close()
        if sup is not None:
            sup.stop_all(timeout=5.0)
        log.close()
    with open(os.path.join(out_dir, 'report.json'), 'w') as stream:
        json.dump(report, stream, indent=2)
    if report['ok']:
        table = summary_table(report['rows'])
        verdict = verdict_line(report['adaptation'])
        with open(os.path.join(out_dir, 'report.md'), 'w') as stream:
            stream.write(f'# AMPH demo report\n\n```\n{table}\n```\n\n{verdict}\n\n'
                         f'Session time: {report["seconds"]} s\n')
        print('\n' + table + '\n' + verdict)
    print(f'\nreport: {os.path.join(out_dir, "report.json")} ({report["seconds"]} s); '
          f'node output: {os.path.join(out_dir, "nodes.log")}')
    if args.json:
        print(json.dumps(report))
    if not report['ok']:
        print(f'demo: {report["error"]}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
