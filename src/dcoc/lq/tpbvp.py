"""Numerical references for (6.2) with the actual disturbance d(t): the TPBVP (6.5) with x(0) = x0 and
psi(T) = S x(T), solved by solve_ivp (the dissertation used ode45 + fsolve, Section 6.4.2).

- ``"shooting"``: the Hamiltonian system (6.6) is linear, so x~(t) = z(t) + Z(t) psi_0 with z the solution from
  [x0; 0] under d~ and Z (2n, n) the solutions from [0; e_j] without it; one integration of these n + 1 columns,
  then psi_0 from the n transversality conditions [S, -I] x~(T) = 0 (one linear solve where fsolve iterates).
- ``"riccati"``: psi = P x + s with the Riccati equation -P' = A'P + PA - P B R^-1 B' P + Q, P(T) = S, and
  -s' = (A - B R^-1 B' P)' s + P d, s(T) = 0, integrated backwards (Radau: P is stiff for a large S), then
  x' = (A - B R^-1 B' P) x - B R^-1 B' s + d forwards. An independent second computation of the same solution.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from ..result import Status
from ..validation import check_number
from .preview import LQPreviewResult, _initial_state
from .problem import LQProblem

__all__ = ["solve_tpbvp_numeric"]


def _disturbance(d, n: int):
    if d is None:
        return lambda t: np.zeros(n)
    if not callable(d):
        raise TypeError("d must be a callable d(t) -> (n,) (the actual disturbance) or None")
    def f(t):
        v = np.asarray(d(float(t)), dtype=float).reshape(-1)
        if v.shape != (n,):
            raise ValueError(f"d(t) must return a vector of length {n}, got shape {v.shape}")
        return v
    return f


def solve_tpbvp_numeric(problem: LQProblem, x0, T, d=None, *, t_eval=None, method: str = "shooting",
                        rtol: float = 1e-10, atol: float = 1e-12) -> LQPreviewResult:
    """The solution of (6.2) with the actual d(t), sampled at ``t_eval`` (default 101 points on [0, T]); see the
    module docstring for ``method``. ``rtol``, ``atol``: solve_ivp's tolerances (states in the problem's units)."""
    if not isinstance(problem, LQProblem):
        raise TypeError(f"problem must be a dcoc.lq.LQProblem, got {type(problem).__name__}")
    if method not in ("shooting", "riccati"):
        raise ValueError(f"method must be 'shooting' or 'riccati', got {method!r}")
    T = check_number(T, "T", low=0.0, low_inclusive=False)
    rtol = check_number(rtol, "rtol", low=0.0, low_inclusive=False)
    atol = check_number(atol, "atol", low=0.0, low_inclusive=False)
    x0 = _initial_state(problem, x0)
    t = np.linspace(0.0, T, 101) if t_eval is None else np.array(t_eval, dtype=float).reshape(-1)
    if t.size < 2 or t[0] < 0 or t[-1] > T or np.any(np.diff(t) <= 0):
        raise ValueError(f"t_eval must be increasing times in [0, T = {T}]")
    n = problem.n
    dfun = _disturbance(d, n)
    tic = time.perf_counter()
    if method == "shooting":
        x, psi, nfev = _shooting(problem, x0, T, dfun, t, rtol, atol)
    else:
        x, psi, nfev = _riccati(problem, x0, T, dfun, t, rtol, atol)
    wall = time.perf_counter() - tic
    u = problem.control(psi)
    ok = np.isfinite(x).all() and np.isfinite(psi).all()
    return LQPreviewResult(t=t, x=x, psi=psi, u=u, psi0=psi[0].copy(), x_T=x[-1].copy(),
                           J=problem.cost(t, x, u) if ok else float("nan"), approximation="exact", method=method,
                           solve_time=wall, status=Status.OPTIMAL if ok else Status.ERROR,
                           message=f"numerical TPBVP ({method}, {nfev} evaluations of the right-hand side)"
                           if ok else "the numerical TPBVP failed", nit=nfev, wall_time=wall,
                           settings=dict(method=method, rtol=rtol, atol=atol, T=T))


def _shooting(problem, x0, T, dfun, t, rtol, atol):
    H = problem.hamiltonian
    N, n = H.shape[0], problem.n
    Z0 = np.zeros((N, n + 1))
    Z0[:n, 0] = x0
    Z0[n:, 1:] = np.eye(n)
    forcing = np.zeros(N)

    def rhs(s, y):
        Z = y.reshape(N, n + 1)
        dZ = H @ Z
        forcing[:n] = dfun(s)
        dZ[:, 0] += forcing
        return dZ.ravel()

    sol = solve_ivp(rhs, (0.0, T), Z0.ravel(), method="DOP853", t_eval=np.unique(np.r_[t, T]), rtol=rtol,
                    atol=atol)
    if not sol.success:
        nan = np.full((t.size, n), np.nan)
        return nan, nan, sol.nfev
    Zs = sol.y.T.reshape(-1, N, n + 1)
    CT = np.hstack([problem.S, -np.eye(n)])
    ZT = Zs[-1]
    psi0 = np.linalg.solve(CT @ ZT[:, 1:], -CT @ ZT[:, 0])
    Xt = Zs[:, :, 0] + Zs[:, :, 1:] @ psi0
    Xt = Xt[np.searchsorted(sol.t, t)]
    return Xt[:, :n], Xt[:, n:], sol.nfev


def _riccati(problem, x0, T, dfun, t, rtol, atol):
    A, Q, S = problem.A, problem.Q, problem.S
    BRB = problem.B @ problem.R_inv_Bt
    n = problem.n

    def back(s, y):
        P = y[:n * n].reshape(n, n)
        sv = y[n * n:]
        dP = -(A.T @ P + P @ A - P @ BRB @ P + Q)
        ds = -((A - BRB @ P).T @ sv + P @ dfun(s))
        return np.r_[dP.ravel(), ds]

    bsol = solve_ivp(back, (T, 0.0), np.r_[S.ravel(), np.zeros(n)], method="Radau", dense_output=True,
                     rtol=rtol, atol=atol)
    if not bsol.success:
        nan = np.full((t.size, n), np.nan)
        return nan, nan, bsol.nfev

    def Ps(s):
        y = bsol.sol(s)
        return y[:n * n].reshape(n, n), y[n * n:]

    def fwd(s, x):
        P, sv = Ps(s)
        return (A - BRB @ P) @ x - BRB @ sv + dfun(s)

    fsol = solve_ivp(fwd, (0.0, T), x0, method="DOP853", t_eval=t, rtol=rtol, atol=atol)
    if not fsol.success:
        nan = np.full((t.size, n), np.nan)
        return nan, nan, bsol.nfev + fsol.nfev
    x = fsol.y.T
    psi = np.array([Ps(s)[0] @ xi + Ps(s)[1] for s, xi in zip(t, x)])
    return x, psi, bsol.nfev + fsol.nfev
