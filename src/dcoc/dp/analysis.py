"""Convergence analysis of proportional feedback VI on a grid (Section 2.3.2).

Near the fixed point the greedy control no longer changes, and a Jacobi sweep of (2.25) acts on the error as the
linear map e -> ((1 - k) I + k A_pi) e, with A_pi the interpolation matrix of the greedy successors on the states
that are updated. Its eigenvalues are 1 - k + k lambda for the eigenvalues lambda of A_pi, so the iteration
converges locally iff |1 - k + k lambda| < 1 for all of them. For real lambda in [lambda_min, 1) this is
k < 2 / (1 - lambda_min): the grid-level counterpart of (2.36), with lambda playing the part of d(x).

The same holds for approximate VI (Algorithm 2.1) with an approximator that is linear in its training values
(Kriging with theta kept): P_pi, row i the approximator's weights at the greedy successor f(x_i, pi(x_i)) (zero
where V~ is zero by (2.38)), takes the place of A_pi, and the fixed point of a yield-one problem is
V = (I - P_pi)^-1 1, so 1 / (1 - rho(P_pi)) sets its size whatever the exit time of the plant; rho(P_pi) > 1 makes
the iteration diverge for every k. Algorithm 2.1 stops where max |e_n| < eps, about eps / (1 - rho) from that
fixed point; :func:`adp_fixed_point` computes the fixed point itself, by policy iteration.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigs

from ..grid import Grid
from ..operator import StencilOperator
from ..problem import Problem
from ..result import Status

__all__ = ["greedy_operator", "jacobi_gain_limit", "adp_greedy_operator", "adp_gain_limit",
           "adp_fixed_point"]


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
    return _gain_limit(A, n_eigs)


def _gain_limit(A, n_eigs: int):
    """k_max of the linearized Jacobi iteration e -> ((1 - k) I + k A) e, and the eigenvalues it rests on."""
    if A.shape[0] <= 2000:
        lam = np.linalg.eigvals(A.toarray() if sp.issparse(A) else A)
        lam = lam[np.argsort(lam.real)[:n_eigs]]
    else:  # ARPACK from a fixed start vector: an estimate, but the same one in every run
        v0 = np.random.default_rng(0).random(A.shape[0])
        lam = eigs(A, k=n_eigs, which="SR", return_eigenvectors=False, maxiter=50_000, tol=1e-8,
                   ncv=max(2 * n_eigs + 1, 40), v0=v0)
    return _k_max(lam), np.sort_complex(lam)


def _k_max(lam) -> float:
    """sup {k : |1 - k (1 - lambda)| < 1 for every lambda}; negative where an eigenvalue has Re lambda > 1."""
    k_max = np.inf
    for lm in lam:
        # |1 - k (1 - lm)|^2 < 1  <=>  k < 2 Re(1 - lm) / |1 - lm|^2
        z = 1.0 - lm
        if abs(z) > 0:
            k_max = min(k_max, 2.0 * z.real / abs(z) ** 2)
    return float(k_max)


def adp_greedy_operator(result) -> tuple[np.ndarray, np.ndarray]:
    """P_pi (N, N) of a deterministic ADP result (:func:`dcoc.dp.adp_value_iteration`) and the greedy control
    indices pi (N,): row i holds the approximator's weights (``approximator.weights``) at f(x_i, u_pi(x_i)), or zeros
    where that successor leaves G or, with ``beyond_training='zero'``, the training box, as the policy's V~ does."""
    from ..policy import _inside

    if result.w is not None:
        raise ValueError("adp_greedy_operator is for deterministic problems (the result has disturbance indices)")
    policy = result.policy()
    X = result.X
    best = policy.control_index(X)
    Y = result.problem.step(X, result.problem.U.points[best])
    P = np.zeros((X.shape[0], X.shape[0]))
    inside = _inside(result.problem, Y, policy.box)
    if inside.any():
        P[inside] = result.approximator.weights(Y[inside])
    return P, best


def adp_gain_limit(result, n_eigs: int = 4) -> tuple[float, float, np.ndarray]:
    """For an ADP result: the largest gain k for which the linearized Algorithm 2.1 converges near its fixed point
    (as :func:`jacobi_gain_limit`, over the whole spectrum of P_pi: negative where no k converges), the spectral
    radius rho(P_pi), and the ``n_eigs`` eigenvalues of smallest real part."""
    P, _ = adp_greedy_operator(result)
    lam = np.linalg.eigvals(P)
    return _k_max(lam), float(np.abs(lam).max()), np.sort_complex(lam[np.argsort(lam.real)[:n_eigs]])


def adp_fixed_point(result, max_iter: int = 50):
    """The fixed point of Algorithm 2.1's operator itself, V = g_pi + P_pi V with pi greedy for V~, for the result's
    approximator with its hyperparameters kept (``state`` / ``restore``): policy iteration, i.e. solve the linear
    system for the current pi, refit V~ to the solution, take its greedy pi, until pi repeats. A second algorithm
    beside the iteration; where rho(P_pi) >= 1 there is no fixed point, and the status says so.

    Returns a copy of ``result`` with these values, the refitted approximator (so ``policy()`` is the greedy policy
    of the fixed point), ``nit`` the policy-iteration steps, the status converged, diverged or max_iter, and
    ``info["radius"]`` rho(P_pi) of the last pi."""
    t0 = time.perf_counter()
    approx = result.approximator.copy()
    state = approx.state()
    out = dataclasses.replace(result, approximator=approx, values=np.asarray(result.values, float).copy(),
                              max_error=np.zeros(0), info=dict(result.info))
    prev, status, message, rho = None, Status.MAX_ITER, f"pi still changed after {max_iter} solves", np.nan
    for n in range(1, max_iter + 1):
        P, best = adp_greedy_operator(out)
        rho = float(np.abs(np.linalg.eigvals(P)).max())
        if prev is not None and np.array_equal(best, prev):
            status, message = Status.CONVERGED, f"pi repeated after {n - 1} solves"
            n -= 1
            break
        if not rho < 1.0:
            status, message = Status.DIVERGED, f"rho(P_pi) = {rho:.6g} >= 1: no fixed point for this pi"
            break
        g = result.problem.yield_value(out.X, result.problem.U.points[best])
        out.values = np.linalg.solve(np.eye(len(P)) - P, g)
        approx.restore({**state, "X": out.X, "y": out.values})
        prev = best
    out.status, out.message, out.nit = status, message, n
    out.wall_time = time.perf_counter() - t0
    out.info.update(solver="adp_fixed_point", radius=rho)
    return out
