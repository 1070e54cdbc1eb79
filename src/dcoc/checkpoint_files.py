"""Checkpoint files of long runs (value iteration, closed loops): the check of a checkpoint path before any work
and the atomic write (a temporary file beside it, renamed over it, so a run killed while writing leaves the last
good checkpoint)."""

from __future__ import annotations

import os

import numpy as np

__all__ = ["check_checkpoint_path", "savez_atomic"]


def check_checkpoint_path(path) -> None:
    """Refuse, before any work, a checkpoint path that cannot be written; remove the temporary files that killed
    runs left beside it (``PATH.tmp-PID.npz`` of processes no longer alive)."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"checkpoint must be a path (str or os.PathLike), got {type(path).__name__}")
    folder = os.path.dirname(os.path.abspath(os.fspath(path)))
    if not os.path.isdir(folder):
        raise ValueError(f"checkpoint {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise ValueError(f"checkpoint {path}: the folder {folder} is not writable")
    import glob

    for tmp in glob.glob(glob.escape(os.fspath(path)) + ".tmp-*.npz"):
        pid = tmp.rsplit(".tmp-", 1)[1][:-4]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            try:
                os.remove(tmp)
            except OSError:
                pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def savez_atomic(path, **arrays) -> None:
    """``np.savez(path, **arrays)`` through ``PATH.tmp-PID.npz`` (what :func:`check_checkpoint_path` cleans up)."""
    tmp = f"{os.fspath(path)}.tmp-{os.getpid()}.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)
