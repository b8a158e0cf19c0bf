"""Dataset of labelled examples: DIR/<grasp>/<id>.png plus an optional DIR/<grasp>/<id>.json.

Writes are atomic (temporary file, fsync, link into place, fsync of the folder): an example
is either complete or absent, a crash mid-write leaves at most a hidden temporary file (ignored
and cleaned up on the next open), and nothing is ever overwritten.
"""

from dataclasses import dataclass
import itertools
import json
import os
import threading
import time

from amph_common import GRASPS

from amph_perception.vision.files import TMP_PREFIX, unlink_quiet, write_new
from amph_perception.vision.preprocess import check_rgb, encode_png, load_image


@dataclass
class Example:
    """One stored example: paths, label, sidecar metadata."""

    id: str
    grasp: str
    png: str
    meta: dict

    @property
    def object_name(self):
        """Object name from the sidecar, or ''."""
        return str(self.meta.get('object') or '')

    @property
    def order_key(self):
        """Sort key: time stored (sidecar) then id."""
        return (float(self.meta.get('stored_ns', 0) or 0), self.id)

    def image(self):
        """Load the RGB image."""
        return load_image(self.png)


def check_grasp(grasp):
    """Return the canonical grasp name or raise ValueError listing the six."""
    key = str(grasp).strip().lower()
    if key not in GRASPS:
        raise ValueError(f'refusing label {grasp!r}: not one of {", ".join(GRASPS)}')
    return key


class DatasetStore:
    """A dataset folder that examples can be added to and read from."""

    _counter = itertools.count()

    def __init__(self, root, clean_temporaries=True):
        """Open (creating if needed) the dataset at `root`."""
        self.root = os.path.abspath(os.fspath(root))
        os.makedirs(self.root, exist_ok=True)
        self._lock = threading.Lock()
        if clean_temporaries:
            self._clean()

    def _clean(self):
        for grasp in GRASPS:
            folder = os.path.join(self.root, grasp)
            if os.path.isdir(folder):
                for name in os.listdir(folder):
                    if name.startswith(TMP_PREFIX):
                        try:
                            os.unlink(os.path.join(folder, name))
                        except OSError:
                            pass

    def new_id(self):
        """Return a fresh, time-ordered id."""
        return f'{time.time_ns():020d}-{os.getpid()}-{next(self._counter):05d}'

    def add(self, image, grasp, meta=None, example_id=None):
        """Store one example; return its Example. ValueError for bad labels/images/ids."""
        grasp = check_grasp(grasp)
        png = encode_png(check_rgb(image))
        example_id = str(example_id) if example_id else self.new_id()
        if (not example_id or '/' in example_id or example_id.startswith('.')
                or os.sep in example_id):
            raise ValueError(f'invalid example id {example_id!r}')
        meta = dict(meta or {})
        meta.setdefault('stored_ns', time.time_ns())
        meta['grasp'] = grasp
        meta['id'] = example_id
        folder = os.path.join(self.root, grasp)
        with self._lock:
            os.makedirs(folder, exist_ok=True)
            png_path = os.path.join(folder, example_id + '.png')
            json_path = os.path.join(folder, example_id + '.json')
            if os.path.exists(png_path) or os.path.exists(json_path):
                raise ValueError(f'example {grasp}/{example_id} exists: not overwriting')
            # Sidecar first: a PNG without its sidecar never appears; an orphan sidecar is
            # ignored by readers (examples are the PNGs).
            write_new(json_path, json.dumps(meta, sort_keys=True, default=str).encode())
            try:
                write_new(png_path, png)
            except BaseException:
                # Interrupted (e.g. SIGINT) after the PNG was linked in place, the example is
                # complete: keep its sidecar, or a restart would store it again without one.
                if not os.path.exists(png_path):
                    unlink_quiet(json_path)
                raise
        return Example(example_id, grasp, png_path, meta)

    def examples(self):
        """Return every complete example, oldest first."""
        return list_examples(self.root)

    def stored_keys(self):
        """Return the set of `example_key`s of the complete examples on disk."""
        return {k for k in (example_key(e.meta) for e in self.examples()) if k is not None}

    def __len__(self):
        """Return the number of stored examples."""
        return len(self.examples())


def list_examples(root):
    """Return the complete examples of a dataset folder, oldest first (no write access)."""
    root = os.fspath(root)
    if not os.path.isdir(root):
        raise ValueError(f'dataset folder {root} does not exist')
    found = []
    for grasp in GRASPS:
        folder = os.path.join(root, grasp)
        if not os.path.isdir(folder):
            continue
        for name in sorted(os.listdir(folder)):
            if name.startswith('.') or not name.lower().endswith('.png'):
                continue
            ex_id = name[:-4]
            meta = {}
            side = os.path.join(folder, ex_id + '.json')
            if os.path.isfile(side):
                try:
                    with open(side, 'rb') as f:
                        meta = json.loads(f.read().decode('utf-8'))
                    if not isinstance(meta, dict):
                        meta = {}
                except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                    meta = {}
            found.append(Example(ex_id, grasp, os.path.join(folder, name), meta))
    found.sort(key=lambda e: e.order_key)
    return found


def example_key(meta):
    """Return what identifies one labelled example across re-deliveries, or None.

    The collector stamps each example when it assembles it; with the stamp of the image it
    labels, that names the example however often it is re-sent (transient-local history
    replayed to a restarted recorder).
    """
    try:
        key = (int(meta['example_stamp_ns']), int(meta['image_stamp_ns']))
    except (KeyError, TypeError, ValueError):
        return None
    return key if key != (0, 0) else None


def load_examples(examples):
    """Return (images, grasp indices, object names) of examples; unreadable ones are skipped.

    Returns a fourth element: the list of (example id, reason) skipped.
    """
    images, labels, objects, skipped = [], [], [], []
    for ex in examples:
        try:
            images.append(ex.image())
        except ValueError as exc:
            skipped.append((ex.id, str(exc)))
            continue
        labels.append(GRASPS.index(ex.grasp))
        objects.append(ex.object_name)
    return images, labels, objects, skipped
