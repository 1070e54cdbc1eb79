"""State grids: the axes gd(a, b, q) of (2.69), their products GD(a, b, q) of (2.70), non-uniform axes, and
Latin-hypercube samples lhs(n_lhs) of Section 2.6.2 (for the ADP training sets).

Grid points are ordered lexicographically, the first axis slowest (C order), so a flat index is
``np.ravel_multi_index(idx, grid.shape)``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .validation import check_int

__all__ = ["gd", "Grid", "lhs"]


def gd(a: float, b: float, q: int) -> np.ndarray:
    """q equidistant points from a to b, (2.69)."""
    if not (np.isfinite(a) and np.isfinite(b)):
        raise ValueError(f"gd needs finite bounds, got a={a}, b={b}")
    if a > b:
        raise ValueError(f"gd needs a <= b, got a={a} > b={b}")
    q = check_int(q, "q (the number of points of gd)", 1)
    if q == 1:
        return np.array([float(a)])
    if a == b:
        raise ValueError("gd with q > 1 needs a < b")
    return np.linspace(float(a), float(b), int(q))


class Grid:
    """A tensor-product grid of 1-D axes (uniform or not)."""

    def __init__(self, axes: Sequence[Sequence[float]]):
        if len(axes) == 0:
            raise ValueError("a grid needs at least one axis")
        out = []
        for i, ax in enumerate(axes):
            arr = np.asarray(ax, dtype=float)
            if arr.ndim != 1 or arr.size == 0:
                raise ValueError(f"axis {i} must be a non-empty 1-D array, got shape {arr.shape}")
            if not np.isfinite(arr).all():
                raise ValueError(f"axis {i} contains NaN or inf")
            if arr.size > 1 and not np.all(np.diff(arr) > 0):
                raise ValueError(f"axis {i} must be strictly increasing")
            out.append(arr)
        self.axes = tuple(out)
        self.shape = tuple(a.size for a in self.axes)
        self.ndim = len(self.axes)
        size = 1
        for q in self.shape:  # Python integers: no silent int64 overflow
            size *= q
        if size >= 2**62:
            raise ValueError(f"the grid has {size:.3e} states (shape {self.shape}): more than any array can index")
        self.size = int(size)
        self.lower = np.array([a[0] for a in self.axes])
        self.upper = np.array([a[-1] for a in self.axes])
        self.uniform = np.array([a.size < 3 or np.allclose(np.diff(a), (a[-1] - a[0]) / (a.size - 1),
                                                            rtol=1e-9, atol=0) for a in self.axes])
        self.spacing = np.array([(a[-1] - a[0]) / (a.size - 1) if a.size > 1 else 1.0 for a in self.axes])
        # strides of the flat (C-order) index
        strides = np.ones(self.ndim, dtype=np.int64)
        for i in range(self.ndim - 2, -1, -1):
            strides[i] = strides[i + 1] * self.shape[i + 1]
        self.strides = strides

    @classmethod
    def GD(cls, a, b, q) -> "Grid":
        """The grid GD(a, b, q) of (2.70)."""
        a, b, q = np.atleast_1d(a), np.atleast_1d(b), np.atleast_1d(q)
        if not (a.shape == b.shape == q.shape) or a.ndim != 1:
            raise ValueError(f"a, b and q must be 1-D of one length, got shapes {a.shape}, {b.shape}, {q.shape}")
        return cls([gd(ai, bi, qi) for ai, bi, qi in zip(a, b, q)])

    def points(self) -> np.ndarray:
        """All grid points, shape (size, ndim), first axis slowest."""
        mesh = np.meshgrid(*self.axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=-1)

    def points_at(self, flat) -> np.ndarray:
        """The grid points of the flat indices ``flat`` (in grid order), as an (len(flat), d) array."""
        idx = np.unravel_index(np.asarray(flat, dtype=np.int64), self.shape)
        return np.stack([ax[i] for ax, i in zip(self.axes, idx)], axis=-1)

    def point_chunks(self, chunk: int, start: int = 0, stop: int | None = None):
        """Yield (start, points) blocks of at most ``chunk`` points of the flat range start .. stop - 1 (default
        the whole grid) without building the whole array."""
        stop = self.size if stop is None else int(stop)
        for lo in range(int(start), stop, chunk):
            yield lo, self.points_at(np.arange(lo, min(lo + chunk, stop)))

    def describe(self) -> dict:
        return {"shape": list(self.shape), "axes": [a.tolist() for a in self.axes]}

    def __eq__(self, other) -> bool:
        return isinstance(other, Grid) and self.shape == other.shape and all(
            np.array_equal(a, b) for a, b in zip(self.axes, other.axes))

    def __repr__(self) -> str:
        return f"Grid(shape={self.shape})"


def lhs(n_samples: int, lower, upper, seed=None) -> np.ndarray:
    """Latin-hypercube sample of n_samples points in the box [lower, upper] (like MATLAB's lhsdesign)."""
    lower, upper = np.atleast_1d(np.asarray(lower, float)), np.atleast_1d(np.asarray(upper, float))
    if lower.shape != upper.shape or lower.ndim != 1:
        raise ValueError("lower and upper must be 1-D of one length")
    if np.any(lower > upper) or not (np.isfinite(lower).all() and np.isfinite(upper).all()):
        raise ValueError("lhs needs finite bounds with lower <= upper")
    if check_int(n_samples, "n_samples", 1) != n_samples:
        raise ValueError(f"n_samples must be a positive integer, got {n_samples}")
    rng = np.random.default_rng(seed)
    n, d = int(n_samples), lower.size
    u = (np.argsort(rng.random((n, d)), axis=0) + rng.random((n, d))) / n
    return lower + u * (upper - lower)
