"""The successor operator of a stochastic (or hybrid) problem on grid x W, the data of (4.18) and (4.60).

For every grid state x_s, disturbance index w, control u_j and branch (mode) p: where f(x_s, u_j, w, p) falls
(lower-corner index, -1 outside G, and d fractions, as :class:`dcoc.operator.StencilOperator` stores them), the
branch probability P_theta(p | x_s, u_j, w) (1 without modes), and the row of the stacked transition table that
gives P_W(. | w, x_s, p).
"""

from __future__ import annotations

import numpy as np

from . import kernels
from .grid import Grid
from .interpolation import check_beyond_grid
from .operator import _successor_block
from .problem import StochasticProblem

__all__ = ["StochasticOperator"]


class StochasticOperator:
    """Arrays ``base`` (S, |W|, M, B), ``frac`` (S, |W|, M, B, d), ``prob`` (S, |W|, M, B), ``rows`` (S, |W|, B),
    ``table`` (R, |W|), ``gy`` (S, M) or None, ``in_G`` (S,)."""

    def __init__(self, problem: StochasticProblem, grid: Grid, beyond_grid: str = "clamp"):
        if not isinstance(problem, StochasticProblem):
            raise TypeError(f"problem must be a dcoc.StochasticProblem, got {type(problem).__name__}")
        if grid.ndim != problem.n:
            raise ValueError(f"the grid has {grid.ndim} axes but the problem's state has dimension {problem.n}")
        self.problem, self.grid = problem, grid
        self.beyond_grid = check_beyond_grid(beyond_grid)
        self.offsets = kernels.corner_offsets(grid.strides, grid.shape)
        pts = grid.points()
        S, nW, M, B, d = grid.size, len(problem.disturbance), len(problem.U), problem.n_modes, grid.ndim
        self.in_G = np.asarray(problem.in_G(pts), dtype=np.bool_)
        itype = np.int32 if grid.size < 2**31 else np.int64
        self.base = np.empty((S, nW, M, B), dtype=itype)
        self.frac = np.empty((S, nW, M, B, d), dtype=np.float32)
        self.prob = np.empty((S, nW, M, B))
        self.rows = np.empty((S, nW, B), dtype=np.int64)
        gy = None
        for i in range(nW):
            wi = np.full(S, i, dtype=np.int64)
            for p in range(B):
                blk = _successor_block(problem.with_disturbance(i, p), grid, pts, self.in_G, None, self.offsets,
                                       beyond_grid)
                self.base[:, i, :, p] = blk.base
                self.frac[:, i, :, p] = blk.frac
                self.rows[:, i, p] = problem.transition_rows(pts, wi, p)
                gy = blk.gy
            for j, u in enumerate(problem.U.points):
                self.prob[:, i, j, :] = problem.mode_probabilities(pts, np.broadcast_to(u, (S, problem.p)), wi)
        self.gy = gy
        self.gconst = 0.0 if problem.constant_yield is None else float(problem.constant_yield)
        self.table = np.ascontiguousarray(problem.transition_table)

    kind = "stochastic"

    @property
    def n_disturbances(self) -> int:
        return self.table.shape[1]

    @property
    def value_in_G(self) -> np.ndarray:
        """Which entries of the value vector (flat index s |W| + w) lie in G."""
        return np.repeat(self.in_G, self.n_disturbances)

    def sweep(self, backend, V_read, V_write, active, gain, nchunks: int = 8):
        """One sweep of (4.34) under the gain rule; (max |e|, signed Delta V). The operator protocol of
        :mod:`dcoc.operator`."""
        return backend.stochastic_sweep(V_read, V_write, self, active, gain)

    @property
    def nbytes(self) -> int:
        return self.base.nbytes + self.frac.nbytes + self.prob.nbytes + self.rows.nbytes
