"""Stochastic value iteration on a grid times W, Section 4.4 (and Section 4.5.2 for hybrid problems):
proportional feedback (4.34)-(4.35), adaptive gains (4.48) and adaptive gains with damping (4.49), Jacobi or
in-place sweeps (the disturbance index fastest). The expectation is (4.18), with P_W(w' | w, x) where the chain is
state-dependent, or (4.60) with modes."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..grid import Grid
from ..kernels.stochastic import MODE_ADAPTIVE, MODE_CONSTANT, MODE_DAMPED, stochastic_sweep
from ..problem import StochasticProblem
from ..stochastic_operator import StochasticOperator
from .result import IterationRecord
from .value_iteration import Monitor, _check_number, _read_checkpoint, iterate

__all__ = ["stochastic_value_iteration", "StochasticVIResult"]


@dataclass
class StochasticVIResult(IterationRecord):
    """Values V(x, w) on the grid times W (flat index s |W| + w), with the same status conventions as VIResult."""

    settings: dict = field(default_factory=dict)
    gains: np.ndarray | None = None

    @property
    def value(self) -> np.ndarray:
        """Shape grid.shape + (|W|,)."""
        return self.values.reshape(*self.grid.shape, len(self.problem.disturbance))

    def policy(self, tie_tol: float = 1e-9):
        """The greedy policy pi(x, w) of (4.21) / (4.61)."""
        from ..stochastic_policy import StochasticGreedyPolicy

        return StochasticGreedyPolicy(self.problem, self.grid, self.values, tie_tol=tie_tol,
                                      beyond_grid=self.settings.get("beyond_grid", "clamp"))

    def save(self, path) -> None:
        self.policy().save(path)


def stochastic_value_iteration(problem: StochasticProblem, grid: Grid, *, gain: float = 1.0,
                               learning_rate: float = 0.0, damping: float | None = None, initial: float = 1.0,
                               sweep: str = "inplace", eps: float = 0.01, max_iter: int = 100_000,
                               divergence_threshold: float | None = None, beyond_grid: str = "clamp",
                               operator: StochasticOperator | None = None,
                               checkpoint: str | os.PathLike | None = None, checkpoint_every: float = 60.0,
                               resume: bool = False, progress: bool = False,
                               callback: Callable[[int, float], None] | None = None) -> StochasticVIResult:
    """Solve (4.7) (or (4.58)) on ``grid`` x W.

    gain : k of (4.35), k_0 of (4.48)-(4.49).
    learning_rate : delta of (4.48)-(4.49).
    damping : zeta of (4.49) (None: (4.48), or (4.35) when learning_rate = 0); see
        :func:`dcoc.kernels.stochastic.stochastic_sweep` for the reading of (4.49).
    initial : V_0 on G x W (0 outside G).
    sweep : 'inplace' (Gauss-Seidel, lexicographic, the disturbance index fastest) or 'jacobi'.
    eps : stop when max over grid x W of |e_n| <= eps.
    operator : a prebuilt :class:`StochasticOperator` of this problem and grid (reuse it across settings).
    divergence_threshold, checkpoint, checkpoint_every, resume, progress, callback : as in
        :func:`dcoc.value_iteration`. ``iterations`` counts sweeps, the last one included.
    """
    if not isinstance(problem, StochasticProblem):
        raise TypeError(f"problem must be a dcoc.StochasticProblem, got {type(problem).__name__}")
    if not isinstance(grid, Grid):
        raise TypeError(f"grid must be a dcoc.Grid, got {type(grid).__name__}")
    if sweep not in ("jacobi", "inplace"):
        raise ValueError(f"sweep must be 'jacobi' or 'inplace', got {sweep!r}")
    gain = _check_number(gain, "gain")
    eps = _check_number(eps, "eps", low=0.0, low_inclusive=False)
    learning_rate = _check_number(learning_rate, "learning_rate", low=0.0)
    initial = _check_number(initial, "initial")
    if damping is not None and not 0 < damping <= 1:
        raise ValueError(f"damping (zeta) must be in (0, 1], got {damping}")
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"max_iter must be a positive integer, got {max_iter}")
    if divergence_threshold is None:
        divergence_threshold = eps / np.finfo(float).eps
    if resume and checkpoint is None:
        raise ValueError("resume=True needs a checkpoint path")
    t0 = time.perf_counter()
    if operator is None:
        operator = StochasticOperator(problem, grid, beyond_grid)
    elif operator.problem is not problem or operator.grid != grid:
        raise ValueError("the prebuilt operator was built for another problem or grid")
    op = operator
    nW = len(problem.disturbance)
    in_g = np.repeat(op.in_G, nW)
    V = np.where(in_g, initial, 0.0)
    K = np.full(V.size, gain)
    e_prev = np.zeros(V.size)
    mode = MODE_CONSTANT if learning_rate == 0 and damping is None else (
        MODE_ADAPTIVE if damping is None else MODE_DAMPED)
    settings = {"gain": gain, "learning_rate": learning_rate, "damping": damping, "initial": initial,
                "sweep": sweep, "eps": eps, "grid_shape": list(grid.shape), "n_disturbances": nW,
                "n_modes": problem.n_modes, "problem": problem.name, "beyond_grid": op.beyond_grid,
                "max_iter": int(max_iter)}
    errs: list[float] = []
    dvs: list[float] = []
    n0 = 0
    if resume and os.path.exists(checkpoint):
        V, KE, n0, errs, dvs = _read_checkpoint(checkpoint, V.size, settings)
        K, e_prev = KE[:V.size].copy(), KE[V.size:].copy()
    it = {"V": V, "other": V.copy() if sweep == "jacobi" else V}
    use_gy = op.gy is not None
    gy = op.gy if use_gy else np.zeros((1, 1))
    desc = f"stochastic VI k={gain:g}" + (f" d={learning_rate:g}" if learning_rate else "") + (
        f" z={damping:g}" if damping is not None else "")
    monitor = Monitor(progress, max_iter, n0, desc, callback, checkpoint, checkpoint_every,
                      lambda: (it["V"], np.concatenate([K, e_prev])), errs, dvs, settings)

    def sweep_once():
        V, V_other = it["V"], it["other"]
        out = stochastic_sweep(V, V_other, op.base, op.frac, op.prob, op.rows, op.table, gy, use_gy, op.gconst,
                               op.offsets, in_g, K, mode, learning_rate, float(damping or 1.0), e_prev)
        if sweep == "jacobi":
            it["V"], it["other"] = V_other, V
        return out

    with monitor:
        status, message, n = iterate(sweep_once, n0=n0, max_iter=max_iter, eps=eps,
                                     divergence_threshold=divergence_threshold, errs=errs, dvs=dvs,
                                     after=monitor.after)
    monitor.final(n)
    return StochasticVIResult(problem, grid, it["V"], status, message, n, np.asarray(errs), np.asarray(dvs),
                              time.perf_counter() - t0, settings, K.copy() if mode != MODE_CONSTANT else None)
