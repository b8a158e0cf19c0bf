"""Grasp models as safetensors bytes: weights plus metadata, loaded without pickle.

A model file is a safetensors file whose metadata names the architecture, the class names,
the version, the calibration temperature (the posteriors are softmax(logits / T); files
written before calibration existed have none and load with T = 1, uncalibrated) and the
preprocessing the network was trained with (files written before auto-exposure name none and
load with the legacy preprocessing, which the classifier then applies to them); loading
parses a JSON header and raw tensors, so it cannot run code. Pickle (torch.save) checkpoints
are refused.
"""

from dataclasses import dataclass, field
import json
import math
import os

from amph_common import GRASPS
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from amph_perception.vision.files import write_atomic  # noqa: F401 (also its public name here)
from amph_perception.vision.models import ARCHITECTURES, build_model, cnn_tap_first
from amph_perception.vision.preprocess import (CENTRE_PREPROCESSING, channels_of,
                                               check_preprocessing, EXPOSURE_PREPROCESSING,
                                               LEGACY_PREPROCESSING, PREPROCESSING)

FORMAT = 'amph-grasp-model-1'
#: Largest header accepted (bytes); a real header is a few kB.
MAX_HEADER = 16 * 1024 * 1024


@dataclass
class ModelInfo:
    """Metadata travelling with a model."""

    architecture: str
    version: str = ''
    class_names: tuple = GRASPS
    metrics: dict = field(default_factory=dict)
    #: Calibration temperature applied to the logits at inference (1.0 = none).
    temperature: float = 1.0
    #: False for files written before calibration existed (they carry no temperature).
    calibrated: bool = True
    #: The preprocessing the network was trained with (preprocess.PREPROCESSINGS).
    preprocessing: str = PREPROCESSING

    @property
    def warning(self):
        """Return a one-line warning about an older model file, or ''."""
        notes = []
        if not self.calibrated:
            notes.append('uncalibrated (the file predates calibration)')
        notes.append(preprocessing_note(self.preprocessing))
        return '; '.join(n for n in notes if n)


#: What an older preprocessing lacks, for the note.
_LACKS = {LEGACY_PREPROCESSING: 'no auto-exposure', EXPOSURE_PREPROCESSING: 'no centre view'}


def preprocessing_note(preprocessing):
    """Return a one-line note about a network trained with another preprocessing, or ''."""
    if preprocessing == PREPROCESSING:
        return ''
    lacks = _LACKS.get(preprocessing)
    kind = f'older preprocessing {preprocessing!r} ({lacks})' if lacks else (
        f'preprocessing {preprocessing!r}')
    return f'trained with the {kind}, which is applied to it; retrain to use {PREPROCESSING!r}'


def input_channels(model):
    """Return the input channel count a network needs, or None if it reads any (the MLP)."""
    n = getattr(model, 'in_channels', None)
    return None if n is None else int(n)


def preprocessing_of(model):
    """Return the preprocessing a network was trained with.

    Unset (a network not loaded from a file): the current one, or the auto-exposed one of
    the network's input channel count when the current one does not fit it.
    """
    method = getattr(model, 'preprocessing', None)
    if method is not None:
        return method
    need = input_channels(model)
    if need in (None, channels_of(PREPROCESSING)):
        return PREPROCESSING
    return (CENTRE_PREPROCESSING if need == channels_of(CENTRE_PREPROCESSING)
            else EXPOSURE_PREPROCESSING)


def model_to_bytes(model, info):
    """Serialise `model` (a torch module) and its ModelInfo to safetensors bytes.

    The temperature stored is the model's own (`model.temperature`, set by calibration),
    else the ModelInfo's.
    """
    temperature = getattr(model, 'temperature', info.temperature)
    preprocessing = check_preprocessing(getattr(model, 'preprocessing', info.preprocessing))
    if input_channels(model) not in (None, channels_of(preprocessing)):
        raise ValueError(f'a network of {input_channels(model)} input channels cannot be '
                         f'stored as trained with {preprocessing!r} '
                         f'({channels_of(preprocessing)} channels)')
    tensors = {k: v.detach().cpu().contiguous().clone() for k, v in model.state_dict().items()}
    meta = {'format': FORMAT, 'architecture': info.architecture, 'version': info.version,
            'class_names': json.dumps(list(info.class_names)),
            'metrics': json.dumps(info.metrics, default=_json_default),
            'temperature': repr(_check_temperature(temperature)),
            'preprocessing': preprocessing}
    return st_save(tensors, metadata=meta)


def _json_default(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


def _check_temperature(value):
    try:
        t = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'model temperature {value!r} is not a number') from None
    if not (math.isfinite(t) and 1e-3 <= t <= 1e3):
        raise ValueError(f'model temperature {value!r} is outside 0.001..1000')
    return t


def read_header(data):
    """Return the JSON header of safetensors bytes; ValueError for anything else."""
    data = bytes(data)
    size = int.from_bytes(data[:8], 'little')
    if size <= 0 or size > MAX_HEADER or 8 + size > len(data) or data[8:9] != b'{':
        # (Tested only now: a safetensors header of 128 bytes modulo 256 begins with the
        # pickle protocol byte 0x80, and one of 19280 modulo 65536 with "PK".)
        if data[:1] == b'\x80' or data[:2] == b'PK':
            raise ValueError('refusing a pickle/zip checkpoint (torch.save format): '
                             'models must be safetensors')
        if len(data) < 10:
            raise ValueError('not a safetensors model: too short')
        raise ValueError('not a safetensors model: bad header')
    try:
        return json.loads(data[8:8 + size].decode('utf-8'))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f'not a safetensors model: header is not JSON ({exc})') from None


def model_from_bytes(data):
    """Return (model in eval mode, ModelInfo) from safetensors bytes; ValueError if invalid."""
    data = bytes(data)
    meta = read_header(data).get('__metadata__') or {}
    if meta.get('format') != FORMAT:
        raise ValueError(f'not an AMPH grasp model (format {meta.get("format")!r})')
    arch = meta.get('architecture', '')
    if arch not in ARCHITECTURES:
        raise ValueError(f'unknown architecture {arch!r} in model')
    try:
        class_names = tuple(json.loads(meta.get('class_names', '[]')))
        metrics = json.loads(meta.get('metrics', '{}'))
    except json.JSONDecodeError:
        raise ValueError('model metadata is not valid JSON') from None
    temperature = _check_temperature(meta.get('temperature', 1.0))
    preprocessing = meta.get('preprocessing', LEGACY_PREPROCESSING)
    try:
        check_preprocessing(preprocessing)
    except ValueError as exc:
        raise ValueError(f'model needs an {exc}: written by a newer version?') from None
    if class_names != tuple(GRASPS):
        raise ValueError(f'model classes {list(class_names)} are not the six grasps in order')
    try:
        tensors = st_load(data)
    except Exception as exc:  # safetensors raises its own error types
        raise ValueError(f'corrupt safetensors data: {exc}') from None
    channels = channels_of(preprocessing) if arch == 'cnn' else 3
    tap_first = None
    if arch == 'cnn' and 'head.weight' in tensors and tensors['head.weight'].ndim == 2:
        # Files from before the block-1 tap have a smaller output layer: build that layout.
        tap_first = cnn_tap_first(int(tensors['head.weight'].shape[1]), channels)
    model = build_model(arch, channels, tap_first=tap_first)
    try:
        model.load_state_dict(tensors, strict=True)
    except RuntimeError as exc:
        lines = str(exc).strip().splitlines()
        detail = lines[1].strip() if len(lines) > 1 else lines[0]
        raise ValueError(f'weights do not fit {arch}: {detail}') from None
    model.eval()
    model.temperature = temperature
    model.preprocessing = preprocessing
    return model, ModelInfo(arch, meta.get('version', ''), class_names, metrics, temperature,
                            'temperature' in meta, preprocessing)


def save_model_file(path, model, info):
    """Write a model file (safetensors) atomically."""
    write_atomic(path, model_to_bytes(model, info))


def load_model_file(path):
    """Read a model file; ValueError with a one-line reason when missing or invalid."""
    if not os.path.isfile(os.fspath(path)):
        raise ValueError(f'cannot read model {path}: no such file')
    with open(path, 'rb') as f:
        data = f.read()
    try:
        return model_from_bytes(data)
    except ValueError as exc:
        raise ValueError(f'{path}: {exc}') from None
