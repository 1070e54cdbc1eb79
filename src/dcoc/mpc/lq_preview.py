"""MPC with the closed-form LQ solution of Section 6.2 (Section 6.4.3): at every sampling time t_k the TPBVP is
solved again from the measured state over the receding and shrinking horizon [t_k, T]; the controller returns
[u(t_k), u(t_k+1)] of (6.17) for a first-order hold over [t_k, t_k+1) (:func:`dcoc.sampled.sampled_plant` with
``hold="linear"``). The matrices K_j of (6.11), E, P and the suffix sums q^(k) of (6.13) / (6.24) are built once
(the disturbance along the target orbit is known in advance); a step is one n x n solve (6.15) and two products.
"""

from __future__ import annotations

import numpy as np

from ..closed_loop import Trajectory
from ..lq.preview import PreviewMatrices, initial_costate, preview_matrices
from ..lq.problem import LQProblem, disturbance_samples

__all__ = ["LQPreviewMPC", "first_order_hold_cost"]


class LQPreviewMPC:
    """A controller (x (N, n), k (N,)) -> (N, 2m) for the steps k = 0 .. nu - 2 of the sampling of [0, T].

    d : the disturbance (samples (nu, n), a callable, or None for the controller that ignores it, d~ = 0);
    approximation : "linear" (6.8) or "constant"; dt / nu / method as :func:`dcoc.lq.preview_matrices`."""

    vectorized = True

    def __init__(self, problem: LQProblem, T, d=None, *, dt=None, nu=None, approximation: str = "linear",
                 method: str = "auto", matrices: PreviewMatrices | None = None):
        self.problem = problem
        self.matrices = matrices if matrices is not None else preview_matrices(
            problem, T, dt, nu, approximation=approximation, method=method)
        M = self.matrices
        self.D = disturbance_samples(d, M.t, problem.n)
        self.c = M.forcing(self.D)
        self.q = M.suffix_sums(self.c)

    @property
    def steps(self) -> int:
        return self.matrices.nu - 1

    @property
    def dt(self) -> float:
        return self.matrices.dt

    def __call__(self, x, k):
        x = np.atleast_2d(np.asarray(x, dtype=float))
        k = np.broadcast_to(np.asarray(k, dtype=np.int64), (x.shape[0],))
        if k.min() < 0 or k.max() > self.steps - 1:
            raise ValueError(f"the step index must lie in 0 .. {self.steps - 1} (the horizon ends at T), "
                             f"got {k.min()} .. {k.max()}")
        p, M, n = self.problem, self.matrices, self.problem.n
        out = np.empty((x.shape[0], 2 * p.m))
        for kk in np.unique(k):
            rows = k == kk
            X0 = x[rows]
            psi0 = initial_costate(M.K[self.steps - kk], self.q[kk], X0, p.S)
            X1 = np.hstack([X0, psi0]) @ M.E.T + self.c[kk]
            out[rows, :p.m] = p.control(psi0)
            out[rows, p.m:] = p.control(X1[:, n:])
        return out


def first_order_hold_cost(problem: LQProblem, traj: Trajectory, dt: float) -> float:
    """J of (6.2) along a closed-loop run with first-order-hold controls [u_k, u_k+1]: the control integral exactly
    (dt/3 (a'Ra + a'Rb + b'Rb) per interval), the state integral by the trapezoid rule over the samples, and the
    terminal cost at the last recorded state."""
    m = problem.m
    U = traj.controls[:-1]
    a, b = U[:, :m], U[:, m:]
    R = problem.R
    ctrl = dt / 3.0 * (np.einsum("ki,ij,kj->", a, R, a) + np.einsum("ki,ij,kj->", a, R, b)
                       + np.einsum("ki,ij,kj->", b, R, b))
    X = traj.states
    # the state integral (trapezoid) and the terminal cost are LQProblem.cost's, with the controls taken out
    return float(0.5 * ctrl + problem.cost(dt * np.arange(X.shape[0]), X, np.zeros((X.shape[0], m))))
