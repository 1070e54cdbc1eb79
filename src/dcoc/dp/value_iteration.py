"""Grid value iteration for deterministic DCOC, Section 2.3.

One solver, three iterations (the gain rule of :class:`dcoc.dp.GainRule`):

- conventional VI: ``gain=1`` (the k = 1 case of (2.25));
- proportional feedback VI (2.24)-(2.25): a constant gain k;
- adaptive proportional feedback VI (2.37): per-state gains k_n(x), k_{n+1} = k_n + delta e_n, optionally
  clipped to ``gain_bounds`` (and damped as (4.49) with ``damping``).

Two sweep orders: ``"jacobi"`` (every state from the previous iterate; parallel) and ``"inplace"``
(Gauss-Seidel in lexicographic state order, the first grid axis slowest).

Initial values: a constant, an array, or ``"exit-sets"``, the convention of Section 2.6.1.1: V0 = 2 on H
(2.26) and V = max_u g (= 1 for time maximization) on K0 (2.27), held there for all n.
"""

from __future__ import annotations

import time

import numpy as np

from ..grid import Grid
from ..operator import build_operator
from ..problem import Problem
from .engine import operator_iteration
from .result import VIResult
from .settings import RunOptions, VISettings, prepare_run

__all__ = ["value_iteration"]


def _initial_values(initial, grid: Grid, op, problem: Problem):
    """V0 on the grid (0 outside G) and the mask of states held fixed besides those outside G."""
    in_g = op.in_G
    if isinstance(initial, str):  # 'exit-sets'
        k0 = op.exits_all
        V = np.where(in_g, 2.0, 0.0)
        if k0.any():
            V[k0] = _max_yield(problem, grid, k0)
        return V, k0.copy()
    arr = np.asarray(initial, dtype=float)
    if arr.ndim == 0:
        return np.where(in_g, float(arr), 0.0), np.zeros(grid.size, dtype=bool)
    if arr.shape not in (grid.shape, (grid.size,)):
        raise ValueError(f"initial must be a number, 'exit-sets' or an array of the grid's shape {grid.shape}, "
                         f"got an array of shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError("initial contains NaN or inf")
    return np.where(in_g, arr.reshape(-1), 0.0), np.zeros(grid.size, dtype=bool)


def _max_yield(problem: Problem, grid: Grid, mask: np.ndarray) -> np.ndarray:
    if problem.constant_yield is not None:
        return np.full(int(mask.sum()), problem.constant_yield)
    pts = grid.points()[mask]
    return np.max([problem.yield_value(pts, np.broadcast_to(u, (len(pts), problem.p)))
                   for u in problem.U.points], axis=0)


def check_problem_grid(problem, grid, cls, solver: str) -> None:
    """The TypeErrors / ValueErrors every grid solver raises for a wrong problem or grid."""
    if not isinstance(problem, cls):
        raise TypeError(f"problem must be a dcoc.{cls.__name__}, got {type(problem).__name__}")
    if not isinstance(grid, Grid):
        raise TypeError(f"grid must be a dcoc.Grid, got {type(grid).__name__}")
    if grid.ndim != problem.n:
        raise ValueError(f"grid has {grid.ndim} axes but the problem's state has dimension {problem.n}")
    if getattr(problem, "time_varying", False):
        raise ValueError(f"{solver} needs a time-invariant problem; for f(x, u, t) use backward_induction")


def value_iteration(problem: Problem, grid: Grid, settings: VISettings | None = None, *, operator="auto",
                    memory_limit: int | None = None, options: RunOptions | None = None, progress: bool = False,
                    callback=None, checkpoint=None, checkpoint_every: float = 60.0, resume: bool = False,
                    threads: int | None = None, **overrides) -> VIResult:
    """Solve a DCOC problem on a grid by (adaptive) proportional feedback value iteration, (2.24)-(2.25), (2.37).

    settings : :class:`dcoc.dp.VISettings` (gain, learning_rate, damping, gain_bounds, sweep, eps, max_iter,
        initial, hold_k0, divergence_threshold, beyond_grid, backend); any of its fields may also be given as a
        keyword, overriding it (``value_iteration(problem, grid, gain=1.5, eps=0.1)``).
    operator : 'auto', 'stencil', 'matrix-free', 'sharded' (held by the workers of a Dask cluster,
        :class:`dcoc.parallel.ShardedOperator`), or a prebuilt operator of this problem and grid (it brings its own
        ``beyond_grid``); ``memory_limit`` (bytes) decides 'auto' (default half the free memory).
    options, or progress, callback, checkpoint, checkpoint_every, resume, threads : the run options
        (:class:`dcoc.dp.RunOptions`); they do not change the answer.

    Returns a :class:`dcoc.dp.VIResult`: status 'converged' (max |e_n| <= eps, (2.67)), 'max_iter', 'diverged' or
    'interrupted' (Ctrl-C; the last completed iterate is kept).
    """
    check_problem_grid(problem, grid, Problem, "value_iteration")
    settings, options, backend = prepare_run(VISettings, settings, overrides, "value_iteration", options, dict(
        progress=progress, callback=callback, checkpoint=checkpoint, checkpoint_every=checkpoint_every,
        resume=resume, threads=threads))
    t_start = time.perf_counter()
    if isinstance(operator, str):
        op, op_msg = build_operator(problem, grid, operator, memory_limit=memory_limit,
                                    beyond_grid=settings.beyond_grid)
    else:
        op, op_msg = operator, f"prebuilt {operator.kind} operator"
        if op.grid is not grid and op.grid != grid:
            raise ValueError("the prebuilt operator was built on another grid")
        if op.problem is not problem:
            raise ValueError("the prebuilt operator was built for another problem")
        if op.beyond_grid != settings.beyond_grid:
            from dataclasses import replace

            settings = replace(settings, beyond_grid=op.beyond_grid)
    V, held = _initial_values(settings.initial, grid, op, problem)
    if not settings.holds_k0:
        held[:] = False
    active = op.in_G & ~held
    meta = {"solver": "value_iteration", "problem": problem.name, "grid_shape": list(grid.shape),
            "fingerprint": problem.fingerprint() if options.checkpoint is not None else None}
    V, gain, status, message, n, errs, dvs = operator_iteration(
        op, V, active, settings, options, backend=backend, meta=meta,
        desc=f"VI {settings.gain_rule().describe()}")
    record = settings.record()
    return VIResult(problem=problem, grid=grid, values=V, status=status, message=f"{message}; {op_msg}", nit=n,
                    max_error=errs, delta_v=dvs, wall_time=time.perf_counter() - t_start,
                    gains=gain.K.copy() if settings.gain_rule().adaptive else None, settings=record,
                    info={"solver": "value_iteration", "operator": op.kind, "grid_shape": list(grid.shape),
                          "problem": problem.name})
