"""Grid value iteration for deterministic DCOC, Section 2.3.

One solver, three iterations:

- conventional VI: ``gain=1`` (the k = 1 case of (2.25));
- proportional feedback VI (2.24)-(2.25): a constant gain k;
- adaptive proportional feedback VI (2.37): per-state gains k_n(x), k_{n+1} = k_n + delta e_n, optionally
  clipped to ``gain_bounds``.

Two sweep orders: ``"jacobi"`` (every state from the previous iterate; parallel) and ``"inplace"``
(Gauss-Seidel in lexicographic state order, the first grid axis slowest).

Initial values: a constant, an array, or ``"exit-sets"``, the convention of Section 2.6.1.1: V0 = 2 on H
(2.26) and V = max_u g (= 1 for time maximization) on K0 (2.27), held there for all n.
"""

from __future__ import annotations

import json
import os
import time
from typing import Callable

import numpy as np

from .. import kernels
from ..grid import Grid
from ..operator import build_operator
from ..problem import Problem
from .result import VIResult

__all__ = ["value_iteration"]

CHECKPOINT_FORMAT = 1


def _check_number(value, name, low=None, low_inclusive=True, allow_inf=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}") from None
    if np.isnan(v) or (not allow_inf and not np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {value}")
    if low is not None and (v < low or (v == low and not low_inclusive)):
        raise ValueError(f"{name} must be {'>=' if low_inclusive else '>'} {low}, got {value}")
    return v


def _initial_values(initial, grid: Grid, op, problem: Problem):
    """V0 on the grid (0 outside G) and the mask of states held fixed besides those outside G."""
    in_g = op.in_G
    k0 = op.exits_all
    if isinstance(initial, str):
        if initial != "exit-sets":
            raise ValueError(f"initial must be a number, an array of the grid's shape or 'exit-sets', "
                             f"got {initial!r}")
        V = np.where(in_g, 2.0, 0.0)
        if k0.any():
            V[k0] = _max_yield(problem, grid, k0)
        return V, k0.copy()
    arr = np.asarray(initial, dtype=float)
    if arr.ndim == 0:
        v = _check_number(arr, "initial")
        return np.where(in_g, v, 0.0), np.zeros(grid.size, dtype=bool)
    if arr.shape not in (grid.shape, (grid.size,)):
        raise ValueError(f"initial must be a number, 'exit-sets' or an array of the grid's shape {grid.shape}, "
                         f"got an array of shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError("initial contains NaN or inf")
    return np.where(in_g, arr.reshape(-1), 0.0), np.zeros(grid.size, dtype=bool)


def _max_yield(problem: Problem, grid: Grid, mask: np.ndarray) -> np.ndarray:
    if problem.constant_yield is not None:
        return np.full(int(mask.sum()), problem.constant_yield)
    pts = grid.points()[mask]
    return np.max([problem.yield_value(pts, np.broadcast_to(u, (len(pts), problem.p)))
                   for u in problem.U.points], axis=0)


def _write_checkpoint(path, V, K, n, errs, dvs, settings):
    tmp = f"{path}.tmp-{os.getpid()}.npz"
    np.savez(tmp, V=V, K=K, n=n, errs=np.asarray(errs), dvs=np.asarray(dvs),
             meta=json.dumps({"format": CHECKPOINT_FORMAT, "settings": settings}))
    os.replace(tmp, path)


def _read_checkpoint(path, size, settings):
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        if meta.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"checkpoint {path} has format {meta.get('format')}, expected {CHECKPOINT_FORMAT}")
        if z["V"].size != size:
            raise ValueError(f"checkpoint {path} holds {z['V'].size} states, the grid has {size}")
        keys = ("gain", "learning_rate", "damping", "sweep", "grid_shape", "problem")
        mismatch = [k for k in keys if meta["settings"].get(k) != settings.get(k)]
        if mismatch:
            raise ValueError(f"checkpoint {path} was written with other settings: {mismatch}")
        return z["V"].copy(), z["K"].copy(), int(z["n"]), list(z["errs"]), list(z["dvs"])


def value_iteration(problem: Problem, grid: Grid, *, gain: float = 1.0, learning_rate: float = 0.0,
                    gain_bounds: tuple[float, float] | None = None, initial="exit-sets", hold_k0: bool | None = None,
                    sweep: str = "jacobi", eps: float = 1e-3, max_iter: int = 100_000, operator="auto",
                    divergence_threshold: float | None = None, checkpoint: str | os.PathLike | None = None,
                    checkpoint_every: float = 60.0, resume: bool = False, progress: bool = False,
                    callback: Callable[[int, float], None] | None = None, memory_limit: int | None = None,
                    threads: int | None = None, beyond_grid: str = "clamp") -> VIResult:
    """Solve a DCOC problem on a grid by (adaptive) proportional feedback value iteration, (2.24)-(2.25), (2.37).

    Parameters
    ----------
    gain : k of (2.25), or k_0 of (2.37) when ``learning_rate > 0``.
    learning_rate : delta of (2.37); 0 gives a constant gain.
    gain_bounds : optional (k_min, k_max) clipping the adaptive gains.
    initial : V_0: a number, an array of the grid's shape, or 'exit-sets' (Section 2.6.1.1).
    hold_k0 : keep V fixed on K0 (default: True with 'exit-sets', else False).
    sweep : 'jacobi' or 'inplace'.
    eps : stop when max |e_n| <= eps, (2.67).
    operator : 'auto', 'stencil', 'matrix-free', or a prebuilt operator of this problem and grid.
    beyond_grid : 'clamp' or 'zero': the value of a successor in G but outside the grid box (see
        :mod:`dcoc.interpolation`); a prebuilt operator brings its own.
    divergence_threshold : report 'diverged' when max |e_n| exceeds it (or is not finite). The default,
        eps / machine epsilon (4.5e12 for eps = 1e-3), is where double precision can no longer resolve eps: no
        later iterate could be certified. Below it, growing errors are allowed to turn: for k > 1 the iteration
        is non-normal, and errors can grow by many orders of magnitude before they decay (LEO 1, k = 2.25).
    checkpoint, checkpoint_every, resume : write the iterate to ``checkpoint`` every ``checkpoint_every``
        seconds (atomically) and at the end; with ``resume`` start from it.
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be a dcoc.Problem, got {type(problem).__name__}")
    if not isinstance(grid, Grid):
        raise TypeError(f"grid must be a dcoc.Grid, got {type(grid).__name__}")
    if problem.time_varying:
        raise ValueError("value_iteration needs a time-invariant problem; for f(x, u, t) use backward_induction")
    if grid.ndim != problem.n:
        raise ValueError(f"grid has {grid.ndim} axes but the problem's state has dimension {problem.n}")
    gain = _check_number(gain, "gain")
    learning_rate = _check_number(learning_rate, "learning_rate", low=0.0)
    eps = _check_number(eps, "eps", low=0.0, low_inclusive=False)
    if divergence_threshold is None:
        divergence_threshold = eps / np.finfo(float).eps
    divergence_threshold = _check_number(divergence_threshold, "divergence_threshold", low=0.0,
                                         low_inclusive=False, allow_inf=True)
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"max_iter must be a positive integer, got {max_iter}")
    if sweep not in ("jacobi", "inplace"):
        raise ValueError(f"sweep must be 'jacobi' or 'inplace', got {sweep!r}")
    kmin, kmax = -np.inf, np.inf
    if gain_bounds is not None:
        if len(gain_bounds) != 2:
            raise ValueError(f"gain_bounds must be a pair (k_min, k_max), got {gain_bounds!r}")
        kmin, kmax = (_check_number(b, "gain_bounds", allow_inf=True) for b in gain_bounds)
        if kmin > kmax:
            raise ValueError(f"gain_bounds must have k_min <= k_max, got {gain_bounds}")
    if resume and checkpoint is None:
        raise ValueError("resume=True needs a checkpoint path")
    if threads is not None:
        import numba

        numba.set_num_threads(int(threads))

    t_start = time.perf_counter()
    if isinstance(operator, str):
        op, op_msg = build_operator(problem, grid, operator, memory_limit=memory_limit, beyond_grid=beyond_grid)
    else:
        op, op_msg = operator, f"prebuilt {operator.kind} operator"
        if op.grid is not grid and op.grid != grid:
            raise ValueError("the prebuilt operator was built on another grid")
        beyond_grid = op.beyond_grid
    V, held = _initial_values(initial, grid, op, problem)
    if hold_k0 is None:
        hold_k0 = isinstance(initial, str)
    if not hold_k0:
        held[:] = False
    active = op.in_G & ~held
    K = np.full(grid.size, gain)
    settings = {"gain": gain, "learning_rate": learning_rate, "gain_bounds": [kmin, kmax], "sweep": sweep,
                "eps": eps, "initial": initial if isinstance(initial, (str, float, int)) else "array",
                "hold_k0": bool(hold_k0), "operator": op.kind, "beyond_grid": beyond_grid,
                "grid_shape": list(grid.shape), "problem": problem.name, "max_iter": int(max_iter)}
    errs: list[float] = []
    dvs: list[float] = []
    n0 = 0
    if resume and os.path.exists(checkpoint):
        V, K, n0, errs, dvs = _read_checkpoint(checkpoint, grid.size, settings)

    adapt = learning_rate > 0
    V_other = V.copy() if sweep == "jacobi" else V
    nchunks = 4 * max(1, _threads())
    it = {"V": V, "other": V_other}
    monitor = Monitor(progress, max_iter, n0, f"VI k={gain:g}" + (f" d={learning_rate:g}" if adapt else ""),
                      callback, checkpoint, checkpoint_every, lambda: (it["V"], K), errs, dvs, settings)

    def sweep_once():
        V, V_other = it["V"], it["other"]
        emax, dv, dv_abs = 0.0, 0.0, -1.0
        for s0, blk in op.blocks():
            e, d = kernels.sweep(V, V_other, s0, blk, active, K, adapt=adapt, delta=learning_rate, kmin=kmin,
                                 kmax=kmax, nchunks=nchunks)
            if not e <= emax:
                emax = e
            if abs(d) > dv_abs:
                dv_abs, dv = abs(d), d
        if sweep == "jacobi":
            it["V"], it["other"] = V_other, V
        return emax, dv

    with monitor:
        status, message, n = iterate(sweep_once, n0=n0, max_iter=max_iter, eps=eps,
                                     divergence_threshold=divergence_threshold, errs=errs, dvs=dvs,
                                     after=monitor.after)
    V = it["V"]
    monitor.final(n)
    return VIResult(problem=problem, grid=grid, values=V, status=status, message=f"{message}; {op_msg}",
                    iterations=n, max_error=np.asarray(errs), delta_v=np.asarray(dvs),
                    wall_time=time.perf_counter() - t_start, gains=K.copy() if adapt else None, settings=settings)


class Monitor:
    """What runs after each sweep of any VI solver: the progress bar, the user's callback(n, max |e|) and the
    periodic atomic checkpoint of ``state() -> (V, K)``."""

    def __init__(self, progress, max_iter, n0, desc, callback, checkpoint, checkpoint_every, state, errs, dvs,
                 settings):
        self.bar = None
        if progress:
            from ..progress import iteration_bar

            self.bar = iteration_bar(max_iter, initial=n0, desc=desc)
        self.callback, self.checkpoint, self.every, self.state = callback, checkpoint, checkpoint_every, state
        self.errs, self.dvs, self.settings = errs, dvs, settings
        self.last = time.perf_counter()

    def after(self, n, emax):
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(f"max|e|={emax:.3g}", refresh=False)
        if self.callback is not None:
            self.callback(n, emax)
        if self.checkpoint is not None and time.perf_counter() - self.last > self.every:
            self.final(n)
            self.last = time.perf_counter()

    def final(self, n):
        if self.checkpoint is not None:
            V, K = self.state()
            _write_checkpoint(self.checkpoint, V, K, n, self.errs, self.dvs, self.settings)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()
        return False


def iterate(sweep_once, *, n0: int, max_iter: int, eps: float, divergence_threshold: float, errs: list, dvs: list,
            after=None):
    """The iteration loop every VI solver shares: call ``sweep_once() -> (max |e|, signed Delta V)`` until the test
    (2.67) passes, max_iter sweeps are done, the errors pass ``divergence_threshold`` (or are not finite), or Ctrl-C.
    Appends to ``errs`` and ``dvs``; ``after(n, max |e|)`` runs after each sweep. Returns (status, message, n)."""
    status, message = "max_iter", f"max_iter={max_iter} reached before max |e_n| <= {eps:g}"
    n = n0
    try:
        while n < max_iter:
            emax, dv = sweep_once()
            n += 1
            errs.append(emax)
            dvs.append(dv)
            if after is not None:
                after(n, emax)
            if not np.isfinite(emax):
                return "diverged", f"non-finite values at iteration {n}", n
            if emax > divergence_threshold:
                return "diverged", (f"max |e_n| grew to {emax:.3g} at iteration {n}, beyond "
                                    f"{divergence_threshold:.3g} where eps = {eps:g} can no longer be resolved"), n
            if emax <= eps:
                return "converged", f"max |e_n| = {emax:.3g} <= eps = {eps:g} after {n} iterations", n
    except KeyboardInterrupt:
        return "interrupted", f"interrupted after {n} iterations; the last completed iterate is kept", n
    return status, message, n


def _threads() -> int:
    import numba

    return numba.get_num_threads()
