"""Stochastic value iteration on a grid times W, Section 4.4: proportional feedback (4.34)-(4.35), adaptive gains
(4.48) and adaptive gains with damping (4.49), Jacobi or in-place sweeps (the disturbance index fastest)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..grid import Grid
from ..kernels.stochastic import MODE_ADAPTIVE, MODE_CONSTANT, MODE_DAMPED, stochastic_sweep
from ..operator import StencilOperator
from ..problem import StochasticProblem
from .result import IterationRecord
from .value_iteration import iterate

__all__ = ["stochastic_value_iteration", "StochasticVIResult"]


@dataclass
class StochasticVIResult(IterationRecord):
    """Values V(x, w) on the grid times W (flat index s |W| + w), with the same status conventions as VIResult."""

    settings: dict = field(default_factory=dict)

    @property
    def value(self) -> np.ndarray:
        """Shape grid.shape + (|W|,)."""
        return self.values.reshape(*self.grid.shape, len(self.problem.disturbance))


def stochastic_value_iteration(problem: StochasticProblem, grid: Grid, *, gain: float = 1.0,
                               learning_rate: float = 0.0, damping: float | None = None, initial: float = 1.0,
                               sweep: str = "inplace", eps: float = 0.01, max_iter: int = 100_000,
                               divergence_threshold: float | None = None) -> StochasticVIResult:
    """Solve (4.7) on ``grid`` x W. ``damping`` is zeta of (4.49) (None: (4.48), or (4.35) when
    learning_rate = 0); see :func:`dcoc.kernels.stochastic.stochastic_sweep` for the reading of (4.49).
    Convergence: max over grid x W of |e_n| <= eps. ``iterations`` counts sweeps, the last one included."""
    if not isinstance(problem, StochasticProblem):
        raise TypeError(f"problem must be a dcoc.StochasticProblem, got {type(problem).__name__}")
    if sweep not in ("jacobi", "inplace"):
        raise ValueError(f"sweep must be 'jacobi' or 'inplace', got {sweep!r}")
    if not eps > 0:
        raise ValueError(f"eps must be > 0, got {eps}")
    if learning_rate < 0:
        raise ValueError(f"learning_rate must be >= 0, got {learning_rate}")
    if damping is not None and not 0 < damping <= 1:
        raise ValueError(f"damping (zeta) must be in (0, 1], got {damping}")
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"max_iter must be a positive integer, got {max_iter}")
    if divergence_threshold is None:
        divergence_threshold = eps / np.finfo(float).eps
    t0 = time.perf_counter()
    chain = problem.disturbance
    nW = len(chain)
    ops = [StencilOperator(problem.with_disturbance(i), grid) for i in range(nW)]
    base = np.ascontiguousarray(np.stack([o.block.base for o in ops], axis=1))
    frac = np.ascontiguousarray(np.stack([o.block.frac for o in ops], axis=1))
    use_gy = ops[0].block.gy is not None
    gy = np.stack([o.block.gy for o in ops], axis=1) if use_gy else np.zeros((1, 1, 1))
    gconst = ops[0].block.gconst
    in_g = np.repeat(ops[0].in_G, nW)
    V = np.where(in_g, float(initial), 0.0)
    V_other = V.copy() if sweep == "jacobi" else V
    K = np.full(V.size, float(gain))
    e_prev = np.zeros(V.size)
    mode = MODE_CONSTANT if learning_rate == 0 and damping is None else (
        MODE_ADAPTIVE if damping is None else MODE_DAMPED)
    P = np.ascontiguousarray(chain.P)
    errs, dvs = [], []
    it = {"V": V, "other": V_other, "n": 0}

    def sweep_once():
        V, V_other = it["V"], it["other"]
        out = stochastic_sweep(V, V_other, base, frac, gy, use_gy, gconst, ops[0].offsets, P, in_g, K, mode,
                               float(learning_rate), float(damping or 1.0), e_prev, it["n"])
        if sweep == "jacobi":
            it["V"], it["other"] = V_other, V
        it["n"] += 1
        return out

    status, message, n = iterate(sweep_once, n0=0, max_iter=max_iter, eps=eps,
                                 divergence_threshold=divergence_threshold, errs=errs, dvs=dvs)
    V = it["V"]
    settings = {"gain": gain, "learning_rate": learning_rate, "damping": damping, "initial": initial,
                "sweep": sweep, "eps": eps, "grid_shape": list(grid.shape), "n_disturbances": nW}
    return StochasticVIResult(problem, grid, V, status, message, n, np.asarray(errs), np.asarray(dvs),
                              time.perf_counter() - t0, settings)
