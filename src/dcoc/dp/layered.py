"""Value iteration for problems with the time step in the state (Sections 2.6.3 and 2.6.4), using that t only
increases: the values of a time layer depend only on that layer and later ones. One backward pass over the layers
of the grid's time axis replaces the global sweeps: each layer is iterated (in place) until max |e| <= eps with
the later layers already final, and it needs iterating at all only where a successor falls inside the layer's own
cell (a time grid coarser than the step); on a time grid of one step per layer each layer takes one sweep.

Internally the state is permuted so that time is the first (slowest) grid axis, which makes every layer one
contiguous block of the successor operator; values are returned in the caller's grid order.
"""

from __future__ import annotations

import time

import numpy as np

from ..grid import Grid
from ..kernels import GainState, get_backend
from ..operator import StencilBlock, StencilOperator
from ..problem import Problem
from ..result import Status
from ..validation import check_int
from .engine import Monitor, Passes, Tolerance, iterate
from .result import VIResult
from .settings import LayeredSettings, RunOptions, apply_overrides

__all__ = ["layered_value_iteration"]


def _permuted_set(G, perm, inv):
    """G in the permuted coordinates x_p = x[perm]."""
    from ..sets import Box, Polytope, Predicate

    if isinstance(G, Box):
        return Box(G.lower[perm], G.upper[perm], atol=G.atol)
    if isinstance(G, Polytope):
        return Polytope(G.C[:, perm], G.b, atol=G.atol)
    return Predicate(lambda x: G.contains(x[..., inv]), G.ndim)


def _time_first(problem: Problem, grid: Grid, time_axis: int):
    """The problem and grid with the time component moved to the first (slowest) axis, and the inverse permutation;
    refuses dynamics that do not increase the time."""
    n = problem.n
    perm = [time_axis] + [i for i in range(n) if i != time_axis]
    inv = np.argsort(perm)
    f = problem.dynamics

    def fp(x, u):
        return f(x[..., inv], u)[..., perm]

    pgrid = Grid([grid.axes[i] for i in perm])
    Gp = _permuted_set(problem.G, perm, inv)
    pproblem = Problem(fp, Gp, problem.U, problem._yield if problem._yield is not None else problem.constant_yield,
                       name=f"{problem.name} (time first)")
    probe = pgrid.points()[:: max(1, pgrid.size // 1000)]
    rises = [np.asarray(fp(probe, np.broadcast_to(u, (len(probe), problem.p))))[:, 0] > probe[:, 0]
             for u in problem.U.points]
    if not np.all(rises):
        raise ValueError("the dynamics do not increase the time component: use value_iteration instead")
    return pproblem, pgrid, inv


def layered_value_iteration(problem: Problem, grid: Grid, time_axis: int, settings: LayeredSettings | None = None,
                            *, progress: bool = False, callback=None, **overrides) -> VIResult:
    """Conventional VI (k = 1) layer by layer from the last time layer back to the first.

    ``time_axis`` is the state component (and grid axis) holding the time; the dynamics must increase it.
    settings : :class:`dcoc.dp.LayeredSettings` (eps, max_iter sweeps per layer, initial, beyond_grid, backend),
        or its fields as keywords. ``nit`` is the total number of layer sweeps; ``info['equivalent_global_sweeps']``
        weights them by the layer size, for comparison with :func:`dcoc.value_iteration`."""
    if not isinstance(problem, Problem) or problem.time_varying:
        raise TypeError("problem must be a time-invariant dcoc.Problem with the time in the state")
    settings = apply_overrides(LayeredSettings, settings, overrides, "layered_value_iteration")
    backend = get_backend(settings.backend)
    n = problem.n
    time_axis = check_int(time_axis, "time_axis", 0, n - 1)
    if grid.ndim != n:
        raise ValueError(f"grid has {grid.ndim} axes but the problem's state has dimension {n}")
    t_start = time.perf_counter()
    pproblem, pgrid, inv = _time_first(problem, grid, int(time_axis))
    op = StencilOperator(pproblem, pgrid, beyond_grid=settings.beyond_grid)
    blk = op.block
    L = pgrid.shape[0]
    size = pgrid.size // L
    V = np.where(op.in_G, float(settings.initial), 0.0)
    gain = GainState.unit(pgrid.size)
    active = op.in_G.copy()
    errs, dvs, per_layer = [], [], []
    layers = iter(range(L - 1, -1, -1))
    stop = Tolerance(settings.eps, settings.threshold)
    quiet = RunOptions()
    failed: list = []

    def layer_step():
        k = next(layers)
        s0, s1 = k * size, (k + 1) * size
        sub = StencilBlock(blk.base[s0:s1], blk.frac[s0:s1], None if blk.gy is None else blk.gy[s0:s1],
                           blk.gconst, blk.offsets)
        inner = Monitor(quiet, settings.max_iter, 0, "")
        status, msg, m = iterate(lambda: backend.sweep(V, V, s0, sub, active, gain), stop, n0=0,
                                 max_iter=settings.max_iter, monitor=inner)
        errs.extend(inner.errs)
        dvs.extend(inner.dvs)
        per_layer.append(m)
        if status == Status.DIVERGED:
            return float("nan"), float("nan")
        if status == Status.INTERRUPTED:
            raise KeyboardInterrupt
        if status != Status.CONVERGED:  # later layers are still computed, as the message says
            failed.append(f"layer {k} did not reach max |e| <= {settings.eps:g} in {settings.max_iter} sweeps")
        return 0.0, 0.0

    options = RunOptions(progress=progress, callback=callback)
    monitor = Monitor(options, L, 0, "layer pass", unit="layer")
    status, message, _ = iterate(layer_step, Passes(L, ""), n0=0, max_iter=L, monitor=monitor)
    if status == Status.CONVERGED and failed:
        status, message = Status.MAX_ITER, "; ".join(failed)
    elif status == Status.DIVERGED:
        message = f"non-finite values in layer {L - len(per_layer)}"
    elif status == Status.CONVERGED:
        message = f"every layer reached max |e| <= {settings.eps:g}; {sum(per_layer)} layer sweeps"
    per_layer = per_layer[::-1]
    values = V.reshape(pgrid.shape).transpose(inv).reshape(-1)
    info = {"solver": "layered_value_iteration", "time_axis": int(time_axis), "sweeps_per_layer": per_layer,
            "equivalent_global_sweeps": round(sum(per_layer) / L, 2), "grid_shape": list(grid.shape),
            "problem": problem.name}
    return VIResult(problem=problem, grid=grid, values=values, status=status, message=message,
                    nit=int(sum(per_layer)), max_error=np.asarray(errs), delta_v=np.asarray(dvs),
                    wall_time=time.perf_counter() - t_start, settings=settings.record(), info=info)
