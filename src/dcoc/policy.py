"""Greedy policies, the one home of all of them: pi(x) in argmax_u {g(x, u) + F(f(x, u))} (2.7), its time-indexed
form, and pi(x, w) of (4.21) / (4.61) for stochastic and hybrid problems; ties broken by the smallest ||u||_2
(Remark 2.2), then by the order of U.

Every policy is a controller of :mod:`dcoc.closed_loop`: ``reset(x0, w0, t0)`` and ``u = policy(x, t, w=None)`` on
batches. A greedy policy of a problem with compiled dynamics, a Box or Polytope G and a constant yield declares a
compiled closed loop (``fast_loop``), which the closed-loop engine uses when it is there."""

from __future__ import annotations

import numpy as np

from .grid import Grid
from .interpolation import ValueFunction, check_beyond_grid, locate
from .io import read_solution, save_solution
from .kernels import corner_offsets
from .problem import Problem, StochasticProblem

__all__ = ["GreedyPolicy", "TimeIndexedGreedyPolicy", "StochasticGreedyPolicy", "ApproximatePolicy",
           "StochasticApproximatePolicy", "load_solution"]


def _greedy_rule(policy, problem, tie_tol) -> None:
    """What every greedy policy keeps for its argmax: the problem, tie_tol (checked) and the tie-break order of U
    (Remark 2.2: smallest ||u||_2 first, then the order of U)."""
    if not (np.isfinite(tie_tol) and tie_tol >= 0):
        raise ValueError(f"tie_tol must be a finite number >= 0, got {tie_tol}")
    policy.problem, policy.tie_tol = problem, float(tie_tol)
    policy.order = np.argsort(problem.U.norms, kind="stable")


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
        _greedy_rule(self, problem, tie_tol)
        self.value_function = value_function

    def q_values(self, x, t=None) -> np.ndarray:
        """g(x, u_j) + F(f(x, u_j)) for every control, shape (..., M)."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != self.problem.n:
            raise ValueError(f"x must have shape (..., {self.problem.n}), got {x.shape}")
        lead = x.shape[:-1]
        X = x.reshape(-1, self.problem.n)
        tt = None if t is None else np.broadcast_to(np.asarray(t, dtype=np.int64), lead).reshape(-1)
        N, M = X.shape[0], len(self.problem.U)
        XX = np.repeat(X, M, axis=0)  # all (state, control) pairs at once: row i M + j
        UU = np.tile(self.problem.U.points, (N, 1))
        Y = self.problem.step(XX, UU, None if tt is None else np.repeat(tt, M))
        Q = (self.problem.yield_value(XX, UU) + self._F(Y, None if tt is None else np.repeat(tt, M))).reshape(N, M)
        return Q.reshape(*lead, -1)

    def _F(self, Y, t):
        return self.value_function(Y)

    def control_index(self, x, t=None) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        Q = self.q_values(x, t).reshape(-1, len(self.problem.U))
        return _greedy_index(Q, self.order, self.tie_tol).reshape(x.shape[:-1])

    def reset(self, x0=None, w0=None, t0: int = 0) -> None:
        """A greedy policy keeps no state between steps."""

    def __call__(self, x, t=None, w=None) -> np.ndarray:
        return self.problem.U.points[self.control_index(x, t)]

    @property
    def compiled(self) -> bool:
        """Whether closed-loop simulation can run the compiled step loop for this policy."""
        from .sets import Box, Polytope

        p = self.problem
        return (p.jit_dynamics is not None and isinstance(p.G, (Box, Polytope)) and p.constant_yield is not None)

    def fast_loop(self, problem, x0, max_steps: int, t0: int, record_every: int, progress: bool):
        """The compiled closed loop of this policy on its own problem (None where it has none)."""
        if not self.compiled or problem is not self.problem:
            return None
        from .closed_loop import compiled_greedy_run

        return compiled_greedy_run(self, x0, max_steps, t0, record_every, progress)

    def save(self, path) -> None:
        save_solution(path, self.problem, self.value_function.grid, self.value_function.values,
                      meta={"method": self.value_function.method, "tie_tol": self.tie_tol,
                            "beyond_grid": self.value_function.beyond_grid})


def load_solution(path, problem: Problem | None = None, method: str = "linear"):
    """Load a saved solution. With ``problem``: check it was solved for this problem and return its greedy policy
    (a :class:`dcoc.StochasticGreedyPolicy` for a stochastic problem; an :class:`ApproximatePolicy` or
    :class:`StochasticApproximatePolicy` for a saved ADP solution).
    Without: return (grid, values, header)."""
    from .io import APPROX_FORMAT, file_format

    if problem is not None and file_format(path) == APPROX_FORMAT:
        cls = StochasticApproximatePolicy if isinstance(problem, StochasticProblem) else ApproximatePolicy
        return cls.load(path, problem)
    if isinstance(problem, StochasticProblem):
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


def _rows_kernel():
    """The default backend's ``interpolate_rows`` (the NumPy reference where a user backend has none)."""
    from .kernels import get_backend
    from .kernels.reference import ReferenceBackend

    return getattr(get_backend(None), "interpolate_rows", None) or ReferenceBackend.interpolate_rows


class StochasticGreedyPolicy:
    """The greedy policy of a stochastic value function V(x, w) on a grid times W: (4.21), or (4.61) for hybrid
    problems: argmax_u g(x, u) + sum_p P_theta(p | nn(x), nn(u), w) sum_w' P_W(w' | w, x, p) F(f(x, u, w, p), w'),
    F the multilinear interpolant of V(., w') in G and 0 outside. Callable as ``policy(x, t, w)`` with states
    x (..., n) and disturbance indices w (...); t is not used."""

    def __init__(self, problem: StochasticProblem, grid: Grid, values, tie_tol: float = 1e-9,
                 beyond_grid: str = "clamp"):
        if not isinstance(problem, StochasticProblem):
            raise TypeError(f"problem must be a dcoc.StochasticProblem, got {type(problem).__name__}")
        nW = len(problem.disturbance)
        values = np.asarray(values, dtype=float)
        if values.size != grid.size * nW:
            raise ValueError(f"values must hold grid.size x |W| = {grid.size} x {nW} entries, got {values.size}")
        _greedy_rule(self, problem, tie_tol)
        self.grid = grid
        self.values = np.ascontiguousarray(values.reshape(grid.size, nW))
        self.beyond_grid = check_beyond_grid(beyond_grid)
        self.offsets = corner_offsets(grid.strides, grid.shape)
        self._interpolate_rows = None  # the kernel, looked up at the first call (30 us a lookup, 0.2 ms a small call)

    def __getstate__(self):
        # the looked-up kernel stays behind: inside use_cluster it is the Dask backend's, which holds the client
        return {**self.__dict__, "_interpolate_rows": None}

    def value(self, x, w_values_rows=None) -> np.ndarray:
        """F(x, w') for every w': shape (N, |W|), 0 outside G."""
        X = np.atleast_2d(np.asarray(x, dtype=float))
        out = np.zeros((X.shape[0], self.values.shape[1]))
        inside = self.problem.in_G(X)
        if self.beyond_grid == "zero":
            inside &= np.all((X >= self.grid.lower) & (X <= self.grid.upper), axis=1)
        if inside.any():
            base, frac = locate(self.grid, X[inside])
            if self._interpolate_rows is None:
                self._interpolate_rows = _rows_kernel()
            out[inside] = self._interpolate_rows(self.values, base, frac, self.offsets)
        return out

    def q_values(self, x, w) -> np.ndarray:
        """The maximand of (4.21) / (4.61) for every control, shape (N, M)."""
        p = self.problem
        X = np.atleast_2d(np.asarray(x, dtype=float))
        if X.shape[-1] != p.n:
            raise ValueError(f"x must have shape (..., {p.n}), got {np.shape(x)}")
        W = np.broadcast_to(np.asarray(w, dtype=np.int64), X.shape[:-1]).reshape(-1)
        X = X.reshape(-1, p.n)
        if W.size and (W.min() < 0 or W.max() >= len(p.disturbance)):
            raise ValueError(f"w must be disturbance indices in 0 .. {len(p.disturbance) - 1}")
        table = p.transition_table
        N, M = X.shape[0], len(p.U)
        XX = np.repeat(X, M, axis=0)  # all (state, control) pairs at once: row i M + j
        UU = np.tile(p.U.points, (N, 1))
        WW = np.repeat(W, M)
        pr = p.mode_probabilities(XX, UU, WW)
        Q = np.asarray(p.yield_value(XX, UU), dtype=float).copy()
        for m in range(p.n_modes):
            live = np.nonzero(pr[:, m] > 0)[0]
            if live.size == 0:
                continue
            Y = p.successors(XX[live], UU[live], WW[live], m)
            rows = p.transition_rows(XX[live], WW[live], m)
            Q[live] += pr[live, m] * np.einsum("nw,nw->n", self.value(Y), table[rows])
        return Q.reshape(N, M)

    def control_index(self, x, w) -> np.ndarray:
        return _greedy_index(self.q_values(x, w), self.order, self.tie_tol)

    def reset(self, x0=None, w0=None, t0: int = 0) -> None:
        """A greedy policy keeps no state between steps."""

    def __call__(self, x, t=None, w=None) -> np.ndarray:
        if w is None:
            raise TypeError("a stochastic policy needs the disturbance index: call it as policy(x, t, w=w)")
        return self.problem.U.points[self.control_index(x, w)]

    def save(self, path) -> None:
        save_solution(path, self.problem, self.grid, self.values, meta={
            "kind": "stochastic", "tie_tol": self.tie_tol, "beyond_grid": self.beyond_grid,
            "n_disturbances": self.values.shape[1]})

    @classmethod
    def load(cls, path, problem: StochasticProblem) -> "StochasticGreedyPolicy":
        grid, values, header = read_solution(path, problem)
        meta = header.get("meta", {})
        if meta.get("kind") != "stochastic":
            raise ValueError(f"{path} holds a deterministic value function; load it with dcoc.load_solution")
        return cls(problem, grid, values, meta.get("tie_tol", 1e-9), meta.get("beyond_grid", "clamp"))


def _domain(box, n: int):
    """(lower, upper) arrays of length n, or None."""
    if box is None:
        return None
    lower, upper = (np.asarray(v, dtype=float).reshape(-1) for v in box)
    if lower.shape != (n,) or upper.shape != (n,) or np.any(lower > upper):
        raise ValueError(f"box must be (lower, upper) of length {n} with lower <= upper")
    return lower, upper


def _inside(problem, X, box) -> np.ndarray:
    """In G, and in ``box`` where one is given (V~ = 0 beyond it, as beyond_grid='zero' for grids)."""
    inside = problem.in_G(X)
    if box is not None:
        inside &= np.all((X >= box[0]) & (X <= box[1]), axis=1)
    return inside


class _SavedApproximation:
    """Saving and loading of the approximate policies: the approximator, tie_tol and the training box."""

    def save(self, path, meta: dict | None = None) -> None:
        """Save V~ (its approximator, tie_tol and box) with ``meta`` beside; loaded by :func:`load_solution`."""
        from .io import save_approximate

        kind = {"kind": "stochastic"} if isinstance(self.problem, StochasticProblem) else {}
        box = None if self.box is None else [self.box[0].tolist(), self.box[1].tolist()]
        save_approximate(path, self.problem, self.approximator,
                         meta={**(meta or {}), **kind, "tie_tol": self.tie_tol, "box": box})

    @classmethod
    def load(cls, path, problem: Problem):
        """The policy saved in ``path`` for ``problem`` (refused for another problem, or the other kind)."""
        from .io import read_approximate

        approximator, header = read_approximate(path, problem)
        meta = header["meta"]
        stochastic = meta.get("kind") == "stochastic"
        if stochastic and not issubclass(cls, StochasticGreedyPolicy):
            raise ValueError(f"{path} holds a stochastic value function V(x, w); pass its StochasticProblem")
        if not stochastic and issubclass(cls, StochasticGreedyPolicy):
            raise ValueError(f"{path} holds a deterministic value function; load it with its Problem")
        return cls(problem, approximator, meta.get("tie_tol", 1e-9), meta.get("box"))


class ApproximatePolicy(_SavedApproximation, GreedyPolicy):
    """The greedy policy (2.40) of an approximate value function: argmax_u {g(x, u) + V~(f(x, u))} with V~ the
    fitted approximator in G and 0 outside (2.38); with ``box`` = (lower, upper) also 0 outside that box (the
    training set's, :class:`dcoc.dp.ADPSettings` ``beyond_training='zero'``). Simulated and Monte-Carlo-evaluated
    like every policy."""

    def __init__(self, problem: Problem, approximator, tie_tol: float = 1e-9, box=None):
        _greedy_rule(self, problem, tie_tol)
        self.approximator, self.box = approximator, _domain(box, problem.n)

    def value(self, Y) -> np.ndarray:
        """V~ at the states Y (N, n): the approximator in G (and the box), 0 outside (2.38)."""
        Y = np.atleast_2d(np.asarray(Y, dtype=float))
        out = np.zeros(Y.shape[0])
        inside = _inside(self.problem, Y, self.box)
        if inside.any():
            out[inside] = self.approximator.predict(Y[inside])
        return out

    def _F(self, Y, t):
        return self.value(Y)

    @property
    def compiled(self) -> bool:
        """Whether the compiled closed loop runs this policy: compiled dynamics, a Box or Polytope G, a constant
        yield (as for the grid policies) and an approximator with a ``compiled_form`` (Kriging)."""
        form = getattr(self.approximator, "compiled_form", None)
        return super().compiled and form is not None and form() is not None

    def fast_loop(self, problem, x0, max_steps: int, t0: int, record_every: int, progress: bool):
        if not self.compiled or problem is not self.problem:
            return None
        from .closed_loop import compiled_kriging_run

        return compiled_kriging_run(self, x0, max_steps, t0, record_every, progress)


class StochasticApproximatePolicy(_SavedApproximation, StochasticGreedyPolicy):
    """The greedy policy (4.61) of an approximate V~(x, w) (Section 4.5.3): the approximator's inputs are the state
    and the disturbance's value, [x, w] (n + n_w inputs); 0 outside G."""

    def __init__(self, problem: StochasticProblem, approximator, tie_tol: float = 1e-9, box=None):
        if not isinstance(problem, StochasticProblem):
            raise TypeError(f"problem must be a dcoc.StochasticProblem, got {type(problem).__name__}")
        _greedy_rule(self, problem, tie_tol)
        self.approximator, self.box = approximator, _domain(box, problem.n)
        self.w_values = np.asarray(problem.disturbance.values, dtype=float).reshape(len(problem.disturbance), -1)

    def features(self, X, w_index) -> np.ndarray:
        """[x, w] rows for states X (N, n) and disturbance indices (N,)."""
        return np.hstack([np.atleast_2d(X), self.w_values[np.asarray(w_index, dtype=np.int64)]])

    def value(self, x, w_values_rows=None) -> np.ndarray:
        """V~(x, w') for every w': shape (N, |W|), 0 outside G."""
        X = np.atleast_2d(np.asarray(x, dtype=float))
        nW = self.w_values.shape[0]
        out = np.zeros((X.shape[0], nW))
        inside = np.nonzero(_inside(self.problem, X, self.box))[0]
        if inside.size:
            Xi = np.repeat(X[inside], nW, axis=0)
            Wi = np.tile(np.arange(nW), inside.size)
            out[inside] = self.approximator.predict(self.features(Xi, Wi)).reshape(inside.size, nW)
        return out
