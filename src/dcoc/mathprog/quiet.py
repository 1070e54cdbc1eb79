"""Silencing what compiled solvers write to the C-level stdout (HiGHS's first-instance banner, Bonmin's node log,
which CasADi's Bonmin interface prints whatever its log-level options say)."""

from __future__ import annotations

import contextlib
import os
import sys

__all__ = ["c_stdout_silenced"]


@contextlib.contextmanager
def c_stdout_silenced():
    """Send file descriptor 1 to /dev/null inside the block (a no-op where there is no usable fd 1)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # embedded interpreters, captured streams without a descriptor
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
