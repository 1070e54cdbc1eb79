"""Stochastic value iteration on a grid times W, Section 4.4 (and Section 4.5.2 for hybrid problems):
proportional feedback (4.34)-(4.35), adaptive gains (4.48) and adaptive gains with damping (4.49), Jacobi or
in-place sweeps (the disturbance index fastest). The expectation is (4.18), with P_W(w' | w, x) where the chain is
state-dependent, or (4.60) with modes. The same engine and gain rule as :func:`dcoc.value_iteration`."""

from __future__ import annotations

import time

import numpy as np

from ..grid import Grid
from ..problem import StochasticProblem
from ..stochastic_operator import StochasticOperator
from .engine import operator_iteration
from .result import StochasticVIResult
from .settings import RunOptions, StochasticVISettings, prepare_run
from .value_iteration import check_problem_grid

__all__ = ["stochastic_value_iteration", "StochasticVIResult"]


def stochastic_value_iteration(problem: StochasticProblem, grid: Grid, settings: StochasticVISettings | None = None,
                               *, operator: StochasticOperator | None = None, options: RunOptions | None = None,
                               progress: bool = False, callback=None, checkpoint=None,
                               checkpoint_every: float = 60.0, resume: bool = False, threads: int | None = None,
                               **overrides) -> StochasticVIResult:
    """Solve (4.7) (or (4.58)) on ``grid`` x W.

    settings : :class:`dcoc.dp.StochasticVISettings` (gain, learning_rate, damping, gain_bounds, sweep, eps,
        max_iter, initial, divergence_threshold, beyond_grid, backend), or any of its fields as keywords.
        See :class:`dcoc.kernels.common.GainState` and :func:`dcoc.kernels.stochastic.stochastic_sweep` for the
        reading of (4.49).
    operator : a prebuilt :class:`StochasticOperator` of this problem and grid (reuse it across settings).
    options, or progress, callback, checkpoint, checkpoint_every, resume, threads : as in
        :func:`dcoc.value_iteration`. ``nit`` counts sweeps, the last one included.
    """
    check_problem_grid(problem, grid, StochasticProblem, "stochastic_value_iteration")
    settings, options, backend = prepare_run(StochasticVISettings, settings, overrides, "stochastic_value_iteration",
                                             options, dict(progress=progress, callback=callback,
                                                           checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                                                           resume=resume, threads=threads))
    t0 = time.perf_counter()
    if operator is None:
        operator = StochasticOperator(problem, grid, settings.beyond_grid)
    elif not isinstance(operator, StochasticOperator):
        raise TypeError(f"operator must be a StochasticOperator of this problem and grid or None, got "
                        f"{type(operator).__name__}")
    elif operator.problem is not problem or operator.grid != grid:
        raise ValueError("the prebuilt operator was built for another problem or grid")
    op = operator
    in_g = op.value_in_G
    V = np.where(in_g, settings.initial, 0.0)
    meta = {"solver": "stochastic_value_iteration", "problem": problem.name, "grid_shape": list(grid.shape),
            "n_disturbances": op.n_disturbances, "n_modes": problem.n_modes,
            "fingerprint": problem.fingerprint() if options.checkpoint is not None else None}
    V, gain, status, message, n, errs, dvs = operator_iteration(
        op, V, in_g, settings, options, backend=backend, meta=meta,
        desc=f"stochastic VI {settings.gain_rule().describe()}")
    record = settings.record()
    record["beyond_grid"] = op.beyond_grid
    return StochasticVIResult(problem=problem, grid=grid, values=V, status=status, message=message, nit=n,
                              max_error=errs, delta_v=dvs, wall_time=time.perf_counter() - t0,
                              gains=gain.K.copy() if settings.gain_rule().adaptive else None, settings=record,
                              info={"solver": "stochastic_value_iteration",
                                    **{k: v for k, v in meta.items() if k != "fingerprint"}})
