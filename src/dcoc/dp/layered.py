"""Value iteration for problems with the time step in the state (Sections 2.6.3 and 2.6.4), using that t only
increases: the values of a time layer depend only on that layer and later ones. One backward pass over the layers
of the grid's time axis replaces the global sweeps: each layer is iterated (in place) until max |e| <= eps with
the later layers already final, and it needs iterating at all only where a successor falls inside the layer's own
cell (a time grid coarser than the step); on a time grid of one step per layer each layer takes one sweep.

Internally the state is permuted so that time is the first (slowest) grid axis, which makes every layer one
contiguous block of states; values are returned in the caller's grid order. A layer's successors are computed when
the pass reaches it and dropped after it, so the pass holds the values and one layer's successor operator, not the
grid's (geo-ns nominal: a peak of 0.78 GB against 4.0 GB with the whole operator; the dense grid's would be 104 GB).
"""

from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from ..grid import Grid
from ..kernels import GainState
from ..kernels.common import corner_offsets
from ..operator import available_memory, stencil_range
from ..problem import Problem
from ..result import Status
from ..validation import check_int
from .engine import Monitor, Passes, Tolerance, iterate
from .result import VIResult
from .settings import LayeredSettings, RunOptions, prepare_run

__all__ = ["layered_value_iteration"]

LAYER_CHUNK = 200_000  # states whose successors are computed at once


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
    probe = pgrid.points_at(np.arange(0, pgrid.size, max(1, pgrid.size // 1000)))  # not the whole grid's points
    rises = [np.asarray(fp(probe, np.broadcast_to(u, (len(probe), problem.p))))[:, 0] > probe[:, 0]
             for u in problem.U.points]
    if not np.all(rises):
        raise ValueError("the dynamics do not increase the time component: use value_iteration instead")
    return pproblem, pgrid, inv


def _grid_order(held: list, shape, inv) -> np.ndarray:
    """The values ``held[0]`` (time-first order, ``shape``) in the caller's grid order, taking the array out of
    ``held``. Where the reordered copy does not fit in memory beside them (geo-ns dense: 2 x 13.9 GB), it is written
    to a temporary file chunk by chunk and returned memory-mapped, once the time-first array is dropped."""
    V = held.pop()
    if np.array_equal(inv, np.arange(len(inv))):  # time is the caller's first axis already
        return V
    moved = V.reshape(shape).transpose(inv)
    if V.nbytes < 0.8 * available_memory():
        return np.ascontiguousarray(moved).reshape(-1)
    fd, path = tempfile.mkstemp(prefix="dcoc-values-", suffix=".npy")
    os.close(fd)
    out = np.lib.format.open_memmap(path, mode="w+", dtype=V.dtype, shape=moved.shape)
    step = max(1, moved.shape[0] // 64)
    for i in range(0, moved.shape[0], step):
        out[i:i + step] = moved[i:i + step]
    out.flush()
    del V, moved, out
    values = np.load(path, mmap_mode="r+").reshape(-1)
    os.unlink(path)  # the mapping keeps the file's pages until the array is released
    return values


def layered_value_iteration(problem: Problem, grid: Grid, time_axis: int, settings: LayeredSettings | None = None,
                            *, progress: bool = False, callback=None, checkpoint=None, checkpoint_every: float = 60.0,
                            resume: bool = False, **overrides) -> VIResult:
    """Conventional VI (k = 1) layer by layer from the last time layer back to the first.

    ``time_axis`` is the state component (and grid axis) holding the time; the dynamics must increase it.
    settings : :class:`dcoc.dp.LayeredSettings` (eps, max_iter sweeps per layer, initial, beyond_grid, backend),
        or its fields as keywords. ``nit`` is the total number of layer sweeps; ``info['equivalent_global_sweeps']``
        weights them by the layer size, for comparison with :func:`dcoc.value_iteration`.
    progress, callback (after each layer: callback(layers done, 0)), checkpoint, checkpoint_every, resume : the
        run options (:class:`dcoc.dp.RunOptions`). A checkpoint counts the final layers and their sweeps; the
        values, time-first (each layer one contiguous block), are memory-mapped in ``CHECKPOINT.values.npy``. A
        resumed pass starts at the first layer not final; its ``max_error`` and ``delta_v`` hold the sweeps of
        the resumed part."""
    if not isinstance(problem, Problem) or problem.time_varying:
        raise TypeError("problem must be a time-invariant dcoc.Problem with the time in the state")
    settings, options, backend = prepare_run(LayeredSettings, settings, overrides, "layered_value_iteration", None,
                                             dict(progress=progress, callback=callback, checkpoint=checkpoint,
                                                  checkpoint_every=checkpoint_every, resume=resume))
    n = problem.n
    time_axis = check_int(time_axis, "time_axis", 0, n - 1)
    if grid.ndim != n:
        raise ValueError(f"grid has {grid.ndim} axes but the problem's state has dimension {n}")
    t_start = time.perf_counter()
    pproblem, pgrid, inv = _time_first(problem, grid, int(time_axis))
    offsets = corner_offsets(pgrid.strides, pgrid.shape)
    L = pgrid.shape[0]
    size = pgrid.size // L
    meta = {"solver": "layered_value_iteration", "problem": problem.name, "grid_shape": list(grid.shape),
            "states": int(grid.size), "time_axis": int(time_axis), "settings": settings.record(),
            "fingerprint": problem.fingerprint() if options.checkpoint is not None else None}
    sweeps = np.zeros(L, dtype=np.int64)  # per layer, as far as final
    unconverged = np.zeros(L, dtype=np.bool_)  # a final layer that did not reach eps in max_iter sweeps
    if options.checkpoint is None:
        V, n0 = np.zeros(pgrid.size), 0
    else:
        from .base_trajectory import values_file

        V, n0, arrays = values_file(options, ".values.npy", (pgrid.size,), np.float64, meta,
                                    {"sweeps": sweeps, "unconverged": unconverged}, settings.RESUMABLE,
                                    final=lambda n0: (L - n0) * size)
        sweeps, unconverged = arrays["sweeps"], arrays["unconverged"]
    # every layer's successors are computed when the pass reaches it and dropped after (one layer's operator in
    # memory, not the grid's); V of the earlier layers is set to V_0 on G then, as the layer is the first to read it
    held = [V]  # V, held in a list: the reordering at the end drops it before it copies
    del V
    active = np.zeros(pgrid.size, dtype=np.bool_)
    gain = GainState.unit()
    errs, dvs = [], []
    touched = [n0]  # layers reached, the one interrupted included (its sweeps so far count in nit)
    layers = iter(range(L - 1 - n0, -1, -1))
    stop = Tolerance(settings.eps, settings.threshold)
    quiet = RunOptions()

    def layer_step():
        V = held[0]
        k = next(layers)
        s0, s1 = k * size, (k + 1) * size
        in_g, sub = stencil_range(pproblem, pgrid, s0, s1, None, offsets, LAYER_CHUNK, settings.beyond_grid)
        active[s0:s1] = in_g
        V[s0:s1] = np.where(in_g, float(settings.initial), 0.0)
        inner = Monitor(quiet, settings.max_iter, 0, "")
        status, msg, m = iterate(lambda: backend.sweep(V, V, s0, sub, active, gain), stop, n0=0,
                                 max_iter=settings.max_iter, monitor=inner)
        errs.extend(inner.errs)
        dvs.extend(inner.dvs)
        touched[0] += 1
        sweeps[k] = m
        if status == Status.DIVERGED:
            return float("nan"), float("nan")
        if status == Status.INTERRUPTED:
            raise KeyboardInterrupt
        unconverged[k] = status != Status.CONVERGED  # later layers are still computed, as the message says
        return 0.0, 0.0

    def saved():
        """The checkpoint's arrays, once the layers it counts are on disk."""
        held[0].flush()
        return {"sweeps": sweeps, "unconverged": unconverged}

    monitor = Monitor(options, L, n0, "layer pass", saved if options.checkpoint is not None else None, meta,
                      unit="layer")
    monitor.errs, monitor.dvs = [0.0] * n0, [0.0] * n0
    status, message = Status.CONVERGED, None  # a finished checkpoint: the message is set below
    if n0 < L:
        status, message, _ = iterate(layer_step, Passes(L, ""), n0=n0, max_iter=L, monitor=monitor)
    failed = [f"layer {k} did not reach max |e| <= {settings.eps:g} in {settings.max_iter} sweeps"
              for k in np.flatnonzero(unconverged)[::-1]]
    per_layer = [int(m) for m in sweeps[L - touched[0]:]]
    if status == Status.CONVERGED and failed:
        status, message = Status.MAX_ITER, "; ".join(failed)
    elif status == Status.CONVERGED:
        message = f"every layer reached max |e| <= {settings.eps:g}; {sum(per_layer)} layer sweeps"
    elif status == Status.DIVERGED:
        message = f"non-finite values in layer {L - touched[0]}"
    values = _grid_order(held, pgrid.shape, inv)
    info = {"solver": "layered_value_iteration", "time_axis": int(time_axis), "sweeps_per_layer": per_layer,
            "equivalent_global_sweeps": round(sum(per_layer) / L, 2), "grid_shape": list(grid.shape),
            "problem": problem.name}
    return VIResult(problem=problem, grid=grid, values=values, status=status, message=message,
                    nit=int(sum(per_layer)), max_error=np.asarray(errs), delta_v=np.asarray(dvs),
                    wall_time=time.perf_counter() - t_start, settings=settings.record(), info=info)
