"""The error bound of Theorem 6.1 (6.40) for the piecewise-linear approximation, and the average error (6.42).

    ||x~(t) - x~_pwlin(t)|| <= exp(||A~|| t) [ max_a ||d~''(a)|| 4 t dt^2 / 27 + M(dt^2) ],
    M(dt^2) = ||C_T|| || [C_T e^{A~T}; C_0]^-1 || ||e^{A~T}|| max_a ||d~''(a)|| 4 T dt^2 / 27   (6.39),

with C_T = [S, -I], C_0 = [I, 0] and the 2-norm (Section 6.4.2). Assumption 6.2 (the inverse exists) is checked.
The bound is returned as log10 as well: exp(||A~|| T) overflows a float on long horizons (||A~|| T ~ 5e3 for
the orbit of Section 6.4), where the bound, though true, says nothing.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from ..validation import check_number
from .problem import LQProblem

__all__ = ["error_bound_log10", "error_bound", "max_second_derivative", "average_error"]


def error_bound_log10(problem: LQProblem, T, dt, d2_max, t) -> np.ndarray:
    """log10 of the right-hand side of (6.40) at the times t, for the step dt and max ||d''|| = ``d2_max``."""
    T = check_number(T, "T", low=0.0, low_inclusive=False)
    dt = check_number(dt, "dt", low=0.0, low_inclusive=False)
    d2_max = check_number(d2_max, "d2_max", low=0.0)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    H = problem.hamiltonian
    n = problem.n
    eHT = expm(H * T)
    CT = np.hstack([problem.S, -np.eye(n)])
    C0 = np.hstack([np.eye(n), np.zeros((n, n))])
    K2 = (CT @ eHT)[:, n:]
    if np.linalg.cond(K2) > 1e14:  # Assumption 6.2: K_2 of C_T e^{A~T} = [K_1, K_2] has rank n
        raise ValueError("Assumption 6.2 fails: K_2 of C_T e^{A~T} = [K_1, K_2] is singular, Theorem 6.1 does not "
                         "apply")
    W = np.vstack([CT @ eHT, C0])
    inv_norm = 1.0 / np.linalg.svd(W, compute_uv=False)[-1]  # ||W^-1||_2 (W may be badly scaled, not singular)
    c = 4.0 * dt**2 * d2_max / 27.0
    M = np.linalg.norm(CT, 2) * inv_norm * np.linalg.norm(eHT, 2) * c * T
    with np.errstate(divide="ignore"):
        inner = np.log10(c * t + M)
    return np.linalg.norm(H, 2) * t / math.log(10.0) + inner


def error_bound(problem: LQProblem, T, dt, d2_max, t) -> np.ndarray:
    """The right-hand side of (6.40) at the times t (inf where it exceeds the float range)."""
    with np.errstate(over="ignore"):
        return np.power(10.0, error_bound_log10(problem, T, dt, d2_max, t))


def max_second_derivative(d, T, h: float = 1.0) -> float:
    """max over [0, T] of ||d''(t)||_2, by central differences of step h on t = 0, h, ..., T (d a callable)."""
    T = check_number(T, "T", low=0.0, low_inclusive=False)
    h = check_number(h, "h", low=0.0, low_inclusive=False)
    t = np.linspace(0.0, T, max(3, int(round(T / h)) + 1))
    h = t[1] - t[0]
    D = np.array([np.asarray(d(float(s)), dtype=float).reshape(-1) for s in t])
    d2 = (D[2:] - 2.0 * D[1:-1] + D[:-2]) / h**2
    return float(np.linalg.norm(d2, axis=1).max())


def average_error(exact, approx) -> float:
    """e_avrg of (6.42): the mean over the samples of ||x~(t_k) - x~_pwlin(t_k)||_2 (two results on the same t)."""
    if exact.t.shape != approx.t.shape or not np.allclose(exact.t, approx.t):
        raise ValueError("the two solutions must be sampled at the same times")
    return float(np.linalg.norm(exact.augmented - approx.augmented, axis=1).mean())
