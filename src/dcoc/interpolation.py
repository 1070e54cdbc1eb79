"""Interpolants of grid values: multilinear (the F_n of (2.56)), nearest neighbour, and cubic (Keys cubic
convolution, used for closed-loop simulation in Section 2.6.1.3).

Outside G the interpolant is 0, (2.56). Inside G but beyond the grid along an axis that G leaves open
(the velocities of LEO 1, say), ``beyond_grid`` decides: ``'clamp'`` (default) projects the point onto the grid
(the value at the nearest grid face), ``'zero'`` gives 0, as an interpolant defined on the grid only does (MATLAB's
interpn with a zero extrapolation value): the approximate problem is then posed on G intersected with the grid box.
"""

from __future__ import annotations

import numpy as np

from . import kernels
from .grid import Grid
from .kernels.common import GridArrays
from .sets import ConstraintSet

__all__ = ["METHODS", "GridArrays", "locate", "ValueFunction"]

METHODS = {"linear": kernels.METHOD_LINEAR, "nearest": kernels.METHOD_NEAREST, "cubic": kernels.METHOD_CUBIC}


BEYOND_GRID = ("clamp", "zero")


def check_beyond_grid(beyond_grid: str) -> str:
    if beyond_grid not in BEYOND_GRID:
        raise ValueError(f"beyond_grid must be 'clamp' or 'zero', got {beyond_grid!r}")
    return beyond_grid


def method_code(method: str) -> int:
    try:
        return METHODS[method]
    except KeyError:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}") from None


def locate(grid: Grid, points: np.ndarray):
    """Cells of ``points`` (N, d): the flat index of each lower cell corner and the fractions in [0, 1].

    Points are clamped onto the grid box first. Vectorized NumPy; used to build the successor operator."""
    points = np.asarray(points, dtype=float)
    N = points.shape[0]
    base = np.zeros(N, dtype=np.int64)
    frac = np.zeros((N, grid.ndim), dtype=np.float64)
    for i, ax in enumerate(grid.axes):
        q = ax.size
        if q == 1:
            continue
        y = np.clip(points[:, i], ax[0], ax[-1])
        if grid.uniform[i]:
            pos = (y - ax[0]) / grid.spacing[i]
            c = np.minimum(np.floor(pos).astype(np.int64), q - 2)
            f = pos - c
        else:
            c = np.clip(np.searchsorted(ax, y, side="right") - 1, 0, q - 2)
            f = (y - ax[c]) / (ax[c + 1] - ax[c])
        np.clip(f, 0.0, 1.0, out=f)
        frac[:, i] = f
        base += c * grid.strides[i]
    return base, frac


class ValueFunction:
    """Grid values with their interpolant, F(x) = Interpolant[V](x) in G and 0 outside, (2.56) and (2.59).

    float32 values (``base_trajectory_vi(..., values='float32')``, a grid whose float64 values would not fit) are
    kept as they are, not copied: the interpolation runs in float64 on them, so it gives what the float64 copy
    would."""

    def __init__(self, grid: Grid, values, G: ConstraintSet, method: str = "linear", beyond_grid: str = "clamp",
                 backend=None):
        values = np.asarray(values)
        if values.dtype != np.float32:
            values = values.astype(np.float64, copy=False)
        if values.shape not in (grid.shape, (grid.size,)):
            raise ValueError(f"values must have the grid's shape {grid.shape} or ({grid.size},), "
                             f"got {values.shape}")
        if G.ndim != grid.ndim:
            raise ValueError(f"G has dimension {G.ndim} but the grid has {grid.ndim}")
        self.grid, self.G = grid, G
        self.values = np.ascontiguousarray(values.reshape(-1))
        self.method = method
        self._check_method(method)
        self.beyond_grid = check_beyond_grid(beyond_grid)
        self.arrays = GridArrays.from_grid(grid)
        self.backend = kernels.get_backend(backend)

    def _check_method(self, method: str) -> int:
        code = method_code(method)
        if method == "cubic" and not self.grid.uniform.all():
            raise ValueError("cubic interpolation needs uniform grid axes; use method='linear' on this grid")
        return code

    def __call__(self, x, method: str | None = None) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != self.grid.ndim:
            raise ValueError(f"x must have shape (..., {self.grid.ndim}), got {x.shape}")
        lead = x.shape[:-1]
        flat = x.reshape(-1, self.grid.ndim)
        out = np.zeros(flat.shape[0])
        inside = self.domain_contains(flat)
        if inside.any():
            out[inside] = self.backend.interpolate(self.values, self.arrays, flat[inside],
                                              self._check_method(method or self.method))
        return out.reshape(lead)

    def domain_contains(self, x: np.ndarray) -> np.ndarray:
        """Where the interpolant is used (elsewhere F = 0): G, intersected with the grid box for 'zero'."""
        inside = self.G.contains(x)
        if self.beyond_grid == "zero":
            inside &= np.all((x >= self.grid.lower) & (x <= self.grid.upper), axis=-1)
        return inside

    def on_grid(self) -> np.ndarray:
        return self.values.reshape(self.grid.shape)
