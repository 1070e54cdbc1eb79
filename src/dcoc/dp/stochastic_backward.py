"""Stochastic DP for time-varying problems by backward induction over time layers:
V_t(x, w) = max_u g + E[V_{t+1}(f_t(x, u, w), w') | w], V_T = 0 (a run still in G at T counts as leaving then).
Each layer is one Jacobi backup of (4.34) with k = 1 through the stochastic kernel."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..grid import Grid
from ..kernels.stochastic import MODE_CONSTANT, stochastic_sweep
from ..problem import StochasticProblem
from ..stochastic_operator import StochasticOperator

__all__ = ["stochastic_backward_induction", "TimeLayeredStochasticResult"]


@dataclass
class TimeLayeredStochasticResult:
    problem_at: Callable[[int], StochasticProblem]
    grid: Grid
    values: np.ndarray  # (T + 1, grid.size * |W|), values[T] = 0
    horizon: int
    wall_time: float

    def policy(self, t: int):
        """The greedy policy at time t (it looks ahead with V_{t+1})."""
        from ..stochastic_policy import StochasticGreedyPolicy

        t = min(int(t), self.horizon - 1)
        return StochasticGreedyPolicy(self.problem_at(t), self.grid, self.values[t + 1])

    def value(self, t: int) -> np.ndarray:
        return self.values[min(int(t), self.horizon)].reshape(*self.grid.shape, -1)


def stochastic_backward_induction(problem_at: Callable[[int], StochasticProblem], grid: Grid, horizon: int, *,
                                  progress: bool = False) -> TimeLayeredStochasticResult:
    """``problem_at(t)`` is the stochastic problem of time step t (its f is f_t)."""
    if int(horizon) != horizon or horizon < 1:
        raise ValueError(f"horizon must be a positive integer, got {horizon}")
    t0 = time.perf_counter()
    bar = None
    if progress:
        from ..progress import iteration_bar

        bar = iteration_bar(horizon, desc="backward layers")
    nW = None
    values = None
    for t in range(horizon - 1, -1, -1):
        op = StochasticOperator(problem_at(t), grid)
        if values is None:
            nW = op.table.shape[1]
            values = np.zeros((horizon + 1, grid.size * nW))
        active = np.repeat(op.in_G, nW)
        use_gy = op.gy is not None
        stochastic_sweep(values[t + 1], values[t], op.base, op.frac, op.prob, op.rows, op.table,
                         op.gy if use_gy else np.zeros((1, 1)), use_gy, op.gconst, op.offsets, active,
                         np.ones(active.size), MODE_CONSTANT, 0.0, 1.0, np.zeros(active.size))
        values[t][~active] = 0.0
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return TimeLayeredStochasticResult(problem_at, grid, values, int(horizon), time.perf_counter() - t0)
