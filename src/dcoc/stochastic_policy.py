"""The greedy policy of a stochastic value function, pi(x, w) of (4.21), or of (4.61) for hybrid problems:
argmax_u g(x, u) + sum_p P_theta(p | nn(x), nn(u), w) sum_w' P_W(w' | w, x, p) F(f(x, u, w, p), w'),
with F the multilinear interpolant of V(., w') in G and 0 outside; ties go to the smallest ||u|| (Remark 2.2)."""

from __future__ import annotations

import numpy as np

from .grid import Grid
from .interpolation import check_beyond_grid, locate
from .io import read_solution, save_solution
from .kernels import corner_offsets
from .policy import _greedy_index
from .problem import StochasticProblem

__all__ = ["StochasticGreedyPolicy"]


class StochasticGreedyPolicy:
    """Callable as ``policy(x, w)`` with states x (..., n) and disturbance indices w (...)."""

    def __init__(self, problem: StochasticProblem, grid: Grid, values, tie_tol: float = 1e-9,
                 beyond_grid: str = "clamp"):
        if not isinstance(problem, StochasticProblem):
            raise TypeError(f"problem must be a dcoc.StochasticProblem, got {type(problem).__name__}")
        nW = len(problem.disturbance)
        values = np.asarray(values, dtype=float)
        if values.size != grid.size * nW:
            raise ValueError(f"values must hold grid.size x |W| = {grid.size} x {nW} entries, got {values.size}")
        if not (np.isfinite(tie_tol) and tie_tol >= 0):
            raise ValueError(f"tie_tol must be a finite number >= 0, got {tie_tol}")
        self.problem, self.grid, self.tie_tol = problem, grid, float(tie_tol)
        self.values = np.ascontiguousarray(values.reshape(grid.size, nW))
        self.beyond_grid = check_beyond_grid(beyond_grid)
        self.offsets = corner_offsets(grid.strides, grid.shape)
        self.order = np.argsort(problem.U.norms, kind="stable")

    def value(self, x, w_values_rows=None) -> np.ndarray:
        """F(x, w') for every w': shape (N, |W|), 0 outside G."""
        X = np.atleast_2d(np.asarray(x, dtype=float))
        out = np.zeros((X.shape[0], self.values.shape[1]))
        inside = self.problem.in_G(X)
        if self.beyond_grid == "zero":
            inside &= np.all((X >= self.grid.lower) & (X <= self.grid.upper), axis=1)
        if inside.any():
            base, frac = locate(self.grid, X[inside])
            acc = np.zeros((base.size, self.values.shape[1]))
            for c, off in enumerate(self.offsets):
                wgt = np.ones(base.size)
                for i in range(self.grid.ndim):
                    wgt *= frac[:, i] if (c >> i) & 1 else 1.0 - frac[:, i]
                nz = wgt != 0
                if nz.any():
                    acc[nz] += wgt[nz, None] * self.values[base[nz] + off]
            out[inside] = acc
        return out

    def q_values(self, x, w) -> np.ndarray:
        """The maximand of (4.21) / (4.61) for every control, shape (N, M)."""
        p = self.problem
        X = np.atleast_2d(np.asarray(x, dtype=float))
        if X.shape[-1] != p.n:
            raise ValueError(f"x must have shape (..., {p.n}), got {np.shape(x)}")
        W = np.broadcast_to(np.asarray(w, dtype=np.int64), X.shape[:-1]).reshape(-1)
        X = X.reshape(-1, p.n)
        if W.size and (W.min() < 0 or W.max() >= len(p.disturbance)):
            raise ValueError(f"w must be disturbance indices in 0 .. {len(p.disturbance) - 1}")
        table = p.transition_table
        N, M = X.shape[0], len(p.U)
        XX = np.repeat(X, M, axis=0)  # all (state, control) pairs at once: row i M + j
        UU = np.tile(p.U.points, (N, 1))
        WW = np.repeat(W, M)
        pr = p.mode_probabilities(XX, UU, WW)
        Q = np.asarray(p.yield_value(XX, UU), dtype=float).copy()
        for m in range(p.n_modes):
            live = np.nonzero(pr[:, m] > 0)[0]
            if live.size == 0:
                continue
            Y = p.successors(XX[live], UU[live], WW[live], m)
            rows = p.transition_rows(XX[live], WW[live], m)
            Q[live] += pr[live, m] * np.einsum("nw,nw->n", self.value(Y), table[rows])
        return Q.reshape(N, M)

    def control_index(self, x, w) -> np.ndarray:
        return _greedy_index(self.q_values(x, w), self.order, self.tie_tol)

    def __call__(self, x, w) -> np.ndarray:
        return self.problem.U.points[self.control_index(x, w)]

    def save(self, path) -> None:
        save_solution(path, self.problem, self.grid, self.values, meta={
            "kind": "stochastic", "tie_tol": self.tie_tol, "beyond_grid": self.beyond_grid,
            "n_disturbances": self.values.shape[1]})

    @classmethod
    def load(cls, path, problem: StochasticProblem) -> "StochasticGreedyPolicy":
        grid, values, header = read_solution(path, problem)
        meta = header.get("meta", {})
        if meta.get("kind") != "stochastic":
            raise ValueError(f"{path} holds a deterministic value function; load it with dcoc.load_solution")
        return cls(problem, grid, values, meta.get("tie_tol", 1e-9), meta.get("beyond_grid", "clamp"))
