"""Crash-safe file writes, one implementation for the dataset store and the model files.

Both write a temporary file in the target's folder, fsync it, move it into place and fsync
the folder, so after a crash the target is either complete or absent:

- write_new (examples of the dataset): links the temporary file into place, which fails if
  the target exists, so nothing is ever overwritten;
- write_atomic (model files, versions): replaces the target in one rename.
"""

import os
import tempfile
import threading

#: Prefix of the hidden temporary files (a store cleans up leftovers of a crash on open).
TMP_PREFIX = '.tmp-'


def write_new(path, data):
    """Create `path` with the bytes `data` atomically; never replaces an existing file.

    Raises FileExistsError when `path` exists (the temporary file is removed either way).
    """
    folder = os.path.dirname(path)
    tmp = os.path.join(folder, f'{TMP_PREFIX}{os.getpid()}-{threading.get_ident()}-'
                               f'{os.path.basename(path)}')
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    try:
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.link(tmp, path)  # fails if path exists: no overwrite
    finally:
        unlink_quiet(tmp)
    fsync_dir(folder)


def write_atomic(path, data):
    """Write bytes to `path` atomically (temporary file in the same folder, fsync, rename)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX, dir=folder)
    try:
        os.fchmod(fd, 0o644 & ~_umask())   # mkstemp's 0600 made models owner-only
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        unlink_quiet(tmp)
        raise
    fsync_dir(folder)


def _umask():
    """Return the process's umask without changing it (Linux: /proc; else set and restore)."""
    try:
        with open('/proc/self/status') as f:
            for line in f:
                if line.startswith('Umask:'):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def unlink_quiet(path):
    """Remove `path` if it is there; ignore a file already gone."""
    try:
        os.unlink(path)
    except OSError:
        pass


def fsync_dir(folder):
    """Flush a folder's entries to disk (best effort: some file systems refuse it)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
