"""The LQ problem with a previewed disturbance, (6.1)-(6.2): x' = A x + B u + d(t), x(0) = x0,
J = 1/2 int_0^T (x'Qx + u'Ru) dt + 1/2 x(T)'S x(T), and its Hamiltonian system (6.5)-(6.6)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..validation import check_int, check_number

__all__ = ["LQProblem", "disturbance_samples", "time_grid"]


def _matrix(value, name: str, shape: tuple) -> np.ndarray:
    try:
        M = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real matrix, got {type(value).__name__}") from None
    if M.ndim == 1 and len(shape) == 2 and shape[1] == 1:
        M = M[:, None]
    if M.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {M.shape}")
    if not np.isfinite(M).all():
        raise ValueError(f"{name} must be finite")
    return M


def _symmetric(M: np.ndarray, name: str) -> np.ndarray:
    if not np.allclose(M, M.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(M).max())):
        raise ValueError(f"{name} must be symmetric")
    return 0.5 * (M + M.T)


@dataclass(frozen=True)
class LQProblem:
    """A, B, Q = Q' >= 0, R = R' > 0 and S = S' >= 0 of (6.1)-(6.2); shapes and definiteness are checked.

    ``hamiltonian`` is A~ of (6.5)-(6.6): [[A, -B R^-1 B'], [-Q, -A']] acting on x~ = [x; psi]."""

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    S: np.ndarray
    hamiltonian: np.ndarray = field(init=False, repr=False)
    R_inv_Bt: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        A = np.array(self.A, dtype=float) if np.ndim(self.A) == 2 else None
        if A is None or A.shape[0] != A.shape[1] or A.shape[0] == 0:
            raise ValueError(f"A must be a square matrix, got shape {np.shape(self.A)}")
        n = A.shape[0]
        A = _matrix(A, "A", (n, n))
        B = np.array(self.B, dtype=float)
        B = B[:, None] if B.ndim == 1 else B
        if B.ndim != 2 or B.shape[0] != n or B.shape[1] == 0:
            raise ValueError(f"B must have shape ({n}, m) with m >= 1 (A is {n} x {n}), got {np.shape(self.B)}")
        m = B.shape[1]
        B = _matrix(B, "B", (n, m))
        Q = _symmetric(_matrix(self.Q, "Q", (n, n)), "Q")
        R = _symmetric(_matrix(self.R, "R", (m, m)), "R")
        S = _symmetric(_matrix(self.S, "S", (n, n)), "S")
        scale = lambda M: 1e-12 * max(1.0, np.abs(M).max())  # noqa: E731
        if np.linalg.eigvalsh(Q).min() < -scale(Q):
            raise ValueError("Q must be positive semidefinite")
        if np.linalg.eigvalsh(S).min() < -scale(S):
            raise ValueError("S must be positive semidefinite")
        if np.linalg.eigvalsh(R).min() <= 0.0:
            raise ValueError("R must be positive definite")
        RiBt = np.linalg.solve(R, B.T)
        H = np.block([[A, -B @ RiBt], [-Q, -A.T]])
        for k, v in dict(A=A, B=B, Q=Q, R=R, S=S, hamiltonian=H, R_inv_Bt=RiBt).items():
            v.setflags(write=False)
            object.__setattr__(self, k, v)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def m(self) -> int:
        return self.B.shape[1]

    def control(self, psi) -> np.ndarray:
        """u = -R^-1 B' psi (the minimizer of the Hamiltonian (6.3), (6.17)); psi (..., n) -> u (..., m)."""
        return -np.asarray(psi, dtype=float) @ self.R_inv_Bt.T

    def cost(self, t, x, u, x_T=None) -> float:
        """J of (6.2) from samples at times t (trapezoid rule for the integral); x_T defaults to x[-1]."""
        t, x, u = np.asarray(t, dtype=float), np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        run = np.einsum("ki,ij,kj->k", x, self.Q, x) + np.einsum("ki,ij,kj->k", u, self.R, u)
        xT = x[-1] if x_T is None else np.asarray(x_T, dtype=float)
        return float(0.5 * np.trapezoid(run, t) + 0.5 * xT @ self.S @ xT)


def time_grid(T, dt=None, nu=None) -> tuple[np.ndarray, float]:
    """t_k = (k - 1) dt, k = 1 .. nu, with t_nu = T (Section 6.2). Give ``nu`` (the number of samples), or ``dt``:
    then nu - 1 = round(T / dt) intervals and the step actually used, T / (nu - 1), is returned beside t."""
    T = check_number(T, "T", low=0.0, low_inclusive=False)
    if (dt is None) == (nu is None):
        raise ValueError("give exactly one of dt (the sampling step) and nu (the number of samples)")
    if nu is None:
        dt = check_number(dt, "dt", low=0.0, low_inclusive=False)
        if dt > T:
            raise ValueError(f"dt must not exceed the horizon T = {T}, got {dt}")
        nu = int(round(T / dt)) + 1
    nu = check_int(nu, "nu", low=2)
    return np.linspace(0.0, T, nu), T / (nu - 1)


def disturbance_samples(d, t: np.ndarray, n: int) -> np.ndarray:
    """d at the times t as an array (len(t), n): ``d`` is None (no disturbance), an array of that shape (the
    samples d_k themselves), or a callable d(t) -> (n,) evaluated at each t_k."""
    if d is None:
        return np.zeros((t.size, n))
    if callable(d):
        D = np.array([np.asarray(d(float(tk)), dtype=float).reshape(-1) for tk in t])
        name = "d(t)"
    else:
        D = np.array(d, dtype=float)
        name = "d"
    if D.shape != (t.size, n):
        raise ValueError(f"{name} must give {t.size} samples of length {n} (shape ({t.size}, {n})), got {D.shape}")
    if not np.isfinite(D).all():
        raise ValueError(f"{name} must be finite")
    return D
