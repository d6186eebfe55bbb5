"""Atomic file writes: a crash or Ctrl-C never leaves a half-written dataset file or checkpoint.

Every writer goes to a temporary file in the same folder, flushes it to disk, renames it over the
target (``os.replace`` is atomic on POSIX and Windows when both paths are on one filesystem), then
flushes the folder so that the rename itself survives a power cut. Temporary files a killed
writer left behind (``.NAME.*.tmp``) are removed by the next write of the same file: one writer
per file. A write that fails (disk full, no permission) raises ``WriteError`` naming the file.
"""
from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import DataError, InputError, MissingError, WriteError


def _read_umask() -> int:
    """The process umask, read once at import: ``os.umask`` can only be read by setting it, and
    setting it later, while other threads create files (a notebook kernel), would be a race."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()
FILE_MODE = 0o666 & ~_UMASK
"""Permissions of every written file: what ``open()`` would give (mkstemp makes 0600)."""


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; creates parent folders. Returns the path.
    Raises WriteError (with the file and the cause) when the file cannot be written."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path} is a folder; give a file path (e.g. {path / 'out'}{path.suffix})")
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale(path)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.chmod(tmp, FILE_MODE)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
        _fsync_dir(path.parent)
    except OSError as e:
        raise WriteError(f"cannot write {path}: {e.strerror or e} (errno {e.errno}); free disk space, fix the "
                         "folder's permissions or choose another path") from e
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _remove_stale(path: Path) -> None:
    """Delete temporary files of ``path`` left by a writer that was killed (SIGKILL, power cut)."""
    for stale in path.parent.glob(f".{path.name}.*.tmp"):
        stale.unlink(missing_ok=True)


def _fsync_dir(folder: Path) -> None:
    """Flush a folder's entries (the rename) to disk; POSIX only (Windows cannot open folders)."""
    if not hasattr(os, "O_DIRECTORY"):
        return
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_json(path: str | os.PathLike, obj) -> Path:
    """JSON (indent 1, sorted keys for stable diffs) written atomically."""
    return atomic_write_bytes(path, json.dumps(obj, indent=1, sort_keys=True).encode())


def atomic_save_npz(path: str | os.PathLike, **arrays: np.ndarray) -> Path:
    """``np.savez_compressed`` written atomically."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def atomic_torch_save(path: str | os.PathLike, obj) -> Path:
    """``torch.save`` written atomically. Keep ``obj`` to tensors, numbers, strings, lists and dicts
    so that it loads with ``torch.load(..., weights_only=True)``."""
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return atomic_write_bytes(path, buf.getvalue())


def load_torch(path: str | os.PathLike, what: str, fix: str):
    """``torch.load(path, weights_only=True)`` of a kit file, with kit errors instead of torch's:
    MissingError when ``path`` does not exist, InputError for a folder, DataError for anything
    unreadable (empty, truncated, a pickle of other objects, not a torch file). ``what`` names the
    file ("checkpoint") and ``fix`` says what to do."""
    import torch

    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path} is a folder, not a {what} file; {fix}")
    if not path.exists():
        raise MissingError(f"no {what} at {path}; {fix}")
    try:
        return torch.load(path, weights_only=True, map_location="cpu")
    except Exception as e:  # EOFError, UnpicklingError, RuntimeError (not a zip), ...: never trust it
        cause = "the file is empty" if path.stat().st_size == 0 else f"{type(e).__name__}, not a torch file of plain tensors"
        raise DataError(f"{path} is not a readable {what} ({cause}); {fix}") from e
