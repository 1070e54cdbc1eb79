"""Stochastic DP for time-varying problems by backward induction over time layers:
V_t(x, w) = max_u g + E[V_{t+1}(f_t(x, u, w), w') | w], V_T = 0 (a run still in G at T counts as leaving then).
Each layer is one Jacobi backup of (4.34) with k = 1 through the backend's stochastic sweep."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from ..grid import Grid
from ..kernels import GainState, get_backend
from ..problem import StochasticProblem
from ..stochastic_operator import StochasticOperator
from ..validation import check_int
from .backward import backward_layers
from .result import TimeLayeredStochasticResult
from .settings import RunOptions

__all__ = ["stochastic_backward_induction", "TimeLayeredStochasticResult"]


def stochastic_backward_induction(problem_at: Callable[[int], StochasticProblem], grid: Grid, horizon: int, *,
                                  progress: bool = False, backend=None) -> TimeLayeredStochasticResult:
    """``problem_at(t)`` is the stochastic problem of time step t (its f is f_t)."""
    kern = get_backend(backend)
    horizon = check_int(horizon, "horizon", 1)
    t0 = time.perf_counter()
    store = {}

    def backup_layer(t):
        op = StochasticOperator(problem_at(t), grid)
        active = op.value_in_G
        if "values" not in store:
            store["values"] = np.zeros((int(horizon) + 1, active.size))
        values = store["values"]
        op.sweep(kern, values[t + 1], values[t], active, GainState.unit())
        values[t][~active] = 0.0

    status, message, n = backward_layers(horizon, backup_layer, RunOptions(progress=progress), "backward layers")
    return TimeLayeredStochasticResult(problem_at=problem_at, grid=grid, values=store.get("values"),
                                       horizon=int(horizon), status=status, message=message, nit=n,
                                       wall_time=time.perf_counter() - t0, settings={"horizon": int(horizon)})
