"""Time-indexed DP by backward induction for time-varying problems f(x, u, t).

V_T = 0 and V_t(x) = max_u g(x, u) + F_{t+1}(f(x, u, t)) on a spatial grid, t = T-1, ..., 0, with F_{t+1} the
multilinear interpolant of V_{t+1} and 0 outside G, (2.56). With the horizon T above the optimum, V_0 is the value
function (2.4) of the discretized problem; it serves as a fine reference for the stationary solvers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import kernels
from ..grid import Grid
from ..interpolation import ValueFunction
from ..operator import StencilOperator
from ..policy import TimeIndexedGreedyPolicy
from ..problem import Problem

__all__ = ["backward_induction", "TimeIndexedResult"]


@dataclass
class TimeIndexedResult:
    problem: Problem
    grid: Grid
    values: np.ndarray  # (T + 1, size): V_0 .. V_T
    horizon: int
    wall_time: float
    status: str = "done"
    message: str = ""

    def value_function(self, t: int, method: str = "linear") -> ValueFunction:
        return ValueFunction(self.grid, self.values[min(t, self.horizon)], self.problem.G, method)

    def policy(self, method: str = "linear", tie_tol: float = 1e-9):
        """Greedy time-varying policy: u_t = argmax_u g + F_{t+1}(f(x, u, t))."""
        return TimeIndexedGreedyPolicy(self, method=method, tie_tol=tie_tol)


def backward_induction(problem: Problem, grid: Grid, horizon: int, *, progress: bool = False) -> TimeIndexedResult:
    """Backward pass over t = horizon-1 .. 0 of a time-varying problem on ``grid`` (time not a grid axis)."""
    if not problem.time_varying:
        raise ValueError("backward_induction needs a time-varying problem (time_varying=True)")
    if int(horizon) != horizon or horizon < 1:
        raise ValueError(f"horizon must be a positive integer, got {horizon}")
    horizon = int(horizon)
    t0 = time.perf_counter()
    values = np.zeros((horizon + 1, grid.size))
    bar = None
    if progress:
        from ..progress import iteration_bar

        bar = iteration_bar(horizon, desc="backward DP", unit="layer")
    for t in range(horizon - 1, -1, -1):
        op = StencilOperator(problem, grid, t=t)
        kernels.backup(values[t + 1], values[t], 0, op.block, op.in_G)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return TimeIndexedResult(problem, grid, values, horizon, time.perf_counter() - t0,
                             message=f"{horizon} layers of {grid.size} states")
