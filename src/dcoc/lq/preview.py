"""The closed-form approximate solution of the TPBVP of Section 6.2 with d piecewise linear (6.8) on
t_k = (k - 1) dt, k = 1 .. nu, or piecewise constant (d = d_k on [t_k, t_k+1), Section 6.4.3) for comparison.

Over one interval the Hamiltonian system (6.6) with d~ affine in t integrates exactly to

    x~_{k+1} = E x~_k + P d_k + P' d_{k+1},  E = e^{A~ dt} = K_2,
    P = Phi_1 - Phi_2 / dt,  P' = Phi_2 / dt,  Phi_1 = int_0^dt e^{A~ s} ds,  Phi_2 = int_0^dt e^{A~ s} (dt - s) ds

(restricted to the first n columns, since d~ = [d; 0]); summed over the intervals this is (6.12) / (6.16) for an
invertible A~ and (6.23) / (6.25) otherwise: the antiderivatives F~, G~ of (6.20)-(6.22) enter only through
their increments over one interval, F~_{i+1,k} - F~_{i,k} = K_{k-i} Phi_1, and the combination of G~-increments is
K_{k-i} Phi_2. Two ways to build Phi_1, Phi_2 (``method``):

- ``"inverse"`` (Section 6.2.1, A~ invertible): Phi_1 = A~^-1 (E - I), Phi_2 = A~^-1 (Phi_1 - dt I), the
  integration by parts behind (6.10);
- ``"general"`` (Section 6.2.2, any A~): the blocks of one matrix exponential, expm([[A~, I, 0], [0, 0, I],
  [0, 0, 0]] dt) = [[E, Phi_1, Phi_2], [0, I, dt I], [0, 0, I]] (Van Loan, 1978). This is the reading of (6.18)-
  (6.22) used here: it gives the same increments as the Jordan form (6.18)-(6.19) without computing that form,
  which is numerically unstable for defective eigenvalues (the double zero eigenvalue of the CW model);
- ``"auto"``: "inverse" where A~ is well conditioned (cond < 1e10), "general" otherwise.

The TPBVP: x~(T) = K_nu x~_0 + q (6.14) with q of (6.13) / (6.24) and psi(T) = S x(T) give psi_0 by (6.15);
the states at all t_k follow from the recursion above ((6.16) / (6.25) evaluated step by step) and the controls
from (6.17). The matrices K_k (6.11) and E, P, P' are built once (:func:`preview_matrices`) and reused by every
solve with the same (problem, dt, nu) — the MPC of Section 6.4.3 solves only (6.13)-(6.17) at each step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ..result import SolveResult, Status
from ..validation import check_choice
from .problem import LQProblem, disturbance_samples, time_grid

__all__ = ["PreviewMatrices", "LQPreviewResult", "preview_matrices", "solve_lq_preview", "initial_costate",
           "APPROXIMATIONS", "METHODS"]

APPROXIMATIONS = ("linear", "constant")
METHODS = ("auto", "inverse", "general")


@dataclass(frozen=True)
class PreviewMatrices:
    """What Section 6.2 builds once for a problem, a horizon T = (nu - 1) dt and an approximation of d:

    t : (nu,) the sampling times t_k; dt : their step; method : how Phi_1, Phi_2 were built;
    E : e^{A~ dt}; P, P_next : (2n, n), x~_{k+1} = E x~_k + P d_k + P_next d_{k+1};
    K : (nu, 2n, 2n), K[j] = e^{A~ j dt} = K_{j+1} of (6.11); build_time : seconds spent building them."""

    problem: LQProblem
    t: np.ndarray
    dt: float
    approximation: str
    method: str
    E: np.ndarray
    P: np.ndarray
    P_next: np.ndarray
    K: np.ndarray
    build_time: float

    @property
    def nu(self) -> int:
        return self.t.size

    def forcing(self, D: np.ndarray) -> np.ndarray:
        """c_k = P d_k + P_next d_{k+1}, k = 1 .. nu - 1, from the samples D (nu, n): (nu - 1, 2n)."""
        return D[:-1] @ self.P.T + D[1:] @ self.P_next.T

    def suffix_sums(self, c: np.ndarray) -> np.ndarray:
        """q^(i) = sum_{j >= i} K_{nu-1-j} c_j for i = 0 .. nu - 1 (q^(0) is q of (6.13) / (6.24); q^(nu-1) = 0):
        x~(T) = K_{nu-i} x~(t_i) + q^(i), the terminal state seen from any sampling time."""
        nu = self.nu
        terms = np.einsum("jab,jb->ja", self.K[nu - 2::-1] if nu > 1 else self.K[:0], c)
        out = np.zeros((nu, c.shape[1]))
        out[:-1] = np.cumsum(terms[::-1], axis=0)[::-1]
        return out


@dataclass(kw_only=True, repr=False)
class LQPreviewResult(SolveResult):
    """A solution of (6.2) sampled at t_k: states x (nu, n), adjoints psi (nu, n), controls u (nu, m) of (6.17),
    psi_0, the final state x_T and the cost J of (6.2) (trapezoid rule over the samples for the integral);
    ``approximation`` ("linear", "constant" or "exact" for the numerical TPBVP) and ``method``; the times to build
    the matrices, to solve for psi_0 and to compute the trajectory (seconds)."""

    t: np.ndarray
    x: np.ndarray
    psi: np.ndarray
    u: np.ndarray
    psi0: np.ndarray
    x_T: np.ndarray
    J: float
    approximation: str
    method: str
    build_time: float = 0.0
    solve_time: float = 0.0
    trajectory_time: float = 0.0

    @property
    def augmented(self) -> np.ndarray:
        """x~ = [x, psi] at the samples, (nu, 2n)."""
        return np.hstack([self.x, self.psi])

    def _extra_repr(self) -> str:
        return f"J={self.J:.6g}, approximation={self.approximation!r}, method={self.method!r}"


def preview_matrices(problem: LQProblem, T, dt=None, nu=None, *, approximation: str = "linear",
                     method: str = "auto") -> PreviewMatrices:
    """Build E, P, P_next and K_1 .. K_nu (6.11) for the horizon T sampled with ``dt`` (rounded to T / round(T/dt))
    or with ``nu`` samples; see the module docstring for ``method`` and ``approximation``."""
    if not isinstance(problem, LQProblem):
        raise TypeError(f"problem must be a dcoc.lq.LQProblem, got {type(problem).__name__}")
    check_choice(approximation, "approximation", APPROXIMATIONS)
    check_choice(method, "method", METHODS)
    t, h = time_grid(T, dt, nu)
    tic = time.perf_counter()
    H = problem.hamiltonian
    N = H.shape[0]
    if method == "auto":
        method = "inverse" if np.linalg.cond(H) < 1e10 else "general"
    if method == "inverse":
        if np.linalg.cond(H) > 1e14:
            raise ValueError("method='inverse' needs an invertible A~ (Section 6.2.1); this A~ is singular "
                             "(use method='general' or 'auto')")
        E = expm(H * h)
        Hinv = np.linalg.inv(H)
        Phi1 = Hinv @ (E - np.eye(N))
        Phi2 = Hinv @ (Phi1 - h * np.eye(N))
    else:
        M = np.zeros((3 * N, 3 * N))
        M[:N, :N] = H
        M[:N, N:2 * N] = np.eye(N)
        M[N:2 * N, 2 * N:] = np.eye(N)
        F = expm(M * h)
        E, Phi1, Phi2 = F[:N, :N], F[:N, N:2 * N], F[:N, 2 * N:]
    n = problem.n
    if approximation == "linear":
        P, P_next = (Phi1 - Phi2 / h)[:, :n], (Phi2 / h)[:, :n]
    else:
        P, P_next = Phi1[:, :n].copy(), np.zeros((N, n))
    K = np.empty((t.size, N, N))
    K[0] = np.eye(N)
    for j in range(1, t.size):
        K[j] = K[j - 1] @ E
    build = time.perf_counter() - tic
    for a in (t, E, P, P_next, K):
        a.setflags(write=False)
    return PreviewMatrices(problem=problem, t=t, dt=h, approximation=approximation, method=method, E=E, P=P,
                           P_next=P_next, K=K, build_time=build)


def initial_costate(K_T: np.ndarray, q: np.ndarray, x0: np.ndarray, S: np.ndarray) -> np.ndarray:
    """psi_0 of (6.15) from x~(T) = K_T [x0; psi_0] + q and psi(T) = S x(T): (S K_12 - K_22) psi_0 =
    K_21 x0 + q_2 - S (K_11 x0 + q_1). x0 may be a batch (N, n) (with q (N, 2n) or (2n,)). Raises
    numpy.linalg.LinAlgError where S K_12 - K_22 is singular."""
    n = S.shape[0]
    K11, K12, K21, K22 = K_T[:n, :n], K_T[:n, n:], K_T[n:, :n], K_T[n:, n:]
    x0 = np.asarray(x0, dtype=float)
    q = np.broadcast_to(q, x0.shape[:-1] + (2 * n,))
    rhs = x0 @ K21.T + q[..., n:] - (x0 @ K11.T + q[..., :n]) @ S.T
    return np.linalg.solve(S @ K12 - K22, rhs.T).T


def _initial_state(problem: LQProblem, x0) -> np.ndarray:
    x0 = np.array(x0, dtype=float).reshape(-1)
    if x0.shape != (problem.n,) or not np.isfinite(x0).all():
        raise ValueError(f"x0 must be a finite vector of length {problem.n}, got shape {np.shape(x0)}")
    return x0


def solve_lq_preview(problem: LQProblem, x0, T, d=None, *, dt=None, nu=None, approximation: str = "linear",
                     method: str = "auto", matrices: PreviewMatrices | None = None) -> LQPreviewResult:
    """Solve (6.2) from x0 over [0, T] with the disturbance ``d`` (None, samples (nu, n) at t_k, or a callable
    d(t) -> (n,)) approximated piecewise linearly (6.8) or piecewise constantly. Give the sampling by ``dt`` or
    ``nu``, or pass prebuilt ``matrices`` (then their build time is not counted again)."""
    if matrices is None:
        matrices = preview_matrices(problem, T, dt, nu, approximation=approximation, method=method)
        build = matrices.build_time
    else:
        if not isinstance(matrices, PreviewMatrices) or matrices.problem is not problem:
            raise ValueError("matrices must be a PreviewMatrices built for this problem")
        if not np.isclose(matrices.t[-1], float(T), rtol=1e-12, atol=0.0):
            raise ValueError(f"matrices were built for T = {matrices.t[-1]}, not T = {T}")
        build = 0.0
    x0 = _initial_state(problem, x0)
    n, t = problem.n, matrices.t
    D = disturbance_samples(d, t, n)
    tic = time.perf_counter()
    c = matrices.forcing(D)
    q = matrices.suffix_sums(c)[0]
    status, message = Status.OPTIMAL, "closed-form solution of the TPBVP (6.15)-(6.17)"
    try:
        psi0 = initial_costate(matrices.K[-1], q, x0, problem.S)
    except np.linalg.LinAlgError:
        psi0 = np.full(n, np.nan)
        status, message = Status.ERROR, "S K_12 - K_22 of (6.15) is singular: the TPBVP has no unique solution"
    solve = time.perf_counter() - tic
    tic = time.perf_counter()
    X = np.empty((t.size, 2 * n))
    X[0, :n], X[0, n:] = x0, psi0
    E = matrices.E
    for k in range(t.size - 1):
        X[k + 1] = E @ X[k] + c[k]
    x, psi = X[:, :n], X[:, n:]
    u = problem.control(psi)
    J = problem.cost(t, x, u) if status == Status.OPTIMAL else float("nan")
    traj = time.perf_counter() - tic
    return LQPreviewResult(t=t, x=x, psi=psi, u=u, psi0=psi0, x_T=x[-1].copy(), J=J,
                           approximation=matrices.approximation, method=matrices.method, build_time=build,
                           solve_time=solve, trajectory_time=traj, status=status, message=message, nit=1,
                           wall_time=build + solve + traj,
                           settings=dict(dt=matrices.dt, nu=int(t.size), T=float(t[-1])))
