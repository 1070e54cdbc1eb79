"""Monte-Carlo closed-loop evaluation of stochastic DCOC policies: the first exit time (4.4) of many independent
runs, its mean (4.6) with a confidence interval, sample trajectories, and censoring at a time cap. The runs are
made by the one closed-loop engine (:mod:`dcoc.closed_loop`, which also says how each run's random numbers are
drawn), advanced together, vectorized over the runs still in G.

A run still in G after ``max_steps`` is censored: its exit time is only known to be > max_steps. Censored runs are
counted and reported; the mean over all runs with min(tau, max_steps) is then a lower bound and says so.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .closed_loop import Trajectory, run_closed_loop
from .parallel.executor import current_executor, task_copy
from .progress import bar
from .problem import StochasticProblem
from .result import SolveResult
from .validation import check_int

__all__ = ["monte_carlo", "MonteCarloResult", "Trajectory"]

Z95 = 1.959963984540054


def normal_interval95(values) -> tuple[float, float]:
    """Normal-approximation 95 % interval of the mean of ``values`` (zero width for a single value)."""
    v = np.asarray(values, dtype=float)
    h = Z95 * v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else 0.0
    return float(v.mean() - h), float(v.mean() + h)


@dataclass(kw_only=True, repr=False)
class MonteCarloResult(SolveResult):
    """Exit times of ``runs`` closed loops (censored runs hold ``max_steps``), the first ``record`` of them as
    :class:`Trajectory` (with their disturbances and modes). ``status`` is 'converged' when every run ended or
    was censored, 'interrupted' after Ctrl-C (then nothing is returned: the runs are advanced together)."""

    exit_times: np.ndarray
    censored: np.ndarray
    seed: int
    max_steps: int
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
        c = f", {self.n_censored} censored at {self.max_steps} steps (mean is a lower bound)" if self.n_censored else ""
        return (f"MonteCarloResult(runs={self.runs}, mean exit time {self.mean:.4g} steps "
                f"[{lo:.4g}, {hi:.4g}] (95 %){c})")


def _batch(ids, *, problem, controller, X, W, max_steps, record, seed):
    """The runs ``ids`` of a Monte Carlo (their own random streams): (exit times, censored, trajectories), on a
    worker (the controller: :func:`dcoc.parallel.executor.task_copy`)."""
    controller = task_copy(controller)
    exit_times, censored, _, trajs, _ = run_closed_loop(
        problem, controller, X[ids], W[ids], max_steps=max_steps, record=[k for k, i in enumerate(ids) if i < record],
        seed=seed, run_ids=ids)
    # a controller that records its steps (an SMPC's timings) comes back, to be merged into the caller's
    return exit_times, censored, {int(ids[k]): tr for k, tr in trajs.items()}, \
        (controller if callable(getattr(controller, "merge", None)) else None)


def _on_cluster(executor, problem, controller, X, W, max_steps, record, seed, progress):
    """The runs in one contiguous batch per worker (the runs of a batch advance together, vectorized: more
    batches would repeat the per-step overhead) on the workers of ``executor``; bit-identical to one local call,
    since each run draws from its own stream and the controller sees each run's state as it would here."""
    import time

    tic = time.perf_counter()
    batches = np.array_split(np.arange(X.shape[0]), min(X.shape[0], len(executor.workers)))
    with bar(len(batches), enabled=progress, desc="Monte Carlo (batches)", unit="batch") as pb:
        out = executor.map(_batch, batches, tick=pb, problem=problem, controller=controller, X=X, W=W,
                           max_steps=max_steps, record=record, seed=seed)
    trajs = {i: tr for _, _, part, _ in out for i, tr in part.items()}
    for *_, copy in out:  # in the order of the runs, as a local run would have recorded them
        if copy is not None:
            controller.merge(copy)
    return (np.concatenate([e for e, *_ in out]), np.concatenate([c for _, c, *_ in out]), trajs,
            time.perf_counter() - tic)


def monte_carlo(problem: StochasticProblem, controller, x0, w0, *, runs: int = 1000, seed: int | None = 0,
                max_steps: int = 1_000_000, record: int = 1, progress: bool = False, checkpoint=None,
                checkpoint_every: float = 60.0, resume: bool = False) -> MonteCarloResult:
    """Simulate ``runs`` closed loops x_{t+1} = f(x_t, u_t, w_t, theta_t), u_t = controller(x_t, t, w_t), until each
    leaves G or ``max_steps`` steps are done.

    x0 : (n,) or (runs, n) initial states in G; w0 : an index of the chain or (runs,) indices.
    controller : a controller of :mod:`dcoc.closed_loop` (e.g. a :class:`dcoc.StochasticGreedyPolicy` or an
        SMPC), or a callable u = c(x (N, n), t (N,), w (N,)) -> (N, p).
    record : how many runs (the first ones) to keep as :class:`Trajectory`.
    checkpoint, checkpoint_every, resume : the runs' checkpoint, as in :func:`dcoc.run_closed_loop` (a local run;
        the batches on a cluster are not checkpointed, and a warning says so).
    """
    if not isinstance(problem, StochasticProblem):
        raise TypeError(f"problem must be a dcoc.StochasticProblem, got {type(problem).__name__}")
    if not callable(controller):
        raise TypeError("controller must be callable as controller(x, t, w)")
    runs, max_steps, record = (check_int(v, name, lo) for name, v, lo in
                               (("runs", runs, 1), ("max_steps", max_steps, 1), ("record", record, 0)))
    if seed is None:  # fresh entropy, reported in the result so that the runs can be repeated
        seed = int(np.random.SeedSequence().entropy)
    elif isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0 or None (fresh entropy), got {seed!r}")
    nW = len(problem.disturbance)
    X = np.array(np.broadcast_to(np.asarray(x0, dtype=float), (runs, problem.n)))
    if not problem.in_G(X).all():
        i = int(np.argmin(problem.in_G(X)))
        raise ValueError(f"x0 must lie in G; {X[i].tolist()} does not")
    W = np.array(np.broadcast_to(np.asarray(w0), (runs,)))
    if not np.issubdtype(W.dtype, np.integer) or W.min() < 0 or W.max() >= nW:
        raise ValueError(f"w0 must be disturbance indices in 0 .. {nW - 1}, got {np.unique(W)[:5].tolist()}")
    record = min(int(record), runs)
    executor = current_executor()
    if executor.name == "local" or runs < 2:
        exit_times, censored, _, trajs, wall = run_closed_loop(
            problem, controller, X, W.astype(np.int64), max_steps=int(max_steps), record=range(record),
            seed=int(seed), progress=progress, desc="Monte Carlo", checkpoint=checkpoint,
            checkpoint_every=checkpoint_every, resume=resume)
    else:
        if checkpoint is not None:
            warnings.warn(f"monte_carlo on the cluster {executor.name!r}: the batches are not checkpointed "
                          f"({checkpoint} is not written)", stacklevel=2)
        exit_times, censored, trajs, wall = _on_cluster(executor, problem, controller, X, W.astype(np.int64),
                                                        int(max_steps), record, int(seed), progress)
    return MonteCarloResult(exit_times=exit_times, censored=censored, seed=int(seed), max_steps=int(max_steps),
                            wall_time=wall, trajectories=[trajs[i] for i in range(record)], nit=int(runs),
                            message=f"{runs} runs, {int(censored.sum())} censored at {int(max_steps)} steps",
                            settings={"runs": int(runs), "seed": int(seed), "max_steps": int(max_steps)})
