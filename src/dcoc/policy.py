"""Greedy policies (2.7): pi(x) in argmax_u {g(x, u) + F(f(x, u))}, ties broken by the smallest ||u||_2
(Remark 2.2), then by the order of U."""

from __future__ import annotations

import numpy as np

from .interpolation import ValueFunction
from .io import read_solution, save_solution
from .problem import Problem

__all__ = ["GreedyPolicy", "TimeIndexedGreedyPolicy", "load_solution"]


def _greedy_index(Q: np.ndarray, order: np.ndarray, tie_tol: float) -> np.ndarray:
    """Index into U of the first control in ``order`` whose Q is within tie_tol of the best. Q: (N, M)."""
    Qo = Q[:, order]
    best = Qo.max(axis=1, keepdims=True)
    first = np.argmax(Qo >= best - tie_tol, axis=1)
    return order[first]


class GreedyPolicy:
    """The greedy policy of a value function; callable on states of shape (..., n)."""

    def __init__(self, problem: Problem, value_function: ValueFunction, tie_tol: float = 1e-9):
        if value_function.grid.ndim != problem.n:
            raise ValueError(f"the value function has dimension {value_function.grid.ndim}, "
                             f"the problem {problem.n}")
        if not (np.isfinite(tie_tol) and tie_tol >= 0):
            raise ValueError(f"tie_tol must be a finite number >= 0, got {tie_tol}")
        self.problem, self.value_function, self.tie_tol = problem, value_function, float(tie_tol)
        self.order = np.argsort(problem.U.norms, kind="stable")

    def q_values(self, x, t=None) -> np.ndarray:
        """g(x, u_j) + F(f(x, u_j)) for every control, shape (..., M)."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != self.problem.n:
            raise ValueError(f"x must have shape (..., {self.problem.n}), got {x.shape}")
        lead = x.shape[:-1]
        X = x.reshape(-1, self.problem.n)
        tt = None if t is None else np.broadcast_to(np.asarray(t, dtype=np.int64), lead).reshape(-1)
        Q = np.empty((X.shape[0], len(self.problem.U)))
        for j, u in enumerate(self.problem.U.points):
            Uj = np.broadcast_to(u, (X.shape[0], self.problem.p))
            Y = self.problem.step(X, Uj, tt)
            Q[:, j] = self.problem.yield_value(X, Uj) + self._F(Y, tt)
        return Q.reshape(*lead, -1)

    def _F(self, Y, t):
        return self.value_function(Y)

    def control_index(self, x, t=None) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        Q = self.q_values(x, t).reshape(-1, len(self.problem.U))
        return _greedy_index(Q, self.order, self.tie_tol).reshape(x.shape[:-1])

    def __call__(self, x, t=None) -> np.ndarray:
        return self.problem.U.points[self.control_index(x, t)]

    @property
    def compiled(self) -> bool:
        """Whether closed-loop simulation can run the compiled step loop for this policy."""
        from .sets import Box, Polytope

        p = self.problem
        return (p.jit_dynamics is not None and isinstance(p.G, (Box, Polytope)) and p.constant_yield is not None)

    def save(self, path) -> None:
        save_solution(path, self.problem, self.value_function.grid, self.value_function.values,
                      meta={"method": self.value_function.method, "tie_tol": self.tie_tol,
                            "beyond_grid": self.value_function.beyond_grid})


def load_solution(path, problem: Problem | None = None, method: str = "linear"):
    """Load a saved solution. With ``problem``: check it was solved for this problem and return its greedy policy
    (a :class:`dcoc.StochasticGreedyPolicy` for a stochastic problem).
    Without: return (grid, values, header)."""
    from .problem import StochasticProblem

    if isinstance(problem, StochasticProblem):
        from .stochastic_policy import StochasticGreedyPolicy

        return StochasticGreedyPolicy.load(path, problem)
    grid, values, header = read_solution(path)
    if problem is None:
        return grid, values, header
    meta = header.get("meta", {})
    if meta.get("kind") == "stochastic":
        raise ValueError(f"{path} holds a stochastic value function V(x, w); pass its StochasticProblem")
    grid, values, header = read_solution(path, problem)
    vf = ValueFunction(grid, values, problem.G, meta.get("method", method), meta.get("beyond_grid", "clamp"))
    return GreedyPolicy(problem, vf, tie_tol=meta.get("tie_tol", 1e-9))


class TimeIndexedGreedyPolicy(GreedyPolicy):
    """Greedy policy of a time-indexed value: u_t = argmax_u g + F_{t+1}(f(x, u, t))."""

    def __init__(self, result, method: str = "linear", tie_tol: float = 1e-9):
        super().__init__(result.problem, result.value_function(0, method), tie_tol)
        self.result, self.method = result, method

    def _F(self, Y, t):
        if t is None:
            raise ValueError("a time-indexed policy needs t")
        out = np.zeros(Y.shape[0])
        for tv in np.unique(t):
            m = t == tv
            out[m] = self.result.value_function(int(tv) + 1, self.method)(Y[m])
        return out

    @property
    def compiled(self) -> bool:
        return False
