"""Model versions kept on disk: DIR/v0001-full.safetensors, DIR/v0002-adapt.safetensors, ..."""

import os
import re

from amph_perception.vision.files import write_atomic

_NAME = re.compile(r'^v(\d{4,})-([a-z]+)\.safetensors$')


class ModelVersions:
    """A folder of numbered model files; numbers only grow."""

    def __init__(self, root):
        """Open (creating if needed) the folder."""
        self.root = os.path.abspath(os.fspath(root))
        os.makedirs(self.root, exist_ok=True)

    def _entries(self):
        out = []
        for name in os.listdir(self.root):
            m = _NAME.match(name)
            if m:
                out.append((int(m.group(1)), name[:-len('.safetensors')]))
        return sorted(out)

    def versions(self):
        """Return version labels, oldest first."""
        return [label for _, label in self._entries()]

    def next_version(self, kind):
        """Return the next version label of `kind` ('full', 'adapt', ...)."""
        entries = self._entries()
        number = entries[-1][0] + 1 if entries else 1
        return f'v{number:04d}-{kind}'

    def path(self, version):
        """Return the file of a version label."""
        return os.path.join(self.root, version + '.safetensors')

    def save(self, version, data):
        """Store model bytes under `version` (atomic; never overwrites)."""
        path = self.path(version)
        if os.path.exists(path):
            raise ValueError(f'model version {version} exists: not overwriting')
        write_atomic(path, data)
        return path

    def latest(self):
        """Return (version, bytes) of the newest version, or None."""
        entries = self._entries()
        if not entries:
            return None
        version = entries[-1][1]
        with open(self.path(version), 'rb') as f:
            return version, f.read()
