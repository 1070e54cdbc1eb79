"""The per-level base-trajectory pass (``stage_axis``) run by the nodes of a clock (``clock_axis``).

Where one state component is a clock that every step increases (geo-ns's t: the base step and every switch add
100 steps) and the base trajectories and switches are the same at every level of the stage axis (the other axes'
dynamics do not depend on the resource, as for ``shared_successors``), a start's successors lie at or after its
own clock node. The starts are then taken one clock node at a time, from the last: the base trajectories of a
node's starts are simulated once, their switching successors recorded (cells and fractions, one node's worth of
memory), and the record replayed for every level from the lowest (:mod:`dcoc.kernels.clock_source`). When level m
of a node is replayed, level m - 1 is final at that node and at every later one, which is all it reads, and so are
the bounds of the skipping checks (the level's cell maxima over blocks, per node of the last axis, which the clock
is). Each level's values are those of the level-by-level pass bit for bit; the trajectories are simulated once
instead of once a level (geo-ns nominal: 11 levels). One exception: a successor past the clock's last node, which
the pass locates on it (the last cell, fraction 1), reads the node before that with weight 0 while that node is
not final yet; the interpolation is the same, but the bounds' lerp there may round differently, so that a check
goes the other way within a rounding, which changes a value by at most the rounding of
:func:`dcoc.kernels.base_trajectory._may_raise`.
"""

from __future__ import annotations

import time

import numpy as np

from ..grid import Grid
from ..kernels.common import block_maxima, block_shape, line_axis
from ..kernels.cpu import EXACT_TOL
from ..problem import Problem
from ..result import Status
from .engine import Monitor, Passes, iterate
from .result import VIResult

__all__ = ["clocked_pass", "clock_applies", "clock_values", "clocked_result"]


def clock_applies(backend, grid: Grid, axis: int, clock: int):
    """None where the clocked pass can run on ``backend``; else why not. The clock must be the values' innermost
    axis besides the stage axis (the last axis, or the one before it where the stage axis is last), so that the
    bounds of the skipping checks are kept per clock node."""
    n = grid.ndim
    last = line_axis(n, axis)
    if clock == axis:
        raise ValueError(f"clock_axis must differ from stage_axis ({axis})")
    if not 0 <= clock < n:
        raise ValueError(f"clock_axis must be a state index in 0 .. {n - 1}, got {clock}")
    if clock != last:
        raise ValueError(f"clock_axis must be state {last}, the last state besides stage_axis, got {clock}")
    for name in ("clock_record", "clock_replay", "cell_maxima"):
        if not callable(getattr(backend, name, None)):
            return f"the backend {type(backend).__name__} has no {name}"
    return None


def clock_values(grid: Grid, clock: int, settings, options, meta: dict, extra: dict):
    """The clocked pass's value array (in memory), the nodes already final, the small arrays ``extra`` as the
    checkpoint left them, and ``save(done)``, which makes the last ``done`` nodes durable. A node's values lie one
    in every nt along the array (the clock is the innermost axis but the stage axis); on a memory-mapped values
    file each node would write into every page of it again (geo-ns dense: 13.9 GB a node, the pass 3x slower).
    So with a checkpoint the values stay in memory and ``save`` copies the nodes final since its last call into
    ``CHECKPOINT.nodes.npy``, clock-major (row i: node i, the other axes in the grid's order), and flushes it
    before the checkpoint records them; a resumed pass reads the final nodes back."""
    from .base_trajectory import values_file

    V = np.zeros(grid.size, dtype=settings.values)
    if options.checkpoint is None:
        return V, 0, extra, lambda done: None
    nt = grid.shape[clock]
    by_node = np.moveaxis(V.reshape(grid.shape), clock, 0)  # a view: by_node[i] is node i
    F, n0, arrays = values_file(options, ".nodes.npy", (nt, grid.size // nt), V.dtype, meta, extra,
                                settings.RESUMABLE, final=lambda n0: nt - n0, unit="node")
    for i in range(nt - n0, nt):
        by_node[i] = np.asarray(F[i]).reshape(by_node.shape[1:])
    written = [n0]

    def save(done: int) -> None:
        lo, hi = nt - done, nt - written[0]
        if lo < hi:
            F[lo:hi] = by_node[lo:hi].reshape(hi - lo, -1)
            F.flush()
        written[0] = done

    return V, n0, arrays, save


def _node_bound(backend, V, grid: Grid, axis: int, m: int, i: int, block: int, bound, line) -> None:
    """Level m's bound (cell maxima along every axis but ``axis`` and the last, over blocks of ``block`` cells)
    and its line (the largest of them) at node i of the last axis, written into ``bound`` (that level's, flat over
    the blocks, the last axis innermost) and line[i]: what :func:`dcoc.dp.base_trajectory.staged_bound` computes
    for the whole level, one node at a time."""
    shape = [q for k, q in enumerate(grid.shape) if k != axis]
    slab_shape = shape[:-1] + [1]
    take = [slice(None)] * grid.ndim
    take[axis], take[line_axis(grid.ndim, axis)] = m, i
    slab = np.ascontiguousarray(np.asarray(V).reshape(grid.shape)[tuple(take)]).reshape(-1)
    got = block_maxima(backend.cell_maxima(slab, slab_shape, range(len(shape) - 1)), slab_shape, block)
    bound.reshape(-1, shape[-1])[:, i] = got
    line[i] = got.max()


def clocked_pass(problem: Problem, grid: Grid, base_control, U_switch, settings, options, backend, V, n0: int,
                 state: dict, saved, meta: dict):
    """The clocked pass over the nodes of ``settings.clock_axis`` not yet final (``n0`` of them are, from the
    last): (status, message, steps done). V is written in place; ``state["longest"]`` (the longest base
    trajectory, as far as a checkpoint had it) is kept up to date for ``saved``, the checkpoint's arrays. Each node
    is one step of the engine (progress, callback, checkpoint, Ctrl-C). Besides V and one node's record, the pass
    holds the bounds of every level, over the blocks of :func:`dcoc.dp.base_trajectory.level_block` (geo-ns dense:
    11 x 79 MB)."""
    from .base_trajectory import _check_levels, level_block, level_points

    axis, clock = int(settings.stage_axis), int(settings.clock_axis)
    levels = grid.axes[axis]
    top = len(levels) - 1
    nt = grid.shape[clock]
    shape = [q for k, q in enumerate(grid.shape) if k != axis]
    slice_size = int(np.prod(shape))
    block = level_block(shape, V.dtype.itemsize)
    nblocks = int(np.prod(block_shape(shape, block)))
    bounds = np.zeros((top + 1, nblocks), dtype=V.dtype)
    lines = np.zeros((top + 1, nt), dtype=V.dtype)
    for i in range(nt - n0, nt):  # a resumed pass: the bounds of the nodes already final
        for m in range(top + 1):
            _node_bound(backend, V, grid, axis, m, i, block, bounds[m], lines[m])
    node_starts = np.arange(slice_size).reshape(-1, nt)  # the slice's starts by node of the clock (innermost)
    state.update(done=n0, checked=False, successors=0, replayed=0)

    def step():
        i = nt - 1 - state["done"]
        flat, pts = level_points(grid, axis, top, node_starts[:, i])
        keep = problem.in_G(pts)
        flat, pts = flat[keep], np.ascontiguousarray(pts[keep])
        if pts.shape[0]:
            if not state["checked"]:
                _check_levels(problem, pts[:: max(1, pts.shape[0] // 2000)], axis, levels[top - 1] if top else None,
                              base_control, U_switch)
                state["checked"] = True
            rec = backend.clock_record(problem, pts, U_switch if top else U_switch[:0], base_control, grid,
                                       settings.beyond_grid, settings.max_steps, (axis, top), clock, block)
            if rec is None:
                raise ValueError("clock_axis needs the problem's compiled dynamics (jit_dynamics) and a compiled "
                                 "membership test of G")
            if np.any(rec["clock_min"] < i - EXACT_TOL):
                raise ValueError(f"clock_axis={clock} does not apply: a successor of a start at node {i} of state "
                                 f"{clock} lies before it (the clock must increase at every step)")
            state["longest"] = max(state["longest"], int(rec["length"].max()))
            stride = int(grid.strides[axis])
            for m in range(top + 1):
                if m == 0:  # no switch stays in G below the lowest level: the base exit time
                    best = rec["length"].astype(np.float64)
                else:
                    best = backend.clock_replay(rec, V, m, bounds[m - 1], lines[m - 1])
                V[flat + (m - top) * stride] = best
                _node_bound(backend, V, grid, axis, m, i, block, bounds[m], lines[m])
            held = int(rec["ptr"][-1]) * top  # the record replayed at each level above the lowest
            state["successors"] += held
            state["replayed"] += int(rec.get("replayed", held))
        # (a node without starts in G keeps its zeros, and their bounds, 0)
        state["done"] += 1
        return 0.0, 0.0

    monitor = Monitor(options, nt, n0, "base-trajectory VI clock nodes", saved, meta, unit="node")
    monitor.errs, monitor.dvs = [0.0] * n0, [0.0] * n0
    stop = Passes(nt, f"exact after one pass per node of state {clock} ({nt} nodes) for each of the {top + 1} "
                      f"levels of state {axis}")
    if n0 >= nt:
        return Status.CONVERGED, f"resumed a finished pass: {stop.message}", n0
    return iterate(step, stop, n0=n0, max_iter=nt, monitor=monitor)


def clocked_result(problem, grid, mapped, status, message, n, state, settings, t_start, U_switch) -> VIResult:
    """The VIResult of a clocked pass: ``nit`` counts its steps (clock nodes); ``info["level_passes"]`` the
    passes per level as the level-by-level pass counts them (one a level, each exact); ``info["successors"]`` the
    switching successors that the replays of the levels above the lowest held, ``info["replayed_successors"]``
    those they looked at, the rest passed over by its jump (:mod:`dcoc.kernels.clock_source`; both over the nodes
    that this call computed, so after a resume over the resumed part)."""
    info = {"solver": "base_trajectory_vi", "grid_shape": list(grid.shape), "problem": problem.name,
            "longest_base_trajectory": int(state["longest"]), "switch_controls": int(len(U_switch)),
            "matrix_free": True, "compiled": True, "shared_successors": False, "clock_axis": int(settings.clock_axis),
            "level_passes": int(grid.shape[int(settings.stage_axis)]), "successors": int(state.get("successors", 0)),
            "replayed_successors": int(state.get("replayed", 0))}
    return VIResult(problem=problem, grid=grid, values=mapped, status=status, message=message, nit=n,
                    max_error=np.zeros(n), delta_v=np.zeros(n), wall_time=time.perf_counter() - t_start,
                    settings=settings.record(), info=info)
