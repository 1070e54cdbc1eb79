"""Checkpoint files of long runs (value iteration, closed loops, SUMO episodes): the checks of the checkpoint
arguments before any work, the atomic write (a temporary file beside it, renamed over it, so a run killed while
writing leaves the last good checkpoint), and the state files of the closed loops: a format, the signature of the
runs they belong to, the controller's declared state (``checkpoint_state()`` / ``restore_state(data)``) and
arrays."""

from __future__ import annotations

import json
import os

import numpy as np

__all__ = ["check_checkpoint_args", "check_checkpoint_path", "savez_atomic", "write_state_file",
           "read_state_file", "restore_controller"]


def check_checkpoint_args(checkpoint, resume: bool, every=None) -> None:
    """Refuse ``resume`` without a checkpoint, a path that cannot be written (:func:`check_checkpoint_path`) and,
    where given, a ``checkpoint_every`` that is not a number of seconds >= 0."""
    if resume and checkpoint is None:
        raise ValueError("resume=True needs a checkpoint path")
    if checkpoint is not None:
        check_checkpoint_path(checkpoint)
    if every is not None:
        from .validation import check_number

        check_number(every, "checkpoint_every", low=0.0)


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


def write_state_file(path, fmt: str, signature: dict, controller=None, meta: dict | None = None, **arrays) -> None:
    """Write a state file atomically: ``fmt``, ``signature``, ``meta`` and the controller's declared state as
    JSON, and ``arrays``."""
    head = {"format": fmt, "signature": signature, **(meta or {})}
    if controller is not None and hasattr(controller, "checkpoint_state"):
        head["controller"] = controller.checkpoint_state()
    savez_atomic(path, meta=json.dumps(head), **arrays)


def read_state_file(path, fmt: str, signature: dict, what: str) -> tuple[dict, dict]:
    """(meta, arrays) of a state file of format ``fmt`` written for ``signature``; anything else is a
    :class:`dcoc.io.SolutionFileError` naming the file and the reason (``what`` names the kind of file)."""
    from .io import SolutionFileError

    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k].copy() for k in z.files if k != "meta"}
    except Exception as exc:  # truncated or damaged files fail in many ways inside zipfile / zlib / json
        raise SolutionFileError(f"checkpoint {path} cannot be read as {what}: {type(exc).__name__}: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise SolutionFileError(f"checkpoint {path} is not {what} of format {fmt}")
    theirs = meta.get("signature") or {}
    diff = sorted(k for k in set(theirs) | set(signature) if theirs.get(k) != signature.get(k))
    if diff:
        raise SolutionFileError(f"checkpoint {path} was written by another call (other runs): they differ in "
                                f"{', '.join(diff)}")
    return meta, arrays


def restore_controller(path, meta: dict, controller) -> None:
    """Give ``controller`` the state a state file holds for it (none: nothing to do)."""
    if "controller" not in meta:
        return
    restore = getattr(controller, "restore_state", None)
    if restore is None:
        from .io import SolutionFileError

        raise SolutionFileError(f"checkpoint {path} holds the state of a controller that "
                                f"{type(controller).__name__} cannot restore")
    restore(meta["controller"])
