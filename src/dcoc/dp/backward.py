"""Time-indexed DP by backward induction for time-varying problems f(x, u, t).

V_T = 0 and V_t(x) = max_u g(x, u) + F_{t+1}(f(x, u, t)) on a spatial grid, t = T-1, ..., 0, with F_{t+1} the
multilinear interpolant of V_{t+1} and 0 outside G, (2.56). With the horizon T above the optimum, V_0 is the value
function (2.4) of the discretized problem; it serves as a fine reference for the stationary solvers.
"""

from __future__ import annotations

import time

import numpy as np

from ..grid import Grid
from ..kernels import get_backend
from ..operator import StencilOperator
from ..problem import Problem
from ..validation import check_int
from .engine import Monitor, Passes, iterate
from .result import TimeIndexedResult
from .settings import RunOptions

__all__ = ["backward_induction", "TimeIndexedResult", "backward_layers"]


def backward_layers(horizon: int, backup_layer, options: RunOptions, desc: str):
    """Run ``backup_layer(t)`` for t = horizon - 1 .. 0 through the engine (progress, callback, Ctrl-C).
    Returns (status, message, layers done)."""
    horizon = check_int(horizon, "horizon", 1)
    layer = iter(range(horizon - 1, -1, -1))

    def step():
        backup_layer(next(layer))
        return 0.0, 0.0

    monitor = Monitor(options, horizon, 0, desc, unit="layer")
    return iterate(step, Passes(horizon, f"{horizon} layers"), n0=0, max_iter=horizon, monitor=monitor)


def backward_induction(problem: Problem, grid: Grid, horizon: int, *, progress: bool = False,
                       backend=None) -> TimeIndexedResult:
    """Backward pass over t = horizon-1 .. 0 of a time-varying problem on ``grid`` (time not a grid axis)."""
    if not problem.time_varying:
        raise ValueError("backward_induction needs a time-varying problem (time_varying=True)")
    kern = get_backend(backend)
    horizon = check_int(horizon, "horizon", 1)
    t0 = time.perf_counter()
    values = np.zeros((horizon + 1, grid.size))

    def backup_layer(t):
        op = StencilOperator(problem, grid, t=t)
        kern.backup(values[t + 1], values[t], 0, op.block, op.in_G)

    status, message, n = backward_layers(horizon, backup_layer, RunOptions(progress=progress), "backward DP")
    return TimeIndexedResult(problem=problem, grid=grid, values=values, horizon=int(horizon), status=status,
                             message=f"{message} of {grid.size} states", nit=n,
                             wall_time=time.perf_counter() - t0, settings={"horizon": int(horizon)})
