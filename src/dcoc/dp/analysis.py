"""Convergence analysis of proportional feedback VI on a grid (Section 2.3.2).

Near the fixed point the greedy control no longer changes, and a Jacobi sweep of (2.25) acts on the error as the
linear map e -> ((1 - k) I + k A_pi) e, with A_pi the interpolation matrix of the greedy successors on the states
that are updated. Its eigenvalues are 1 - k + k lambda for the eigenvalues lambda of A_pi, so the iteration
converges locally iff |1 - k + k lambda| < 1 for all of them. For real lambda in [lambda_min, 1) this is
k < 2 / (1 - lambda_min): the grid-level counterpart of (2.36), with lambda playing the part of d(x).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigs

from ..grid import Grid
from ..operator import StencilOperator
from ..problem import Problem

__all__ = ["greedy_operator", "jacobi_gain_limit"]


def greedy_operator(problem: Problem, grid: Grid, values, beyond_grid: str = "clamp", hold_k0: bool = True):
    """A_pi restricted to the updated states (in G, and not in K0 when K0 is held), and those states' indices."""
    op = StencilOperator(problem, grid, beyond_grid=beyond_grid)
    values = np.asarray(values, dtype=float).reshape(-1)
    mats = op.to_csr()
    g = op.block.gy if op.block.gy is not None else np.full((grid.size, len(mats)), op.block.gconst)
    Q = np.stack([g[:, j] + A @ values for j, A in enumerate(mats)], axis=1)
    best = np.argmax(Q, axis=1)
    active = op.in_G & ~(op.exits_all if hold_k0 else np.zeros(grid.size, bool))
    A = sp.csr_matrix((grid.size, grid.size))
    for j, M in enumerate(mats):
        A = A + sp.diags(((best == j) & active).astype(float)) @ M
    idx = np.nonzero(active)[0]
    return A.tocsr()[idx][:, idx], idx


def jacobi_gain_limit(problem: Problem, grid: Grid, values, beyond_grid: str = "clamp", hold_k0: bool = True,
                      n_eigs: int = 4):
    """The largest k for which the linearized Jacobi iteration converges, and the eigenvalues of A_pi of
    smallest real part it was computed from: k_max = sup {k : |1 - k + k lambda| < 1 for those lambda}.

    Up to 2000 updated states the spectrum is computed densely. Above that ARPACK's 'SR' iteration gives an
    estimate: on the 25^3 van der Pol grid (14,488 states) it returned 1.75-1.79 from random start vectors (what
    earlier versions did, so the figure changed from run to run) and 1.64-1.66 with 80 Lanczos vectors; a fixed start
    vector and 40 vectors make it reproducible, not exact."""
    A, _ = greedy_operator(problem, grid, values, beyond_grid, hold_k0)
    if A.shape[0] <= 2000:
        lam = np.linalg.eigvals(A.toarray())
        lam = lam[np.argsort(lam.real)[:n_eigs]]
    else:  # ARPACK from a fixed start vector: an estimate, but the same one in every run
        v0 = np.random.default_rng(0).random(A.shape[0])
        lam = eigs(A, k=n_eigs, which="SR", return_eigenvectors=False, maxiter=50_000, tol=1e-8,
                   ncv=max(2 * n_eigs + 1, 40), v0=v0)
    k_max = np.inf
    for lm in lam:
        # |1 - k (1 - lm)|^2 < 1  <=>  k < 2 Re(1 - lm) / |1 - lm|^2
        z = 1.0 - lm
        if abs(z) > 0:
            k_max = min(k_max, 2.0 * z.real / abs(z) ** 2)
    return float(k_max), np.sort_complex(lam)
