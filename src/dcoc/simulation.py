"""Closed-loop simulation and the first exit time tau of (2.2).

``simulate`` runs a controller from one or many initial states. A greedy policy of a problem with compiled
dynamics (``Problem.jit_dynamics``), a Box or Polytope G and a constant yield runs the compiled step loop
(millions of steps per second); everything else runs a loop over time that is vectorized over the initial
states.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import kernels
from .interpolation import method_code
from .policy import GreedyPolicy
from .problem import Problem
from .sets import polytope_form

__all__ = ["Trajectory", "simulate", "exit_time", "delta_v_dis"]


@dataclass
class Trajectory:
    """A closed-loop run: recorded states x_t at times ``t`` (every ``record_every`` steps, and the last state),
    the controls applied there (NaN at the last state), the exit time tau (2.2) and whether G was left
    within ``max_steps`` (if not, ``exit_time`` is only a lower bound: the run was censored)."""

    t: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    exit_time: int
    exited: bool
    total_yield: float
    wall_time: float

    @property
    def censored(self) -> bool:
        return not self.exited


def _check_x0(problem: Problem, x0) -> np.ndarray:
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim not in (1, 2) or x0.shape[-1] != problem.n:
        raise ValueError(f"x0 must have shape ({problem.n},) or (N, {problem.n}), got {x0.shape}")
    if not np.isfinite(x0).all():
        raise ValueError("x0 contains NaN or inf")
    return x0


def simulate(problem: Problem, controller, x0, max_steps: int, *, t0: int = 0, record_every: int = 1,
             compiled: bool | None = None, progress: bool = False):
    """Run ``controller`` (a GreedyPolicy or any callable ``u = c(x, t)`` on arrays (N, n)) from ``x0``.

    For one initial state (shape (n,)) returns a Trajectory; for N states (shape (N, n)) a list of them.
    ``progress`` shows a bar over the steps of the compiled loop (which runs in blocks of about a million steps).
    """
    x0 = _check_x0(problem, x0)
    if int(max_steps) != max_steps or max_steps < 0:
        raise ValueError(f"max_steps must be an integer >= 0, got {max_steps}")
    if int(record_every) != record_every or record_every < 1:
        raise ValueError(f"record_every must be a positive integer, got {record_every}")
    can_compile = isinstance(controller, GreedyPolicy) and controller.compiled
    if compiled and not can_compile:
        raise ValueError("compiled simulation needs a GreedyPolicy of a problem with jit_dynamics, a Box or "
                         "Polytope G and a constant yield")
    use_compiled = can_compile if compiled is None else compiled
    if use_compiled:
        runs = [_simulate_compiled(problem, controller, x, int(max_steps), t0, record_every, progress)
                for x in np.atleast_2d(x0)]
    else:
        runs = _simulate_vectorized(problem, controller, np.atleast_2d(x0), int(max_steps), t0, record_every)
    return runs[0] if x0.ndim == 1 else runs


def _simulate_compiled(problem, policy: GreedyPolicy, x0, max_steps, t0, record_every, progress=False):
    vf = policy.value_function
    C, b = polytope_form(problem.G)
    Cv, bv = C, b
    if vf.beyond_grid == "zero":  # the interpolant's domain: G and the grid box
        eye = np.eye(problem.n)
        Cv, bv = np.vstack([C, eye, -eye]), np.concatenate([b, vf.grid.upper, -vf.grid.lower])
    t_start = time.perf_counter()
    block = max(record_every, (1 << 20) // record_every * record_every)
    bar = None
    if progress:
        from .progress import iteration_bar

        bar = iteration_bar(max_steps, desc="simulation", unit="step")
    parts_t, parts_x, parts_j = [], [], []
    x, done, exited = np.asarray(x0, dtype=np.float64), 0, False
    while True:
        n = min(block, max_steps - done)
        tau, exited, X, T, J = kernels.simulate_greedy(
            problem.jit_dynamics, x, t0 + done, problem.U.points, policy.order, problem.constant_yield,
            vf.values, vf.arrays, method_code(vf.method), C, b, Cv, bv, n, record_every, policy.tie_tol)
        if bar is not None:
            bar.update(int(tau))
        last = exited or done + tau >= max_steps
        keep = len(T) if last else len(T) - 1  # the block's final state opens the next block
        parts_t.append(T[:keep] + done)
        parts_x.append(X[:keep])
        parts_j.append(J[:keep])
        done += int(tau)
        x = X[-1].copy()
        if last:
            break
    if bar is not None:
        bar.close()
    T, X, J = np.concatenate(parts_t), np.concatenate(parts_x), np.concatenate(parts_j)
    U = np.full((len(J), problem.p), np.nan)
    U[J >= 0] = problem.U.points[J[J >= 0]]
    return Trajectory(T, X, U, done, bool(exited), float(problem.constant_yield * done),
                      time.perf_counter() - t_start)


def _simulate_vectorized(problem, controller, X0, max_steps, t0, record_every) -> list[Trajectory]:
    t_start = time.perf_counter()
    N, n = X0.shape
    x = X0.copy()
    alive = problem.in_G(x)
    tau = np.zeros(N, dtype=np.int64)
    total = np.zeros(N)
    recs_t, recs_x, recs_u = [[] for _ in range(N)], [[] for _ in range(N)], [[] for _ in range(N)]
    t = 0
    while t < max_steps and alive.any():
        idx = np.nonzero(alive)[0]
        tt = np.full(idx.size, t0 + t, dtype=np.int64)
        u = np.asarray(controller(x[idx], tt), dtype=float).reshape(idx.size, problem.p)
        if t % record_every == 0:
            for k, i in enumerate(idx):
                recs_t[i].append(t)
                recs_x[i].append(x[i].copy())
                recs_u[i].append(u[k])
        total[idx] += problem.yield_value(x[idx], u)
        x[idx] = problem.step(x[idx], u, tt)
        t += 1
        tau[idx] = t
        alive[idx] = problem.in_G(x[idx])
    out = []
    wall = time.perf_counter() - t_start
    for i in range(N):
        recs_t[i].append(int(tau[i]))
        recs_x[i].append(x[i].copy())
        recs_u[i].append(np.full(problem.p, np.nan))
        out.append(Trajectory(np.array(recs_t[i]), np.array(recs_x[i]), np.array(recs_u[i]), int(tau[i]),
                              bool(not alive[i]), float(total[i]), wall))
    return out


def exit_time(problem: Problem, controls, x0, t0: int = 0) -> int:
    """Exit time (2.2) of an open-loop control sequence (its length if G is never left)."""
    x = _check_x0(problem, x0)
    U = np.asarray(controls, dtype=float).reshape(-1, problem.p)
    for t, u in enumerate(U):
        if not problem.in_G(x):
            return t
        x = np.asarray(problem.step(x[None], u[None], np.array([t0 + t])))[0]
    return len(U)  # G left at step len(U), or not within the sequence (then a lower bound)


def delta_v_dis(value_at_x0: float, tau: int) -> float:
    """Delta V_dis(x) = F_dis(x) / tau(x, pi_dis), (2.74); close to 1 for a near-optimal solution."""
    if tau <= 0:
        return float("nan")
    return float(value_at_x0) / float(tau)
