"""Trainer node: stores /grasp/example in its own dataset, serves /trainer/retrain.

The node never reads another node's files: examples arrive over /grasp/example and are kept
in its own dataset_dir (which may be seeded with `render_dataset --out DIR`); trained models
leave over /grasp/model (transient local, so a classifier started later gets the newest) and
are kept as numbered versions in models_dir. Training runs in a worker thread; examples keep
being stored meanwhile (multi-threaded executor), a second request while one trains is
refused, and a failed training keeps the current model and says why. After each fast
adaptation (ADAPT) the node consolidates in the background (parameter
consolidate_after_adapt): it trains the base model further, every layer, on every stored
example and publishes that as the next version; a FULL or ADAPT request meanwhile cancels
it and runs at once, and CONSOLIDATE asks for one directly.
"""

import json
import os
import threading

from amph_common.node_main import run_node
from amph_msgs.msg import GraspExample, GraspModel
from amph_msgs.srv import Retrain
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from amph_perception.vision.dataset import DatasetStore
from amph_perception.vision.model_io import load_model_file, model_to_bytes
from amph_perception.vision.models import ARCHITECTURES
from amph_perception.vision.preprocess import PREPROCESSING, PREPROCESSINGS
from amph_perception.vision.pretrain import INITS
from amph_perception.vision.retrain import (CANCEL_WAIT_S, Cancelled, CONSOLIDATE_EPOCHS,
                                            CONSOLIDATE_LR_SCALE, KEEP_INPUTS, RetrainEngine,
                                            RetrainError)
from amph_perception.vision.ros_convert import example_qos, ExampleIntake, log_intake
from amph_perception.vision.trainer import check_finetune
from amph_perception.vision.versions import ModelVersions

MODEL_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       reliability=ReliabilityPolicy.RELIABLE)
DEFAULT_ROOT = os.path.join('~', '.local', 'share', 'amph', 'trainer')


class TrainerNode(Node):
    """Keep a dataset, retrain on request, publish models."""

    def __init__(self, **kwargs):
        """Declare parameters, open the dataset and model folders, publish the newest model."""
        super().__init__('trainer_node', **kwargs)

        def param(name, default, text):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text)).value
        data_dir = param('dataset_dir', os.path.join(DEFAULT_ROOT, 'dataset'),
                         "the trainer's own dataset folder (examples from /grasp/example)")
        models_dir = param('models_dir', os.path.join(DEFAULT_ROOT, 'models'),
                           'folder of model versions (vNNNN-full/adapt/consolidate'
                           '.safetensors)')
        arch = param('architecture', 'cnn', 'network for FULL retraining: cnn or paper_mlp')
        epochs = param('epochs', 0, 'training epochs of a FULL retrain (0 = recipe default)')
        holdout = param('holdout', 0.25, 'fraction of examples held out to measure accuracy')
        newest = param('adapt_newest', 20, 'examples an ADAPT request uses when it says 0')
        initial = param('initial_model', '', 'model file to start from when models_dir '
                        'is empty')
        train_on_start = param('train_on_start', False, 'run a FULL retrain at start when '
                               'there is no model yet')
        preprocessing = param('preprocessing', PREPROCESSING, 'preprocessing of a FULL '
                              f'retrain ({", ".join(PREPROCESSINGS)}); fast adaptation keeps '
                              "the current model's own")
        init = param('init', 'shapes', "where a FULL retrain's CNN features start: shapes "
                     '(the shipped backbone pretrained on procedural shapes) or scratch')
        threads = param('threads', 1, 'torch threads used for training')
        depth = param('history_depth', 100, "examples queued (and, transient local, taken "
                      "from the collector's history on start; those stored already skipped)")
        self.prepare = param('prepare', True, 'embed the stored examples in the background '
                             'at start and after each retrain, so that fast adaptation does '
                             'not wait for them (memory: about 3 kB per example, and the '
                             f'inputs of at most {KEEP_INPUTS} that the last adaptation '
                             'read, 115 kB each)')
        self.consolidate_after_adapt = param(
            'consolidate_after_adapt', True, 'after each ADAPT, consolidate in the background: '
            'train the base model (the last FULL or consolidation) further, every layer, on '
            'every stored example, and publish it (a FULL or ADAPT request cancels it)')
        consolidate_epochs = param('consolidate_epochs', CONSOLIDATE_EPOCHS,
                                   'epochs of a consolidation (>= 1)')
        consolidate_lr_scale = param('consolidate_lr_scale', CONSOLIDATE_LR_SCALE,
                                     "a consolidation's learning rate as a share of the "
                                     "recipe's (> 0)")
        import torch
        torch.set_num_threads(max(1, int(threads)))
        if arch not in ARCHITECTURES:
            self.get_logger().error(f'unknown architecture {arch!r} (known: '
                                    f'{", ".join(ARCHITECTURES)}); using cnn')
            arch = 'cnn'
        self.store = DatasetStore(os.path.expanduser(data_dir))
        self.versions = ModelVersions(os.path.expanduser(models_dir))
        if preprocessing not in PREPROCESSINGS:
            self.get_logger().error(f'unknown preprocessing {preprocessing!r} (known: '
                                    f'{", ".join(PREPROCESSINGS)}); using {PREPROCESSING}')
            preprocessing = PREPROCESSING
        if init not in INITS:
            self.get_logger().error(f'unknown init {init!r} (known: {", ".join(INITS)}); '
                                    'using shapes')
            init = 'shapes'
        try:
            check_finetune(consolidate_epochs, consolidate_lr_scale)
        except ValueError as exc:
            self.get_logger().error(f'{exc}; using {CONSOLIDATE_EPOCHS} epochs at '
                                    f'{CONSOLIDATE_LR_SCALE}')
            consolidate_epochs, consolidate_lr_scale = CONSOLIDATE_EPOCHS, CONSOLIDATE_LR_SCALE
        self.engine = RetrainEngine(self.store, self.versions, arch, epochs, holdout, newest,
                                    preprocessing=preprocessing, init=init,
                                    consolidate_epochs=consolidate_epochs,
                                    consolidate_lr_scale=consolidate_lr_scale)
        self._consolidation = None  # the background consolidation's thread
        self.intake = ExampleIntake(self.store)
        self.model_pub = self.create_publisher(GraspModel, '/grasp/model', MODEL_QOS)
        self.create_subscription(GraspExample, '/grasp/example', self._on_example,
                                 example_qos(depth),
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(Retrain, '/trainer/retrain', self._on_retrain,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self._start_model(os.path.expanduser(initial) if initial else '')
        if train_on_start and self.engine.current is None:
            threading.Thread(target=self._train, args=(Retrain.Request.FULL, 0),
                             daemon=True).start()
        else:
            self._prepare_in_background()

    def _prepare_in_background(self):
        if self.prepare:
            threading.Thread(target=self._prepare, daemon=True).start()

    def _prepare(self):
        try:
            n = self.engine.prepare()
        except (ValueError, RuntimeError, OSError, MemoryError) as exc:
            self.get_logger().warning(f'could not prepare the stored examples: {exc}')
            return
        if n:
            self.get_logger().info(f'{n} stored examples ready for fast adaptation')

    def _start_model(self, initial):
        latest = self.versions.latest()
        try:
            if latest is not None:
                info = self.engine.load_current(latest[1])
                self._publish(latest[0], info.architecture, latest[1], info.metrics)
            elif initial:
                model, info = load_model_file(initial)
                data = model_to_bytes(model, info)
                self.engine.load_current(data)
                self._publish(info.version or 'initial', info.architecture, data,
                              info.metrics)
        except ValueError as exc:
            self.get_logger().error(f'no starting model: {exc}')

    def _publish(self, version, arch, data, metrics):
        msg = GraspModel()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.version = version
        msg.architecture = arch
        msg.class_names = list(self.engine.current[1].class_names)
        msg.per_class_accuracy = [float(a) for a in metrics.get('per_class_accuracy', [])]
        msg.num_examples = int(metrics.get('n_train', metrics.get('n', 0)) or 0)
        msg.weights = data
        msg.metrics_json = json.dumps(metrics, default=str)
        self.model_pub.publish(msg)
        self.get_logger().info(f'published model {version} ({arch}, {len(data)} bytes)')

    @property
    def stored(self):
        """Examples stored since start."""
        return self.intake.stored

    def _on_example(self, msg):
        log_intake(self.get_logger(), *self.intake.take(msg))

    def _train(self, mode, newest):
        """Train (worker thread); return (Outcome or None, message)."""
        try:
            if mode == Retrain.Request.FULL:
                out = self.engine.full()
            elif mode == Retrain.Request.ADAPT:
                out = self.engine.adapt(newest)
            elif mode == Retrain.Request.CONSOLIDATE:
                out = self.engine.consolidate()
            else:
                return None, f'unknown mode {mode} (0 = FULL, 1 = ADAPT, 2 = CONSOLIDATE)'
        except Cancelled as exc:
            self.get_logger().info(str(exc))
            return None, str(exc)
        except RetrainError as exc:
            current = self.engine.current[1].version if self.engine.current else 'none'
            self.get_logger().error(f'retraining failed: {exc}; keeping model {current}')
            return None, f'{exc}; keeping model {current}'
        self._publish(out.version, out.architecture, out.data, out.metrics)
        self._prepare_in_background()
        if mode == Retrain.Request.ADAPT and self.consolidate_after_adapt:
            self._consolidation = threading.Thread(target=self._consolidate, daemon=True)
            self._consolidation.start()
        acc = out.metrics.get('accuracy')
        acc_text = f'{acc:.3f}' if isinstance(acc, float) else 'not measured'
        cal = out.metrics.get('calibration')
        cal_text = (f'; temperature {cal["temperature"]:.3f} from the {cal["source"]}, ECE '
                    f'{cal["ece_before"]:.3f} -> {cal["ece_after"]:.3f}' if cal else '')
        return out, (f'published {out.version} from {out.num_examples} examples in '
                     f'{out.duration_s:.1f} s (accuracy {acc_text}{cal_text})')

    def _consolidate(self):
        """Consolidate in the background (after an ADAPT); log what came of it."""
        out, message = self._train(Retrain.Request.CONSOLIDATE, 0)
        if out is not None:
            self.get_logger().info(f'consolidation: {message}')

    def destroy_node(self):
        """Stop a background consolidation (at its next image or epoch) before the node goes."""
        worker = self._consolidation
        if worker is not None and worker.is_alive():
            self.engine.cancel()
            worker.join(CANCEL_WAIT_S)
        return super().destroy_node()

    def _on_retrain(self, request, response):
        result = {}
        worker = threading.Thread(
            target=lambda: result.update(zip(('out', 'msg'),
                                             self._train(request.mode, request.newest))),
            daemon=True)
        worker.start()
        worker.join()
        out = result.get('out')
        response.success = out is not None
        response.message = result.get('msg', 'training thread died')
        if out is not None:
            response.version = out.version
            response.per_class_accuracy = [float(a) for a in out.per_class_accuracy]
            response.duration_s = float(out.duration_s)
        return response


def main(args=None):
    """Run the trainer node (multi-threaded: examples are stored while training runs)."""
    return run_node(TrainerNode, 'trainer_node', threads=3, args=args)
