"""Results of the grid-DP solvers, all on the contract of :class:`dcoc.result.SolveResult`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..grid import Grid
from ..interpolation import ValueFunction
from ..io import save_solution
from ..policy import GreedyPolicy, StochasticGreedyPolicy, TimeIndexedGreedyPolicy
from ..problem import Problem
from ..result import SolveResult

__all__ = ["GridResult", "VIResult", "StochasticVIResult", "TimeIndexedResult", "TimeLayeredStochasticResult"]


@dataclass(kw_only=True, repr=False)
class GridResult(SolveResult):
    """Values on a grid with their per-sweep history. ``nit`` counts the sweeps (or passes) performed, the last one
    included; ``max_error[i]`` is max |e| of sweep i + 1 and ``delta_v[i]`` the signed Delta V of (2.68) that sweep
    made. ``info`` holds what the solver found out besides the values (operator kind, trajectory lengths, ...)."""

    problem: Problem
    grid: Grid
    values: np.ndarray
    max_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    delta_v: np.ndarray = field(default_factory=lambda: np.zeros(0))
    gains: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        return self.nit

    def _extra_repr(self) -> str:
        return f"max_error={self.max_error[-1] if self.max_error.size else float('nan'):.3g}"


@dataclass(kw_only=True, repr=False)
class VIResult(GridResult):
    """Values V(x) of a deterministic problem (:func:`dcoc.value_iteration`, base-trajectory VI, the layer pass)."""

    @property
    def value(self) -> np.ndarray:
        """The value on the grid, shaped like the grid."""
        return self.values.reshape(self.grid.shape)

    def value_function(self, method: str = "linear") -> ValueFunction:
        return ValueFunction(self.grid, self.values, self.problem.G, method,
                             self.settings.get("beyond_grid", "clamp"))

    def policy(self, method: str = "linear", tie_tol: float = 1e-9) -> GreedyPolicy:
        """The greedy policy (2.7) for these values."""
        return GreedyPolicy(self.problem, self.value_function(method), tie_tol=tie_tol)

    def save(self, path) -> None:
        save_solution(path, self.problem, self.grid, self.values, meta={
            "solver": self.info.get("solver", "value_iteration"), "status": self.status.value,
            "iterations": self.nit, "beyond_grid": self.settings.get("beyond_grid", "clamp"),
            "settings": self.settings})


@dataclass(kw_only=True, repr=False)
class StochasticVIResult(GridResult):
    """Values V(x, w) on the grid times W (flat index s |W| + w)."""

    @property
    def value(self) -> np.ndarray:
        """Shape grid.shape + (|W|,)."""
        return self.values.reshape(*self.grid.shape, len(self.problem.disturbance))

    def policy(self, tie_tol: float = 1e-9) -> StochasticGreedyPolicy:
        """The greedy policy pi(x, w) of (4.21) / (4.61)."""
        return StochasticGreedyPolicy(self.problem, self.grid, self.values, tie_tol=tie_tol,
                                      beyond_grid=self.settings.get("beyond_grid", "clamp"))

    def save(self, path) -> None:
        self.policy().save(path)


@dataclass(kw_only=True, repr=False)
class TimeIndexedResult(SolveResult):
    """V_0 .. V_T of a time-varying problem by backward induction (``values`` (T + 1, grid.size))."""

    problem: Problem
    grid: Grid
    values: np.ndarray
    horizon: int

    def value_function(self, t: int, method: str = "linear") -> ValueFunction:
        return ValueFunction(self.grid, self.values[min(t, self.horizon)], self.problem.G, method)

    def policy(self, method: str = "linear", tie_tol: float = 1e-9) -> TimeIndexedGreedyPolicy:
        """Greedy time-varying policy: u_t = argmax_u g + F_{t+1}(f(x, u, t))."""
        return TimeIndexedGreedyPolicy(self, method=method, tie_tol=tie_tol)


@dataclass(kw_only=True, repr=False)
class TimeLayeredStochasticResult(SolveResult):
    """V_t(x, w), t = 0 .. T, of time-varying stochastic problems (``values`` (T + 1, grid.size |W|))."""

    problem_at: Callable[[int], Problem]
    grid: Grid
    values: np.ndarray
    horizon: int

    def policy(self, t: int) -> StochasticGreedyPolicy:
        """The greedy policy at time t (it looks ahead with V_{t+1})."""
        t = min(int(t), self.horizon - 1)
        return StochasticGreedyPolicy(self.problem_at(t), self.grid, self.values[t + 1])

    def value(self, t: int) -> np.ndarray:
        return self.values[min(int(t), self.horizon)].reshape(*self.grid.shape, -1)
