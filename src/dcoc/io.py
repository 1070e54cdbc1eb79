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

__all__ = ["save_solution", "read_solution", "FORMAT", "FORMAT_VERSION"]

FORMAT = "dcoc-value-function"
FORMAT_VERSION = 1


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
    """Read a saved solution: (grid, values, header). With ``problem``, refuse a file written for another one."""
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path} is not a dcoc solution file: {exc}") from exc
    with z:
        if "header" not in z.files:
            raise ValueError(f"{path} is not a dcoc solution file (no header)")
        header = json.loads(str(z["header"]))
        if header.get("format") != FORMAT:
            raise ValueError(f"{path} is not a dcoc solution file (format {header.get('format')!r})")
        if header.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"{path} has format version {header.get('format_version')}, this dcoc "
                             f"({__version__}) reads version {FORMAT_VERSION}; re-solve or use dcoc "
                             f"{header.get('dcoc_version')}")
        naxes = sum(1 for k in z.files if k.startswith("axis"))
        grid = Grid([z[f"axis{i}"] for i in range(naxes)])
        values = z["values"].copy()
    if problem is not None:
        mine = problem.fingerprint()
        theirs = header["problem"]
        diff = [k for k in mine if mine[k] != theirs.get(k)]
        if diff:
            raise ValueError(f"{path} was solved for a different problem ({theirs.get('name')!r}); "
                             f"differences in: {', '.join(diff)}")
    return grid, values, header
