"""The successor operator of a problem on a grid: for every grid state x_s and control u_j, where f(x_s, u_j)
falls and with what interpolation weights.

For a time-invariant problem the successors never change, so they are computed once (``StencilOperator``).
The storage is compact: the lower-corner flat index (int32/int64, -1 when f(x_s, u_j) is outside G) and d
fractions (float32) per pair; the kernels form the 2^d multilinear weights on the fly. ``to_csr`` gives the same
operator as one SciPy CSR matrix per control. When even the compact form would not fit in memory, the
``MatrixFreeOperator`` recomputes successors block by block in every sweep.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from . import kernels
from .grid import Grid
from .interpolation import check_beyond_grid, locate
from .problem import Problem

__all__ = ["StencilBlock", "StencilOperator", "MatrixFreeOperator", "build_operator", "stencil_bytes"]


@dataclass
class StencilBlock:
    """Successors of the states s0 .. s0 + len - 1 for every control."""

    base: np.ndarray  # (S, M) lower-corner flat index, -1 outside G
    frac: np.ndarray  # (S, M, d) float32 fractions
    gy: np.ndarray | None  # (S, M) yields, None when constant
    gconst: float
    offsets: np.ndarray  # (2^d,) corner offsets
    exact: tuple | None = field(default=None, repr=False, compare=False)  # per control, the axes whose successors
    # all lie on a node (dcoc.kernels.cpu.exact_axes), found on the first sweep

    def __len__(self) -> int:
        return self.base.shape[0]


def stencil_bytes(grid: Grid, n_controls: int, constant_yield: bool) -> int:
    """Memory of the compact operator in bytes."""
    idx = 4 if grid.size < 2**31 else 8
    per = idx + 4 * grid.ndim + (0 if constant_yield else 8)
    return grid.size * n_controls * per


def available_memory(total: bool = False) -> int:
    """Bytes of physical memory free now (``total``: installed)."""
    try:
        return os.sysconf("SC_PHYS_PAGES" if total else "SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 8 * 2**30


def _successor_block(problem: Problem, grid: Grid, points: np.ndarray, in_g: np.ndarray, t, offsets,
                     beyond_grid: str = "clamp"):
    """Stencil of the given grid points (rows outside G get base -1 everywhere).

    A successor in G but outside the grid box is clamped onto the grid (``beyond_grid='clamp'``) or counted as
    an exit with value 0 (``'zero'``, the zero extrapolation of an interpolant defined on the grid only)."""
    S, M, d = points.shape[0], len(problem.U), grid.ndim
    itype = np.int32 if grid.size < 2**31 else np.int64
    base = np.full((S, M), -1, dtype=itype)
    frac = np.zeros((S, M, d), dtype=np.float32)
    gy = None if problem.constant_yield is not None else np.zeros((S, M))
    rows = np.nonzero(in_g)[0]
    if rows.size:
        X = points[rows]
        tt = None if t is None else np.full(rows.size, t, dtype=np.int64)
        for j, u in enumerate(problem.U.points):
            Uj = np.broadcast_to(u, (rows.size, problem.p))
            Y = np.asarray(problem.step(X, Uj, tt), dtype=float)
            if Y.shape != X.shape:
                raise ValueError(f"dynamics returned shape {Y.shape} for states of shape {X.shape}")
            bad = ~np.isfinite(Y).all(axis=1)
            if bad.any():
                i = rows[np.argmax(bad)]
                raise ValueError(f"dynamics returned NaN or inf at grid state {points[i].tolist()} "
                                 f"with control {u.tolist()}")
            inside = problem.in_G(Y)
            if beyond_grid == "zero":
                inside &= np.all((Y >= grid.lower) & (Y <= grid.upper), axis=1)
            b, f = locate(grid, Y)
            b[~inside] = -1
            base[rows, j] = b
            frac[rows, j] = f
            if gy is not None:
                g = problem.yield_value(X, Uj)
                bad = ~(np.isfinite(g) & (g >= 0))
                if bad.any():
                    i = rows[np.argmax(bad)]
                    raise ValueError(f"the yield g must be finite and >= 0; at grid state {points[i].tolist()} with "
                                     f"control {u.tolist()} it is {g[np.argmax(bad)]}")
                gy[rows, j] = g
    return StencilBlock(base, frac, gy, 0.0 if problem.constant_yield is None else problem.constant_yield,
                        offsets)


def stencil_range(problem: Problem, grid: Grid, start: int, stop: int, t, offsets, chunk: int,
                  beyond_grid: str) -> tuple[np.ndarray, StencilBlock]:
    """``in_G`` and the stencil of the grid states start .. stop - 1, built ``chunk`` states at a time."""
    blocks, in_g = [], []
    for _, pts in grid.point_chunks(chunk, start, stop):
        ing = problem.in_G(pts)
        in_g.append(ing)
        blocks.append(_successor_block(problem, grid, pts, ing, t, offsets, beyond_grid))
    cat = (lambda name: np.concatenate([getattr(b, name) for b in blocks]))
    return np.concatenate(in_g), StencilBlock(cat("base"), cat("frac"), None if blocks[0].gy is None else cat("gy"),
                                              blocks[0].gconst, offsets)


class _Operator:
    """What every successor operator holds: the problem, the grid, the time layer t, ``in_G`` per grid state.

    The operator protocol the DP engine uses (shared with :class:`dcoc.stochastic_operator.StochasticOperator`):
    ``n_disturbances``, ``value_in_G`` (which entries of the value vector lie in G) and
    ``sweep(backend, V_read, V_write, active, gain, nchunks)``."""

    def __init__(self, problem: Problem, grid: Grid, t, chunk: int, beyond_grid: str):
        if grid.ndim != problem.n:
            raise ValueError(f"the grid has {grid.ndim} axes but the problem's state has dimension {problem.n}")
        check_beyond_grid(beyond_grid)
        self.problem, self.grid, self.t, self.chunk, self.beyond_grid = problem, grid, t, chunk, beyond_grid
        self.offsets = kernels.corner_offsets(grid.strides, grid.shape)
        self.in_G = np.zeros(grid.size, dtype=np.bool_)

    n_disturbances = 1

    @property
    def value_in_G(self) -> np.ndarray:
        """Which entries of the value vector lie in G (here: the grid states)."""
        return self.in_G

    def sweep(self, backend, V_read, V_write, active, gain, nchunks: int = 8):
        """One sweep of (2.24) under the gain rule over all blocks; (max |e|, the signed Delta V of (2.68))."""
        if self.kind == "stencil":  # one block: no accumulation over blocks
            return backend.sweep(V_read, V_write, 0, self.block, active, gain, nchunks)
        emax, dv, dv_abs = 0.0, 0.0, -1.0
        for s0, blk in self.blocks():
            e, d = backend.sweep(V_read, V_write, s0, blk, active, gain, nchunks)
            if not e <= emax:
                emax = e
            if abs(d) > dv_abs:
                dv_abs, dv = abs(d), d
        return emax, dv


class StencilOperator(_Operator):
    """The whole successor operator held in memory (time-invariant problems, or one time layer)."""

    kind = "stencil"

    def __init__(self, problem: Problem, grid: Grid, t=None, chunk: int = 200_000, beyond_grid: str = "clamp"):
        super().__init__(problem, grid, t, chunk, beyond_grid)
        self.in_G[:], self.block = stencil_range(problem, grid, 0, grid.size, t, self.offsets, chunk, beyond_grid)

    def blocks(self):
        yield 0, self.block

    @property
    def exits_all(self) -> np.ndarray:
        """States in G whose every successor leaves G: the set K0 of (2.27) on the grid."""
        return self.in_G & np.all(self.block.base < 0, axis=1)

    @property
    def nbytes(self) -> int:
        b = self.block
        return b.base.nbytes + b.frac.nbytes + (0 if b.gy is None else b.gy.nbytes)

    def to_csr(self) -> list[sp.csr_matrix]:
        """One CSR matrix per control: row s holds the multilinear weights of f(x_s, u_j) (zero outside G)."""
        from .kernels.reference import stencil_csr

        return stencil_csr(self.block, self.grid.size)


class MatrixFreeOperator(_Operator):
    """Successors recomputed block by block at every sweep, for grids whose operator does not fit in memory."""

    kind = "matrix-free"

    def __init__(self, problem: Problem, grid: Grid, t=None, chunk: int = 100_000, beyond_grid: str = "clamp"):
        super().__init__(problem, grid, t, chunk, beyond_grid)
        k0 = np.zeros(grid.size, dtype=np.bool_)
        for start, blk in self.blocks(collect_in_g=True):
            k0[start:start + len(blk)] = self.in_G[start:start + len(blk)] & np.all(blk.base < 0, axis=1)
        self._k0 = k0

    def blocks(self, collect_in_g: bool = False):
        for start, pts in self.grid.point_chunks(self.chunk):
            if collect_in_g:
                self.in_G[start:start + len(pts)] = self.problem.in_G(pts)
            ing = self.in_G[start:start + len(pts)]
            yield start, _successor_block(self.problem, self.grid, pts, ing, self.t, self.offsets,
                                          self.beyond_grid)

    @property
    def exits_all(self) -> np.ndarray:
        return self._k0

    nbytes = 0


def _warn_if_grid_misses_G(problem: Problem, grid: Grid, beyond_grid: str) -> None:
    """With beyond_grid='clamp' a grid that does not reach G's finite bounds gives successors beyond it the value of
    the nearest grid face, which can hold values up for ever: say so when the operator is built."""
    import warnings

    lo, hi = problem.G.bounds()
    slack = 1e-6 * np.maximum(grid.upper - grid.lower, 1.0)  # G's feasibility tolerance is not a gap
    short = [i for i in range(grid.ndim) if (np.isfinite(lo[i]) and lo[i] < grid.lower[i] - slack[i])
             or (np.isfinite(hi[i]) and hi[i] > grid.upper[i] + slack[i])]
    if short and beyond_grid == "clamp":
        warnings.warn(f"the grid does not cover G along axes {short} (G's bounds {lo[short].tolist()} .. "
                      f"{hi[short].tolist()}, grid {grid.lower[short].tolist()} .. {grid.upper[short].tolist()}); "
                      "with beyond_grid='clamp' successors there take the value of the nearest grid face "
                      "(use beyond_grid='zero' or a grid that covers G)", UserWarning, stacklevel=3)


def build_operator(problem: Problem, grid: Grid, kind: str = "auto", t=None, memory_limit: int | None = None,
                   beyond_grid: str = "clamp"):
    """Pick the operator: the in-memory stencil when it fits in ``memory_limit`` bytes (default half the free
    memory), else matrix-free; ``kind='sharded'``: held by the workers of the current Dask cluster
    (:class:`dcoc.parallel.ShardedOperator`). Returns (operator, message)."""
    need = stencil_bytes(grid, len(problem.U), problem.constant_yield is not None)
    _warn_if_grid_misses_G(problem, grid, beyond_grid)
    if memory_limit is not None:
        from .validation import check_int

        check_int(memory_limit, "memory_limit (bytes)", 0)
    limit = available_memory() // 2 if memory_limit is None else int(memory_limit)
    if kind == "auto":
        kind = "stencil" if need <= limit else "matrix-free"
        if kind == "matrix-free":
            msg = (f"the successor operator would need {need / 2**30:.2f} GiB, more than the limit "
                   f"{limit / 2**30:.2f} GiB: successors are recomputed in every sweep (matrix-free)")
        else:
            msg = f"successor operator in memory ({need / 2**20:.1f} MiB)"
    elif kind == "stencil":
        msg = f"successor operator in memory ({need / 2**20:.1f} MiB)"
    elif kind == "matrix-free":
        msg = "successors recomputed in every sweep (matrix-free, as requested)"
    elif kind == "sharded":
        from .parallel import ShardedOperator

        op = ShardedOperator(problem, grid, t, beyond_grid=beyond_grid)
        return op, (f"successor operator ({need / 2**20:.1f} MiB) held by {len(op.ranges)} Dask workers in slabs of "
                    f"the first axis, {op.values_moved} values moved per sweep")
    else:
        raise ValueError(f"operator must be 'auto', 'stencil', 'matrix-free' or 'sharded', got {kind!r}")
    cls = StencilOperator if kind == "stencil" else MatrixFreeOperator
    op = cls(problem, grid, t, beyond_grid=beyond_grid)
    return op, msg
