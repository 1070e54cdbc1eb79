"""Saving and loading solved value functions: one version-stamped ``.npz`` file holding the grid, the values
and the problem's fingerprint (its sets, controls and successors of probe states)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ._version import __version__
from .approximators import from_record
from .grid import Grid
from .problem import Problem

__all__ = ["save_solution", "read_solution", "save_approximate", "read_approximate", "SolutionFileError", "FORMAT",
           "FORMAT_VERSION", "APPROX_FORMAT", "file_format"]

FORMAT = "dcoc-value-function"
FORMAT_VERSION = 2  # 2: the problem fingerprint digests f, g and G at 64 states for every control
APPROX_FORMAT = "dcoc-approximate-value-function"  # same version rules as FORMAT


class SolutionFileError(ValueError):
    """A solution or checkpoint file that cannot be used: unreadable, truncated, damaged, of another format or
    version, with non-finite values, or written for another problem, solver or settings. The message names the
    file and the reason."""


def save_solution(path, problem: Problem, grid: Grid, values, meta: dict | None = None) -> None:
    """Write the solution atomically: a partly written file never replaces a good one."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"path must end in .npz, got {str(path)!r}")
    arrays = {f"axis{i}": a for i, a in enumerate(grid.axes)}
    _write(path, FORMAT, problem, meta, values=np.asarray(values, dtype=np.float64).reshape(-1), **arrays)


def _write(path: Path, fmt: str, problem: Problem, meta, **arrays) -> None:
    """The version-stamped header (format, dcoc version, the problem's fingerprint, meta) and the arrays, written
    to a temporary file and renamed over ``path``."""
    header = {"format": fmt, "format_version": FORMAT_VERSION, "dcoc_version": __version__,
              "problem": problem.fingerprint(), "meta": meta or {}}
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}.npz")
    np.savez_compressed(tmp, header=json.dumps(header), **arrays)
    os.replace(tmp, path)


def _check_problem(path, header: dict, problem) -> None:
    if problem is not None:
        from .problem import fingerprint_differences

        diff = fingerprint_differences(problem.fingerprint(), header.get("problem", {}))
        if diff:
            raise SolutionFileError(f"{path} was solved for a different problem "
                                    f"({header.get('problem', {}).get('name')!r}); differences in: {', '.join(diff)}")


def _load(path: Path, fmt: str):
    """(header, {name: array}) of a file of format ``fmt`` and this format version, or a SolutionFileError."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if "header" not in z.files:
                raise SolutionFileError(f"{path} is not a dcoc solution file (no header)")
            header = json.loads(str(z["header"]))
            if not isinstance(header, dict) or header.get("format") != fmt:
                raise SolutionFileError(f"{path} is not a dcoc solution file (format "
                                        f"{header.get('format') if isinstance(header, dict) else None!r}, expected "
                                        f"{fmt!r})")
            if header.get("format_version") != FORMAT_VERSION:
                raise SolutionFileError(f"{path} has format version {header.get('format_version')}, this dcoc "
                                        f"({__version__}) reads version {FORMAT_VERSION}; re-solve or use dcoc "
                                        f"{header.get('dcoc_version')}")
            arrays = {k: np.asarray(z[k]).copy() for k in z.files if k != "header"}
    except SolutionFileError:
        raise
    except Exception as exc:  # truncated, flipped or forged files fail in many ways inside zipfile / zlib / json
        raise SolutionFileError(f"{path} cannot be read as a dcoc solution file: {type(exc).__name__}: {exc}") \
            from None
    return header, arrays


def file_format(path) -> str | None:
    """The format named in a dcoc file's header (None where there is no readable header)."""
    try:
        with np.load(Path(path), allow_pickle=False) as z:
            return json.loads(str(z["header"])).get("format")
    except Exception:
        return None


def save_approximate(path, problem: Problem, approximator, meta: dict | None = None) -> None:
    """Write a fitted approximator (its settings and :meth:`state` arrays) for ``problem``, atomically."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"path must end in .npz, got {str(path)!r}")
    state = {f"s_{k}": np.asarray(v, dtype=np.float64) for k, v in approximator.state().items()}
    _write(path, APPROX_FORMAT, problem, {**(meta or {}), "approximator": approximator.record()}, **state)


def read_approximate(path, problem: Problem | None = None):
    """(approximator, header) of a file written by :func:`save_approximate`; with ``problem``, refuse a file
    written for another one. The approximator is rebuilt from its settings and predicts as the saved one did."""
    path = Path(path)
    header, arrays = _load(path, APPROX_FORMAT)
    _check_problem(path, header, problem)
    state = {k[2:]: v for k, v in arrays.items() if k.startswith("s_")}
    if any(v.dtype != np.float64 or not np.isfinite(v).all() for v in state.values()):
        raise SolutionFileError(f"{path}: the approximator's arrays must be finite float64")
    try:
        approximator = from_record(header.get("meta", {}).get("approximator", {}))
        approximator.restore(state)
    except (KeyError, TypeError, ValueError) as exc:
        raise SolutionFileError(f"{path}: the approximator cannot be rebuilt: {exc}") from None
    return approximator, header


def read_solution(path, problem: Problem | None = None):
    """Read a saved solution: (grid, values, header). With ``problem``, refuse a file written for another one.
    Every failure is a :class:`SolutionFileError` naming the file and the reason."""
    path = Path(path)
    header, arrays = _load(path, FORMAT)
    naxes = sum(1 for k in arrays if k.startswith("axis"))
    try:
        axes = [np.asarray(arrays[f"axis{i}"], dtype=float) for i in range(naxes)]
        values = arrays["values"]
    except (KeyError, TypeError, ValueError) as exc:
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
    _check_problem(path, header, problem)
    return grid, values, header
