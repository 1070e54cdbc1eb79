"""Monte-Carlo closed-loop evaluation of stochastic DCOC policies: the first exit time (4.4) of many independent
runs, its mean (4.6) with a confidence interval, sample trajectories, and censoring at a time cap.

Reproducibility: run i draws its random numbers from its own stream, ``SeedSequence(seed).spawn(runs)[i]``, so its
path depends only on (seed, i), not on how many runs are made beside it. Each step uses two uniforms per run: one
for the mode theta_t (4.59) (unused without modes), one for the next disturbance w_{t+1} ~ P_W(. | w_t, x_t, theta_t).
The runs are advanced together, vectorized over the runs still in G.

A run still in G after ``max_steps`` is censored: its exit time is only known to be > max_steps. Censored runs are
counted and reported; the mean over all runs with min(tau, max_steps) is then a lower bound and says so.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .disturbances import _sample_rows
from .problem import StochasticProblem

__all__ = ["monte_carlo", "MonteCarloResult", "StochasticTrajectory"]

Z95 = 1.959963984540054


@dataclass
class StochasticTrajectory:
    """One recorded run: states x_0..x_T, disturbance indices w_0..w_T, controls u_0..u_{T-1}, modes."""

    states: np.ndarray
    disturbances: np.ndarray
    controls: np.ndarray
    modes: np.ndarray
    exit_time: int
    censored: bool


@dataclass
class MonteCarloResult:
    exit_times: np.ndarray  # (runs,) steps; censored runs hold max_steps
    censored: np.ndarray  # (runs,) bool
    seed: int
    max_steps: int
    wall_time: float
    trajectories: list = field(default_factory=list)

    @property
    def runs(self) -> int:
        return int(self.exit_times.size)

    @property
    def n_censored(self) -> int:
        return int(self.censored.sum())

    @property
    def mean(self) -> float:
        """Mean of min(tau, max_steps): the mean exit time when nothing is censored, else a lower bound."""
        return float(self.exit_times.mean())

    @property
    def std(self) -> float:
        return float(self.exit_times.std(ddof=1)) if self.runs > 1 else float("nan")

    @property
    def ci95(self) -> tuple[float, float]:
        """Normal-approximation 95 % interval of the mean (central limit theorem)."""
        h = Z95 * self.std / np.sqrt(self.runs)
        return self.mean - h, self.mean + h

    def summary(self, dt: float | None = None) -> dict:
        s = 1.0 if dt is None else float(dt)
        lo, hi = self.ci95
        return {"runs": self.runs, "seed": self.seed, "max_steps": self.max_steps, "censored": self.n_censored,
                "mean_is_lower_bound": self.n_censored > 0, "mean": self.mean * s, "std": self.std * s,
                "ci95": [lo * s, hi * s], "median": float(np.median(self.exit_times)) * s,
                "min": float(self.exit_times.min()) * s, "max": float(self.exit_times.max()) * s,
                "unit": "steps" if dt is None else "s"}

    def __repr__(self) -> str:
        lo, hi = self.ci95
        c = f", {self.n_censored} censored at {self.max_steps} (mean is a lower bound)" if self.n_censored else ""
        return f"MonteCarloResult(runs={self.runs}, mean exit time {self.mean:.4g} [{lo:.4g}, {hi:.4g}]{c})"


class _Streams:
    """Per-run uniform streams, drawn in blocks."""

    def __init__(self, seed: int, runs: int, block: int = 512):
        self.gens = [np.random.Generator(np.random.PCG64(s)) for s in np.random.SeedSequence(seed).spawn(runs)]
        self.block = block
        self.buf = np.empty((runs, block, 2))

    def draw(self, t: int, alive: np.ndarray) -> np.ndarray:
        k = t % self.block
        if k == 0:
            for i in alive:
                self.buf[i] = self.gens[i].random((self.block, 2))
        return self.buf[alive, k]


def monte_carlo(problem: StochasticProblem, controller, x0, w0, *, runs: int = 1000, seed: int = 0,
                max_steps: int = 1_000_000, record: int = 1, progress: bool = False) -> MonteCarloResult:
    """Simulate ``runs`` closed loops x_{t+1} = f(x_t, u_t, w_t, theta_t), u_t = controller(x_t, w_t), until each
    leaves G or ``max_steps`` steps are done.

    x0 : (n,) or (runs, n) initial states in G; w0 : an index of the chain or (runs,) indices.
    controller : callable (x (N, n), w (N,)) -> u (N, p), e.g. a :class:`dcoc.StochasticGreedyPolicy`.
    record : how many runs (the first ones) to keep as :class:`StochasticTrajectory`.
    """
    if not isinstance(problem, StochasticProblem):
        raise TypeError(f"problem must be a dcoc.StochasticProblem, got {type(problem).__name__}")
    if not callable(controller):
        raise TypeError("controller must be callable as controller(x, w)")
    for name, v, lo in (("runs", runs, 1), ("max_steps", max_steps, 1), ("record", record, 0)):
        if int(v) != v or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v}")
    nW = len(problem.disturbance)
    X = np.array(np.broadcast_to(np.asarray(x0, dtype=float), (runs, problem.n)))
    if not problem.in_G(X).all():
        i = int(np.argmin(problem.in_G(X)))
        raise ValueError(f"x0 must lie in G; {X[i].tolist()} does not")
    W = np.array(np.broadcast_to(np.asarray(w0), (runs,)))
    if not np.issubdtype(W.dtype, np.integer) or W.min() < 0 or W.max() >= nW:
        raise ValueError(f"w0 must be disturbance indices in 0 .. {nW - 1}, got {np.unique(W)[:5].tolist()}")
    W = W.astype(np.int64)
    record = min(record, runs)
    t_start = time.perf_counter()
    streams = _Streams(seed, runs)
    exit_times = np.full(runs, max_steps, dtype=np.int64)
    censored = np.ones(runs, dtype=bool)
    alive = np.arange(runs)
    rec = [([X[i].copy()], [int(W[i])], [], []) for i in range(record)]
    table = problem.transition_table
    cum_table = np.cumsum(table, axis=1)
    bar = None
    if progress:
        from .progress import iteration_bar

        bar = iteration_bar(runs, desc="Monte Carlo (runs ended)")
    try:
        for t in range(max_steps):
            if alive.size == 0:
                break
            XA, WA = X[alive], W[alive]
            UA = np.asarray(controller(XA, WA), dtype=float).reshape(alive.size, problem.p)
            r = streams.draw(t, alive)
            pr = problem.mode_probabilities(XA, UA, WA)
            modes = _sample_rows(np.cumsum(pr, axis=1), r[:, 0])
            Y = np.empty_like(XA)
            rows = np.empty(alive.size, dtype=np.int64)
            for m in np.unique(modes):
                sel = modes == m
                Y[sel] = problem.successors(XA[sel], UA[sel], WA[sel], int(m))
                rows[sel] = problem.transition_rows(XA[sel], WA[sel], int(m))
            Wn = _sample_rows(cum_table[rows], r[:, 1])
            out = ~problem.in_G(Y)
            for i in np.nonzero(alive < record)[0]:
                k = alive[i]
                rec[k][0].append(Y[i].copy())
                rec[k][1].append(int(Wn[i]))
                rec[k][2].append(UA[i].copy())
                rec[k][3].append(int(modes[i]))
            X[alive], W[alive] = Y, Wn
            ended = alive[out]
            exit_times[ended] = t + 1
            censored[ended] = False
            alive = alive[~out]
            if bar is not None and ended.size:
                bar.update(ended.size)
    finally:
        if bar is not None:
            bar.close()
    trajs = [StochasticTrajectory(np.array(s), np.array(w), np.array(u).reshape(-1, problem.p), np.array(m),
                                  int(exit_times[i]), bool(censored[i])) for i, (s, w, u, m) in enumerate(rec)]
    return MonteCarloResult(exit_times, censored, int(seed), int(max_steps), time.perf_counter() - t_start, trajs)
