"""Result objects of the DP solvers, in the manner of scipy.optimize.OptimizeResult."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..grid import Grid
from ..interpolation import ValueFunction
from ..io import save_solution
from ..policy import GreedyPolicy
from ..problem import Problem

STATUSES = ("converged", "max_iter", "diverged", "interrupted")


@dataclass
class IterationRecord:
    """What every iterative DP solve returns: the values, status and message, and the per-sweep history."""

    problem: Problem
    grid: Grid
    values: np.ndarray
    status: str
    message: str
    iterations: int
    max_error: np.ndarray
    delta_v: np.ndarray
    wall_time: float

    @property
    def success(self) -> bool:
        return self.status == "converged"


@dataclass
class VIResult(IterationRecord):
    """What a value-iteration solve returns.

    status: 'converged' (max |e_n| <= eps, (2.67)), 'max_iter', 'diverged' (non-finite or growing errors) or
    'interrupted' (Ctrl-C; the last completed iterate is kept). ``iterations`` counts the sweeps performed,
    the last one included (the one whose max |e_n| passed the test). ``max_error[i]`` is max |e| of (2.24) over the
    grid in sweep i + 1 and ``delta_v[i]`` the signed Delta V of (2.68) that sweep made."""

    gains: np.ndarray | None = None
    settings: dict = field(default_factory=dict)

    @property
    def value(self) -> np.ndarray:
        """The value on the grid, shaped like the grid."""
        return self.values.reshape(self.grid.shape)

    def value_function(self, method: str = "linear") -> ValueFunction:
        return ValueFunction(self.grid, self.values, self.problem.G, method,
                             self.settings.get("beyond_grid", "clamp"))

    def policy(self, method: str = "linear", tie_tol: float = 1e-9):
        """The greedy policy (2.7) for these values."""
        return GreedyPolicy(self.problem, self.value_function(method), tie_tol=tie_tol)

    def save(self, path) -> None:
        save_solution(path, self.problem, self.grid, self.values, meta={
            "solver": "value_iteration", "status": self.status, "iterations": self.iterations,
            "beyond_grid": self.settings.get("beyond_grid", "clamp"), "settings": self.settings})

    def __repr__(self) -> str:
        return (f"VIResult(status={self.status!r}, iterations={self.iterations}, "
                f"max_error={self.max_error[-1] if self.max_error.size else float('nan'):.3g}, "
                f"wall_time={self.wall_time:.2f}s)\n  message: {self.message}")
