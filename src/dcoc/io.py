"""Saving and loading solved value functions: one version-stamped ``.npz`` file holding the grid, the values
and the problem's fingerprint (its sets, controls and successors of probe states)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ._version import __version__
from .grid import Grid
from .problem import Problem

__all__ = ["save_solution", "read_solution", "SolutionFileError", "FORMAT", "FORMAT_VERSION"]

FORMAT = "dcoc-value-function"
FORMAT_VERSION = 2  # 2: the problem fingerprint digests f, g and G at 64 states for every control


class SolutionFileError(ValueError):
    """A solution or checkpoint file that cannot be used: unreadable, truncated, damaged, of another format or
    version, with non-finite values, or written for another problem, solver or settings. The message names the
    file and the reason."""


def save_solution(path, problem: Problem, grid: Grid, values, meta: dict | None = None) -> None:
    """Write the solution atomically: a partly written file never replaces a good one."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"path must end in .npz, got {str(path)!r}")
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "dcoc_version": __version__,
              "problem": problem.fingerprint(), "meta": meta or {}}
    arrays = {f"axis{i}": a for i, a in enumerate(grid.axes)}
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}.npz")
    np.savez_compressed(tmp, header=json.dumps(header), values=np.asarray(values, dtype=np.float64).reshape(-1),
                        **arrays)
    os.replace(tmp, path)


def read_solution(path, problem: Problem | None = None):
    """Read a saved solution: (grid, values, header). With ``problem``, refuse a file written for another one.
    Every failure is a :class:`SolutionFileError` naming the file and the reason."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            if "header" not in z.files:
                raise SolutionFileError(f"{path} is not a dcoc solution file (no header)")
            header = json.loads(str(z["header"]))
            if not isinstance(header, dict) or header.get("format") != FORMAT:
                raise SolutionFileError(f"{path} is not a dcoc solution file (format "
                                        f"{header.get('format') if isinstance(header, dict) else None!r})")
            if header.get("format_version") != FORMAT_VERSION:
                raise SolutionFileError(f"{path} has format version {header.get('format_version')}, this dcoc "
                                        f"({__version__}) reads version {FORMAT_VERSION}; re-solve or use dcoc "
                                        f"{header.get('dcoc_version')}")
            naxes = sum(1 for k in z.files if k.startswith("axis"))
            axes = [np.asarray(z[f"axis{i}"], dtype=float) for i in range(naxes)]
            values = np.asarray(z["values"]).copy()
    except SolutionFileError:
        raise
    except Exception as exc:  # truncated, flipped or forged files fail in many ways inside zipfile / zlib / json
        raise SolutionFileError(f"{path} cannot be read as a dcoc solution file: {type(exc).__name__}: {exc}") \
            from None
    try:
        grid = Grid(axes)
    except (TypeError, ValueError) as exc:
        raise SolutionFileError(f"{path} holds an invalid grid: {exc}") from None
    if values.dtype != np.float64 or values.ndim != 1 or values.size % grid.size:
        raise SolutionFileError(f"{path}: values must be float64, a multiple of the grid's {grid.size} states, "
                                f"got {values.dtype} {values.shape}")
    if not np.isfinite(values).all():
        raise SolutionFileError(f"{path}: the values hold NaN or inf")
    if problem is not None:
        from .problem import fingerprint_differences

        diff = fingerprint_differences(problem.fingerprint(), header.get("problem", {}))
        if diff:
            raise SolutionFileError(f"{path} was solved for a different problem "
                                    f"({header.get('problem', {}).get('name')!r}); differences in: {', '.join(diff)}")
    return grid, values, header
