"""Base-trajectory value iteration, Section 2.5: Algorithms 2.2 and 2.3, the numerical form (2.57).

V_0(x) = tau(x, pi_0), the exit time along the base trajectory (Algorithm 2.2); then
V_n(x) = max over the base trajectory's states x* and the controls u of F_{n-1}(f(x*, u)) + t_{x*}(x), (2.57),
with t_{x*}(x) = t + 1 for the state reached after t base steps, (2.45). With the zero base policy the control
u = 0 is left out of the maximization (Remark 2.6); any other base policy (a constant control or a callable
pi_0(x)) is allowed, and then only a constant base control is left out. After ``i_th`` sweeps the maximizing pair
of each grid state is frozen (Remark 2.8, (2.62)-(2.63)). Sweeps run over all cores (Remark 2.9).

Reading of Algorithm 2.3, line 7: it adds t (starting at 0) where (2.45)-(2.49) add t_{x*}(x) = t + 1; the text's
own definitions are followed here (with "+ t" the switch at x itself would not count the step it takes).
Reading of Remark 2.8 with Section 2.6.4.4 (rocket-attitude: "i_th(x) = 8 for all x with m >= 0.77 kg", V_0 = 1
on K0 and 2 elsewhere): with the Jacobi sweeps that Algorithm 2.3 prints (V_n from F_{n-1}) a level m needs about
m sweeps, so pairs frozen at sweep 8 leave the upper levels up to 145 steps short (measured on a 5^4 x 160 x 8
grid); swept in place in increasing m (``sweep="inplace", sweep_axis=4``) the same rule gives the exact per-level
values in 2 sweeps. The dissertation's results fit the second reading; both are offered, Jacobi by default.
Storage: the successors of every base-trajectory state for every switching control are kept in memory
(sum over the grid of tau(x, pi_0) x (|U| - 1) stencils); ``memory_limit`` refuses grids where that is too much.

Exact resource levels (``stage_axis``): where one state component is a resource on exact grid levels (the GEO
fuel of Section 2.6.3.2) that the base policy leaves unchanged and every switching control lowers by whole levels,
V_n at level m depends only on lower levels, so the iteration is exact after one pass per level ("base-trajectory
VI converges in 11 iterations due to the exact discretization of the variable fuel"). That path is matrix-free:
the base trajectories are simulated level by level (one compiled loop per trajectory, or NumPy lockstep when the
problem has no compiled dynamics) and nothing but the values is stored. Its cost per start state is the base
trajectory's length times the switching controls times one interpolation of 2^k corners, k the axes a successor
does not hit exactly (the resource axis always is): ``benchmarks/bench_level_pass.py`` counts it. ``values=
'float32'`` stores the values in single precision (a grid whose float64 values do not fit; rounding only, see
:class:`dcoc.dp.BaseTrajectorySettings`). Where the other axes move alike at every level (rocket-attitude: the
attitude and the time do not depend on the propellant), the base trajectories and their switches are the same at
every level; ``shared_successors`` then computes and stores them once (Algorithm 2.3's stored successors, float32
fractions, for one level's starts instead of the whole grid) and each level only reads the lower levels' values
through them (:mod:`dcoc.kernels.shared_source`); chosen by itself on large grids where they fit in memory.
Where moreover one state component is a clock that every step increases (geo-ns's t), ``clock_axis`` takes the
starts one clock node at a time from the last, simulating each once and replaying its recorded successors for
every level (:mod:`dcoc.dp.clocked`): the same values, one node's successors in memory.

Time layers (``layer_axis``): where one state component is the time, which the base step and every switch
increase (vdp2's t of Section 2.6.3.1), a layer's values depend on its own and on later layers only. The layers
are then solved from the last to the first, storing only that layer's base trajectories and successors: the same
fixed point as the global sweeps, in one layer's memory (vdp2's dense grid needs 37.8 GB of stored successors at
once, 0.36 GB a layer). A layer is solved by its own sweeps to eps (``layer_solve='sweeps'``) or by policy
iteration (``'policy'``: an improving sweep, then the values of the maximizing pairs solved exactly as one sparse
linear system; a few sweeps where the plain sweeps need hundreds). The maximizers are not frozen (``i_th`` has no
effect).
"""

from __future__ import annotations

import os
import time
import warnings

import numpy as np

from ..grid import Grid
from ..interpolation import locate
from ..io import SolutionFileError
from ..kernels import corner_offsets
from ..kernels.common import block_maxima, block_shape
from ..operator import available_memory
from ..problem import Problem
from ..result import Status
from .engine import Monitor, Passes, Tolerance, iterate, read_checkpoint, write_checkpoint
from .result import VIResult
from .settings import BaseTrajectorySettings, RunOptions, prepare_run

__all__ = ["base_trajectory_vi"]


def _base_trajectories(problem: Problem, X: np.ndarray, base, max_steps: int):
    """The base trajectory of every state X[s] in G: (ptr, points, tsteps, V0), V0 = 0 outside G."""
    S = X.shape[0]
    alive = np.nonzero(problem.in_G(X))[0]
    V0 = np.zeros(S)
    chunks_pts, chunks_owner, chunks_t = [], [], []
    x = X[alive].copy()
    for t in range(max_steps):
        if alive.size == 0:
            break
        chunks_pts.append(x.copy())
        chunks_owner.append(alive.copy())
        chunks_t.append(np.full(alive.size, t))
        u = base(x) if callable(base) else np.broadcast_to(base, (x.shape[0], problem.p))
        x = np.asarray(problem.step(x, np.asarray(u, dtype=float)), dtype=float)
        stay = problem.in_G(x)
        V0[alive[~stay]] = t + 1
        alive, x = alive[stay], x[stay]
    if alive.size:
        raise ValueError(f"{alive.size} base trajectories are still in G after max_steps = {max_steps}: the "
                         "base policy does not leave G (Assumption 2.4 needs a finite exit time)")
    owner = np.concatenate(chunks_owner)
    order = np.argsort(owner, kind="stable")  # group by grid state, t increasing
    pts = np.concatenate(chunks_pts)[order]
    tsteps = np.concatenate(chunks_t)[order]
    counts = np.bincount(owner, minlength=S)
    ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return ptr, pts, tsteps.astype(np.float64), V0


def base_trajectory_vi(problem: Problem, grid: Grid, settings: BaseTrajectorySettings | None = None, *,
                       options: RunOptions | None = None, progress: bool = False, callback=None, checkpoint=None,
                       checkpoint_every: float = 60.0, resume: bool = False, **overrides) -> VIResult:
    """Base-trajectory VI on ``grid`` (time maximization, g = 1).

    settings : :class:`dcoc.dp.BaseTrajectorySettings`, or its fields as keywords: base_control (None: u = 0,
        Assumption 2.3; a control vector; a callable pi_0(x)), eps (stop when max |V_n - V_{n-1}| < eps, Algorithm
        2.3, line 3), i_th (freeze the maximizing pair after i_th sweeps, Remark 2.8; per grid state through a
        callable i_th(X)), initial (V_0: 'base-exit', Algorithm 2.2, or 'exit-sets', 1 on K0 and 2 elsewhere as in
        Section 2.6.4.4), sweep ('jacobi' as printed, or 'inplace' in the order of sweep_axis), stage_axis (a
        state component on exact resource levels, see the module docstring: one
        matrix-free pass per level, in chunks of ``chunk`` trajectories; ``nit`` is then the number of levels and
        i_th and initial have no effect; ``values='float32'`` halves the value array), layer_axis (a time
        component: the layers solved from the last to the first, each by its own sweeps, see the module
        docstring; ``nit`` is then the total of the layers' sweeps), max_steps, memory_limit, beyond_grid,
        backend.
    options, or progress, callback, checkpoint, checkpoint_every, resume : the run options
        (:class:`dcoc.dp.RunOptions`). A checkpoint of the sweeps holds V_n and the maximizers; one of the per-level
        pass holds the number of final levels, its values being memory-mapped in ``CHECKPOINT.values.npy``; the
        pass by the nodes of ``clock_axis`` holds its values in memory and copies the final nodes into
        ``CHECKPOINT.nodes.npy`` (:func:`dcoc.dp.clocked.clock_values`).
    """
    from .value_iteration import check_problem_grid

    check_problem_grid(problem, grid, Problem, "base_trajectory_vi")
    if problem.constant_yield != 1.0:
        raise ValueError("base-trajectory VI is for time maximization (g = 1), Section 2.5")
    settings, options, backend = prepare_run(BaseTrajectorySettings, settings, overrides, "base_trajectory_vi",
                                             options, dict(progress=progress, callback=callback,
                                                           checkpoint=checkpoint, checkpoint_every=checkpoint_every,
                                                           resume=resume))
    t_start = time.perf_counter()
    U = problem.U.points
    base_control = settings.base_control
    if base_control is None:
        base_control = np.zeros(problem.p)
        if not np.any(np.all(U == 0.0, axis=1)):
            raise ValueError("U has no zero control (Assumption 2.3): give base_control")
    switch = np.arange(len(U))
    if not callable(base_control):
        base_control = np.asarray(base_control, dtype=float).reshape(problem.p)
        switch = np.nonzero(~np.all(np.isclose(U, base_control), axis=1))[0]  # Remark 2.6
    if switch.size == 0:
        raise ValueError("U holds no control besides the base control: nothing to switch to")
    if settings.stage_axis is not None:
        return _staged(problem, grid, base_control, switch, settings, options, backend, t_start)
    if settings.layer_axis is not None:
        return _layered(problem, grid, base_control, switch, settings, options, backend, t_start)
    points = grid.points()
    ptr, pts, tsteps, V0 = _base_trajectories(problem, points, base_control, settings.max_steps)
    base, frac = _successors(problem, grid, pts, switch, settings)
    K, M = base.shape
    active = problem.in_G(points)
    offsets = corner_offsets(grid.strides, grid.shape)
    if settings.initial == "exit-sets":  # Section 2.6.4.4: 1 on K0 (every switch and the base step leave G), 2 else
        k0 = np.zeros(grid.size, dtype=bool)
        first = ptr[:-1][active]  # a trajectory's first point is the state itself
        k0[active] = np.all(base[first] < 0, axis=1) & (V0[active] == 1)
        V0 = np.where(active, np.where(k0, 1.0, 2.0), 0.0)
    it = {"V": V0.copy(), "other": V0.copy(), "n": 0}
    order = None
    if settings.sweep == "inplace":  # one array, visited in order
        it["other"] = it["V"]
        if settings.sweep_axis is not None:
            if settings.sweep_axis >= grid.ndim:
                raise ValueError(f"sweep_axis must be a state index in 0 .. {grid.ndim - 1}, got {settings.sweep_axis}")
            order = np.argsort(points[:, settings.sweep_axis], kind="stable").astype(np.int64)
    best = np.zeros(grid.size, dtype=np.int64)
    meta = _meta(problem, grid, settings, options)
    errs, dvs = [], []
    if options.resume and os.path.exists(options.checkpoint):  # V_n and the maximizers (frozen ones included)
        arrays, it["n"], errs, dvs, _ = read_checkpoint(options.checkpoint, meta, {"V": it["V"], "best": best},
                                                        resumable=settings.RESUMABLE)
        it["V"], best = arrays["V"], arrays["best"]
        it["other"] = it["V"] if settings.sweep == "inplace" else it["V"].copy()
    thresholds = _thresholds(settings.i_th, points)
    t_build = time.perf_counter() - t_start

    def step():
        frozen = it["n"] >= thresholds  # per state (Remark 2.8's i_th(x))
        e = backend.base_trajectory_sweep(it["V"], it["other"], ptr, tsteps, base, frac, offsets, active, best,
                                          frozen, order)
        it["V"], it["other"] = it["other"], it["V"]
        it["n"] += 1
        return e, e

    monitor = Monitor(options, settings.max_iter, it["n"], "base-trajectory VI",
                      lambda: {"V": it["V"], "best": best}, meta)
    monitor.errs, monitor.dvs = errs, dvs
    stop = Tolerance(settings.eps, settings.threshold, strict=True, label="max |V_n - V_n-1|", unit="sweeps")
    done = stop(it["n"], errs[-1]) if errs else None
    if done is not None:  # a checkpoint of a finished solve: returned as it is
        status, message, n = done[0], f"resumed a finished solve: {done[1]}", it["n"]
    else:
        status, message, n = iterate(step, stop, n0=it["n"], max_iter=settings.max_iter, monitor=monitor)
    info = {"solver": "base_trajectory_vi", "grid_shape": list(grid.shape), "trajectory_states": int(K),
            "switch_controls": int(M), "stored_bytes": int(base.nbytes + frac.nbytes), "build_s": round(t_build, 3),
            "problem": problem.name}
    return VIResult(problem=problem, grid=grid, values=it["V"], status=status, message=message, nit=n,
                    max_error=np.asarray(monitor.errs), delta_v=np.asarray(monitor.dvs),
                    wall_time=time.perf_counter() - t_start, settings=settings.record(), info=info)


def _successors(problem: Problem, grid: Grid, pts: np.ndarray, switch: np.ndarray, settings, where: str = ""):
    """The stored successors f(x_k, u_j) of the trajectory states ``pts`` for the switching controls: lower-corner
    indices (K, M) int32 (-1 outside G) and cell fractions (K, M, d) float32; refused beyond ``memory_limit``."""
    U = problem.U.points
    K, M, d = pts.shape[0], switch.size, grid.ndim
    need = K * M * (4 + 4 * d)
    if need > settings.memory_limit:
        raise MemoryError(f"base-trajectory successors{where} need {need / 1e9:.1f} GB (> memory_limit "
                          f"{settings.memory_limit / 1e9:.1f} GB): {K} trajectory states x {M} controls")
    base = np.full((K, M), -1, dtype=np.int32)
    frac = np.zeros((K, M, d), dtype=np.float32)
    for jj, j in enumerate(switch):
        Y = np.asarray(problem.step(pts, np.broadcast_to(U[j], (K, problem.p))), dtype=float)
        inside = problem.in_G(Y)
        if settings.beyond_grid == "zero":
            inside &= np.all((Y >= grid.lower) & (Y <= grid.upper), axis=1)
        b, f = locate(grid, Y)
        b[~inside] = -1
        base[:, jj], frac[:, jj] = b, f
    return base, frac


def _meta(problem: Problem, grid: Grid, settings, options) -> dict:
    """What a checkpoint of base-trajectory VI records, and a resuming run must match."""
    return {"solver": "base_trajectory_vi", "problem": problem.name, "grid_shape": list(grid.shape),
            "states": int(grid.size), "settings": settings.record(),
            "fingerprint": problem.fingerprint() if options.checkpoint is not None else None}


def values_file(options, suffix: str, shape: tuple, dtype, meta: dict, extra: dict, resumable,
                final=lambda n0: 0, unit: str = "state"):
    """The values file ``CHECKPOINT + suffix`` (a .npy file, memory-mapped), the steps already final and the small
    arrays ``extra`` as the checkpoint left them: opened where a run resumes (refused by name where it is missing,
    damaged or of another shape or dtype, or where the part the checkpoint counts as final, rows ``final(n0):``
    along the first axis, holds NaN or inf: the first such row is named as ``unit``), else created empty after a
    checkpoint that counts no step is written (so no stale count ever describes it)."""
    path = os.fspath(options.checkpoint)
    values_path = f"{path}{suffix}"
    if options.resume and os.path.exists(path):
        arrays, n0, _, _, _ = read_checkpoint(path, meta, extra, resumable=resumable)
        try:
            F = np.load(values_path, mmap_mode="r+")
        except Exception as exc:  # missing, truncated or not a .npy file
            raise SolutionFileError(f"checkpoint {path}: its values file {values_path} cannot be opened: "
                                    f"{type(exc).__name__}: {exc}") from None
        if F.shape != tuple(shape) or F.dtype != np.dtype(dtype):
            raise SolutionFileError(f"checkpoint {path}: {values_path} holds {F.dtype} {F.shape}, expected "
                                    f"{np.dtype(dtype)} {tuple(shape)}")
        step = max(1, (1 << 26) // max(1, int(np.prod(shape[1:]))))  # rows a chunk, about 0.5 GB of float64
        for lo in range(int(final(n0)), shape[0], step):
            ok = np.isfinite(F[lo:lo + step]).reshape(min(step, shape[0] - lo), -1).all(axis=1)
            if not ok.all():
                raise SolutionFileError(f"checkpoint {path}: {values_path} holds NaN or inf ({unit} "
                                        f"{lo + int(np.argmin(ok))})")
        return F, n0, arrays
    write_checkpoint(path, extra, 0, [], [], meta)
    return np.lib.format.open_memmap(values_path, mode="w+", dtype=dtype, shape=tuple(shape)), 0, extra


def _level_values(grid: Grid, settings, options, meta: dict, extra: dict):
    """The value array of the per-level (or per-layer) pass, the levels already final and the small arrays
    ``extra`` (name -> initial array) as the checkpoint left them. In memory without a checkpoint. With one, the
    values are memory-mapped in ``CHECKPOINT.values.npy`` (:func:`values_file`, written level by level and
    flushed before each checkpoint records how many levels are final): a resumed pass starts at the first level
    not final, and a grid whose values exceed the free memory still runs, the operating system paging the file."""
    if options.checkpoint is None:
        return np.zeros(grid.size, dtype=settings.values), 0, extra
    return values_file(options, ".values.npy", (grid.size,), settings.values, meta, extra, settings.RESUMABLE)


def _thresholds(i_th, points: np.ndarray) -> np.ndarray:
    """The sweep count after which each grid state's maximizer is frozen (inf: never)."""
    if i_th is None:
        return np.full(points.shape[0], np.inf)
    if not callable(i_th):
        return np.full(points.shape[0], float(i_th))
    out = np.asarray(i_th(points), dtype=float)
    if out.shape != (points.shape[0],) or np.any(np.isnan(out)) or np.any(out < 1):
        raise ValueError(f"i_th(X) must return one threshold >= 1 (or inf) per grid state, shape "
                         f"({points.shape[0]},); got shape {out.shape}")
    return out


def _check_levels(problem: Problem, x: np.ndarray, axis: int, lower, base_control, U_switch) -> None:
    """stage_axis applies: the base control keeps the level, each switching control lands on a lower level (or
    leaves G); checked on the starts of a level."""
    ub = np.broadcast_to(base_control, (x.shape[0], problem.p))
    if not np.allclose(np.asarray(problem.step(x, ub), dtype=float)[:, axis], x[:, axis]):
        raise ValueError(f"the base control changes state {axis}: stage_axis does not apply")
    for u in U_switch:
        Y = np.asarray(problem.step(x, np.broadcast_to(u, (x.shape[0], problem.p))), dtype=float)
        inside = problem.in_G(Y)
        if inside.any() and (lower is None or np.any(Y[inside, axis] > lower + 1e-9)):
            raise ValueError(f"control {u.tolist()} does not lower state {axis} by a whole grid level: "
                             "stage_axis does not apply")


# the stored successors shared by every level are chosen automatically (shared_successors=None) for grids of this
# many states and more; a smaller grid's pass is fast anyway, and keeps the exact float64 successors
SHARED_MIN_STATES = 10_000_000
SHARED_SAMPLE = 2000  # start states on which the level invariance is checked
# ... and where the stored successors, the per-start arrays of the pass and the values fit in this share of the
# machine's memory (rocket-attitude's dense grid: estimated 19.5 GB, peak RSS 19.6 GB of 25.3 GB)
SHARED_MEMORY_SHARE = 0.85


def _invariance_failure(problem: Problem, grid: Grid, axis: int, base_control, U_switch, X_top, levels_checked,
                        max_steps: int):
    """Why the base trajectories and switching successors of the starts X_top (at the top level) are not the same
    at each level of ``levels_checked`` (the other axes' coordinates bit for bit, the same steps in G, each switch
    the same number of levels lower, out of G exactly where that goes below the lowest level); None where they
    are."""
    levels = grid.axes[axis]
    top = len(levels) - 1
    others = [i for i in range(grid.ndim) if i != axis]
    ub = np.broadcast_to(base_control, (X_top.shape[0], problem.p))
    for m in levels_checked:
        xa, xb = X_top.copy(), X_top.copy()
        xb[:, axis] = levels[m]
        alive = problem.in_G(xa)
        if not np.array_equal(alive, problem.in_G(xb)):
            return f"the starts in G differ between levels {top} and {m}"
        for _ in range(max_steps):
            if not alive.any():
                break
            xa, xb = xa[alive], xb[alive]
            for u in U_switch:
                uu = np.broadcast_to(u, (xa.shape[0], problem.p))
                ya, yb = np.asarray(problem.step(xa, uu), dtype=float), np.asarray(problem.step(xb, uu), dtype=float)
                if not np.array_equal(ya[:, others], yb[:, others]):
                    return f"control {u.tolist()} moves the other states differently at levels {top} and {m}"
                ia, ib = problem.in_G(ya), problem.in_G(yb)
                ca = np.searchsorted(levels, ya[:, axis] - 1e-9 * (levels[-1] - levels[0]))
                drop = top - ca
                if not np.array_equal(ib, ia & (drop <= m)):
                    return f"control {u.tolist()} leaves G differently at levels {top} and {m}"
                both = ib & ia
                if both.any() and not np.allclose(yb[both, axis], levels[m - drop[both]], rtol=0, atol=1e-9 * (
                        levels[-1] - levels[0])):
                    return f"control {u.tolist()} lowers the level by a different number of levels at level {m}"
            xa, xb = np.asarray(problem.step(xa, ub[:xa.shape[0]]), dtype=float), np.asarray(
                problem.step(xb, ub[:xb.shape[0]]), dtype=float)
            if not np.array_equal(xa[:, others], xb[:, others]):
                return f"the base control moves the other states differently at levels {top} and {m}"
            alive = problem.in_G(xa)
            if not np.array_equal(alive, problem.in_G(xb)):
                return f"the base trajectories leave G differently at levels {top} and {m}"
    return None


def level_points(grid: Grid, axis: int, m: int, ix: np.ndarray):
    """Flat indices and points of the states ix (indices in grid order of the slice of the other axes) of level m
    of state ``axis``."""
    others = [i for i in range(grid.ndim) if i != axis]
    sub = np.unravel_index(ix, tuple(grid.shape[i] for i in others))
    flat = m * grid.strides[axis] + sum(sub[j] * grid.strides[i] for j, i in enumerate(others))
    pts = np.empty((np.size(ix), grid.ndim))
    pts[:, axis] = grid.axes[axis][m]
    for j, i in enumerate(others):
        pts[:, i] = grid.axes[i][sub[j]]
    return np.asarray(flat, dtype=np.int64), pts


def _shared_numpy(problem: Problem, grid: Grid, axis: int, X: np.ndarray, base_control, U_switch, settings,
                  size: int, sstr: np.ndarray):
    """:class:`SharedSuccessors`' arrays for the start states X (at the top level), by the NumPy step: (successors
    in G per start, window index, q0, fractions of the other axes, base exit time); ``size`` and ``sstr`` the
    slice's size and strides over the other axes."""
    top = grid.shape[axis] - 1
    others = [i for i in range(grid.ndim) if i != axis]
    gs = grid.strides.astype(np.int64)
    tp, pts, tsteps, V0 = _base_trajectories(problem, X, base_control, settings.max_steps)
    K, M = pts.shape[0], U_switch.shape[0]
    rows = np.full((K, M), -1, dtype=np.int64)
    fr = np.zeros((K, M, len(others)), dtype=np.float32)
    for j, u in enumerate(U_switch):
        Y = np.asarray(problem.step(pts, np.broadcast_to(u, (K, problem.p))), dtype=float)
        inside = problem.in_G(Y)
        if settings.beyond_grid == "zero":
            inside &= np.all((Y >= grid.lower) & (Y <= grid.upper), axis=1)
        b, f = locate(grid, Y)
        cell = (b[:, None] // gs) % np.asarray(grid.shape)
        up = f[:, axis] >= 0.5
        level = cell[:, axis] + up
        if np.any(inside & (np.abs(f[:, axis] - up) > 1e-6)):
            raise ValueError(f"control {u.tolist()} lands between the levels of state {axis}: "
                             "stage_axis does not apply")
        drop = top - level
        if np.any(inside & (drop < 1)):
            raise ValueError(f"control {u.tolist()} does not lower state {axis} by a whole level: "
                             "stage_axis does not apply")
        rows[inside, j] = (drop[inside] - 1) * size + cell[inside][:, others] @ sstr
        fr[:, j] = f[:, others]
    hit = rows.reshape(-1) >= 0
    owner = np.repeat(np.arange(X.shape[0]), np.diff(tp))
    per_start = np.bincount(np.repeat(owner, M)[hit], minlength=X.shape[0])
    return (per_start, rows.reshape(-1)[hit], np.repeat(tsteps + 1.0, M)[hit].astype(np.float32),
            fr.reshape(-1, len(others))[hit], V0)


class SharedSuccessors:
    """The base trajectories' switching successors of one level's start states, stored once for every level
    (settings ``shared_successors``): per start, its successors in G as a cell of the lower levels' value window
    W (row r - 1: the level r below; ``base`` = (r - 1) x slice size + the lower corner's index among the other
    axes), their fractions along the other axes (float32, as the stored sweeps keep them), q0 = k + 1 for the
    k-th base step, and the base exit time L; ``flat`` the starts' flat grid indices at level 0, ``sidx`` their
    indices in the slice. Built by ``backend``'s compiled ``shared_successors`` where it has one and the problem
    compiled dynamics (the per-level pass gives it the backend on grids of SHARED_MIN_STATES states and more),
    else by the NumPy step."""

    def __init__(self, problem: Problem, grid: Grid, axis: int, base_control, U_switch, settings, backend=None):
        top = grid.shape[axis] - 1
        self.axis = axis
        others = [i for i in range(grid.ndim) if i != axis]
        sshape = tuple(grid.shape[i] for i in others)
        self.slice_size = size = int(np.prod(sshape))
        self.slice_shape = sshape
        sstr = np.array([int(np.prod(sshape[k + 1:])) for k in range(len(sshape))], dtype=np.int64)
        self.offsets = corner_offsets(sstr, sshape)
        index = np.int32 if grid.size < 2**31 else np.int64
        ptr, base, q0, frac, L, flat, sidx = [np.zeros(1, dtype=np.int64)], [], [], [], [], [], []
        count = 0
        self.drop = 1
        gs = grid.strides.astype(np.int64)
        compiled = getattr(backend, "shared_successors", None)
        for c0 in range(0, size, settings.chunk):
            idx, X = level_points(grid, axis, top, np.arange(c0, min(size, c0 + settings.chunk)))
            keep = problem.in_G(X)
            idx, X = idx[keep], np.ascontiguousarray(X[keep])
            if idx.size == 0:
                continue
            made = None if compiled is None else compiled(problem, X, U_switch, base_control, grid,
                                                          settings.beyond_grid, settings.max_steps, axis)
            per_start, rows, tq, fr, V0 = made if made is not None else _shared_numpy(
                problem, grid, axis, X, base_control, U_switch, settings, size, sstr)
            if rows.size:
                self.drop = max(self.drop, int(rows.max()) // size + 1)
            ptr.append(count + np.cumsum(per_start))
            count += int(rows.size)
            base.append(rows.astype(index))
            q0.append(tq)
            frac.append(fr)
            L.append(V0)
            flat.append(idx - top * gs[axis])
            sidx.append(c0 + np.flatnonzero(keep))
        self.ptr = np.concatenate(ptr)
        self.base, self.q0 = np.concatenate(base), np.concatenate(q0)
        self.frac = np.concatenate(frac) if frac else np.zeros((0, len(others)), dtype=np.float32)
        self.L = np.concatenate(L) if L else np.zeros(0)
        self.flat = np.concatenate(flat) if flat else np.zeros(0, dtype=np.int64)
        self.sidx = np.concatenate(sidx) if sidx else np.zeros(0, dtype=np.int64)
        self.nbytes = sum(a.nbytes for a in (self.ptr, self.base, self.q0, self.frac, self.L, self.flat, self.sidx))
        self._window, self._bounds, self._lead = None, None, None
        self._window_for, self._ready_for, self._last = None, None, None

    def inputs(self, backend, V, grid: Grid, m: int) -> tuple:
        """(args, keywords) of ``backend.shared_level`` at level m, from the final values V of the levels below.
        The window of the lower levels is kept from the previous level and shifted by one (level m - 1 from the
        values just computed) when that was level m - 1; otherwise it is read from V (the first level of a pass or
        of a resumed one). Where the backend has ``cell_maxima``, the window's cell maxima along every axis but
        the last are kept beside it (shifted alike, only the new row computed) and given as the ``bound``, with
        each start's best successor of the previous level as its ``lead``."""
        if self._window_for != m:
            self._prepare(backend, V, grid, m)
        args = (self._window.reshape(-1), self.ptr, self.base, self.q0, self.frac, self.L, self.offsets)
        return args, ({} if self._bounds is None else {"bound": self._bounds.reshape(-1), "lead": self._lead})

    def _prepare(self, backend, V, grid: Grid, m: int) -> None:
        W = self._window
        if W is None:
            W = self._window = np.zeros((self.drop, self.slice_size), dtype=V.dtype)
        shift = self._window_for == m - 1 and self._ready_for == m - 1
        if shift:
            _rows_down(W)
            W[0] = 0.0
            W[0][self.sidx] = self._last
        else:
            Vg = V.reshape(grid.shape)
            for r in range(1, self.drop + 1):
                if m - r >= 0:
                    W[r - 1] = np.take(Vg, m - r, axis=self.axis).reshape(-1)
                else:
                    W[r - 1] = 0.0  # below the lowest level: outside G, F = 0
        maxima = getattr(backend, "cell_maxima", None)
        if callable(maxima) and self.slice_shape:
            along = range(len(self.slice_shape) - 1)
            if shift and self._bounds is not None:
                _rows_down(self._bounds)
                self._bounds[0] = maxima(W[0], self.slice_shape, along)
            else:
                self._bounds = maxima(W, self.slice_shape, along).reshape(W.shape)
                self._lead = np.full(self.L.size, -1, dtype=np.int32)
        else:
            self._bounds = None
        self._window_for = m

    def level(self, backend, V, grid: Grid, m: int) -> np.ndarray:
        """The values of level m's starts from the final values V of the levels below (:meth:`inputs`), written
        into V too."""
        args, keywords = self.inputs(backend, V, grid, m)
        best = backend.shared_level(*args, **keywords)
        V[self.flat + m * grid.strides[self.axis]] = best
        self._ready_for, self._last = m, best
        return best


def _rows_down(A: np.ndarray) -> None:
    """Every row of A moved one row down in place (the last one dropped; the first one left as it was)."""
    for r in range(A.shape[0] - 1, 0, -1):
        A[r] = A[r - 1]


def _shared_plan(problem: Problem, grid: Grid, axis: int, base_control, U_switch, settings, backend, V):
    """(use the shared successors?, why not) for settings.shared_successors (see its docstring)."""
    want = settings.shared_successors
    if want is False:
        return False, "shared_successors=False"
    if want is None and grid.size < SHARED_MIN_STATES:
        return False, f"the grid has fewer than {SHARED_MIN_STATES} states"
    reason = None
    if not callable(getattr(backend, "shared_level", None)):
        reason = f"the backend {type(backend).__name__} has no shared_level"
    elif U_switch.shape[0] == 0 or len(grid.axes[axis]) < 2:
        reason = "no switching control or a single level"
    if reason is None:
        top = len(grid.axes[axis]) - 1
        X, picked, size = _sampled_starts(problem, grid, axis)
        _check_levels(problem, X, axis, grid.axes[axis][top - 1], base_control, U_switch)  # raises as the pass does
        if want is None and X.shape[0]:  # the memory first: one simulation of the sample, not four
            per_start = _successors_per_start(problem, X, base_control, U_switch, settings.max_steps)
            starts = X.shape[0] / picked * size
            # per successor: base, q0, fractions; per start: ptr, L, flat and slice index, lead, the level's values
            # and its flat indices; per slice node: two rows of the window and of its bounds
            need = starts * (52 + per_start * (12 + 4 * (grid.ndim - 1))) + 4 * size * V.dtype.itemsize
            if need > settings.memory_limit or need + V.nbytes > SHARED_MEMORY_SHARE * available_memory(total=True):
                reason = (f"the shared successors would need about {need / 1e9:.1f} GB (memory_limit "
                          f"{settings.memory_limit / 1e9:.1f} GB, values {V.nbytes / 1e9:.1f} GB)")
        if reason is None:
            reason = _invariance_failure(problem, grid, axis, base_control, U_switch, X, _levels_checked(top),
                                         settings.max_steps)
    if reason is not None and want:
        raise ValueError(f"shared_successors=True does not apply: {reason}")
    return reason is None, reason


def _sampled_starts(problem: Problem, grid: Grid, axis: int):
    """(X, picked, size): the start states in G among ``picked`` ones spread evenly over the ``size`` states of
    the top level of ``axis`` (at most SHARED_SAMPLE), on which the level invariance is checked."""
    size = int(np.prod([grid.shape[i] for i in range(grid.ndim) if i != axis]))
    pick = np.unique(np.linspace(0, size - 1, min(size, SHARED_SAMPLE)).astype(np.int64))
    X = level_points(grid, axis, len(grid.axes[axis]) - 1, pick)[1]
    return X[problem.in_G(X)], pick.size, size


def _levels_checked(top: int) -> list:
    """The levels at which the invariance is checked: 0, 1, the middle and the top."""
    return sorted({top, top // 2, 1, 0})


def _clock_invariance(problem: Problem, grid: Grid, axis: int, base_control, U_switch, settings) -> None:
    """clock_axis applies only where the base trajectories and switches are the same at every level (checked, as
    for shared_successors, on sampled starts at levels 0, 1, the middle and the top); raises where they are not."""
    X = _sampled_starts(problem, grid, axis)[0]
    reason = _invariance_failure(problem, grid, axis, base_control, U_switch, X,
                                 _levels_checked(len(grid.axes[axis]) - 1), settings.max_steps)
    if reason is not None:
        raise ValueError(f"clock_axis does not apply: {reason}")


def _successors_per_start(problem: Problem, X: np.ndarray, base_control, U_switch, max_steps: int) -> float:
    """The mean number of switching successors in G per start state of X (its base trajectories simulated)."""
    ptr, pts, _, _ = _base_trajectories(problem, X, base_control, max_steps)
    n = 0
    for u in U_switch:
        n += int(problem.in_G(np.asarray(problem.step(pts, np.broadcast_to(u, (pts.shape[0], problem.p))),
                                         dtype=float)).sum())
    return n / max(X.shape[0], 1)


def _staged(problem: Problem, grid: Grid, base_control, switch, settings, options, backend,
            t_start: float) -> VIResult:
    """Matrix-free base-trajectory VI, one exact pass per resource level of ``stage_axis`` (lowest level first):
    V(x) = max over the base trajectory's states x_k (k = 0, 1, ...) and the switching controls u_j of
    k + 1 + F(f(x_k, u_j)), F interpolating the already final lower levels, and the base exit time itself. Each
    level is one step of the engine (progress, callback, Ctrl-C); the backend's ``staged_level`` runs it, compiled
    where the problem allows."""
    axis = int(settings.stage_axis)
    if not 0 <= axis < grid.ndim:
        raise ValueError(f"stage_axis must be a state index in 0 .. {grid.ndim - 1}, got {axis}")
    if callable(base_control):
        raise ValueError("stage_axis needs a constant base control (the base trajectory must keep the level)")
    U_switch = np.ascontiguousarray(problem.U.points[switch], dtype=np.float64)
    levels = grid.axes[axis]
    meta = _meta(problem, grid, settings, options)
    clocked = False
    if settings.clock_axis is not None:
        from .clocked import clock_applies, clock_values, clocked_pass, clocked_result

        why_not = clock_applies(backend, grid, axis, int(settings.clock_axis))
        clocked = why_not is None
        if not clocked:
            warnings.warn(f"clock_axis: {why_not}; the pass runs level by level (the same values)", stacklevel=3)
    extra = {"longest": np.zeros(1, dtype=np.int64)}
    if clocked:
        V, n0, restored, save_nodes = clock_values(grid, int(settings.clock_axis), settings, options, meta, extra)
    else:
        V, n0, restored = _level_values(grid, settings, options, meta, extra)
    longest = int(restored["longest"][0])
    mapped = V
    V = np.asarray(V)  # the kernels take a plain array (a view of the mapped file where there is one)
    slice_size = grid.size // grid.shape[axis]  # the states of one level
    state = {"m": n0, "longest": longest}

    def saved():
        """The checkpoint's arrays, once the levels (or clock nodes) it counts are on disk."""
        if clocked:
            save_nodes(state["done"])
        else:
            mapped.flush()
        return {"longest": np.array([state["longest"]], dtype=np.int64)}

    if clocked:
        _clock_invariance(problem, grid, axis, np.asarray(base_control, dtype=float), U_switch, settings)
        status, message, n = clocked_pass(problem, grid, np.asarray(base_control, dtype=float), U_switch,
                                          settings, options, backend, V, n0, state, saved, meta)
        return clocked_result(problem, grid, mapped, status, message, n, state, settings, t_start, U_switch)
    t_plan = time.perf_counter()
    shared, why_not = _shared_plan(problem, grid, axis, np.asarray(base_control, dtype=float), U_switch, settings,
                                   backend, V)
    if shared:
        # the compiled construction where its compile (per model and process) is small beside the solve
        succ = SharedSuccessors(problem, grid, axis, np.asarray(base_control, dtype=float), U_switch, settings,
                                backend if grid.size >= SHARED_MIN_STATES else None)
        if succ.L.size:
            state["longest"] = max(state["longest"], int(succ.L.max()))
    t_plan = time.perf_counter() - t_plan

    def step():
        m = state["m"]
        if shared:
            succ.level(backend, V, grid, m)
            state["m"] += 1
            return 0.0, 0.0
        Um = U_switch if m else U_switch[:0]  # at the lowest level every switch leaves G: the base exit time
        # where the backend computes cell maxima, the successors on the level below that cannot raise a start's
        # maximum beyond rounding are skipped
        keywords = staged_bound(backend, V, grid, axis, m - 1) if m else {}
        checked = False
        for c0 in range(0, slice_size, settings.chunk):
            flat, pts = level_points(grid, axis, m, np.arange(c0, min(slice_size, c0 + settings.chunk)))
            keep = problem.in_G(pts)
            idx, pts = flat[keep], np.ascontiguousarray(pts[keep])
            if idx.size == 0:
                continue
            if not checked:
                _check_levels(problem, pts[:: max(1, idx.size // 2000)], axis, levels[m - 1] if m else None,
                              base_control, U_switch)
                checked = True
            best, longest = backend.staged_level(problem, pts, Um, base_control, V, grid, settings.beyond_grid,
                                                 settings.max_steps, **keywords)
            state["longest"] = max(state["longest"], int(longest))
            V[idx] = best
        state["m"] += 1
        return 0.0, 0.0

    n_levels = len(levels)
    monitor = Monitor(options, n_levels, n0, "base-trajectory VI levels", saved, meta, unit="level")
    monitor.errs, monitor.dvs = [0.0] * n0, [0.0] * n0
    stop = Passes(n_levels, f"exact after one pass per level of state {axis} ({n_levels} levels)")
    if n0 >= n_levels:
        status, message, n = Status.CONVERGED, f"resumed a finished pass: {stop.message}", n0
    else:
        status, message, n = iterate(step, stop, n0=n0, max_iter=n_levels, monitor=monitor)
    compiled = getattr(backend, "can_compile_set", None)
    info = {"solver": "base_trajectory_vi", "grid_shape": list(grid.shape), "problem": problem.name,
            "longest_base_trajectory": state["longest"], "switch_controls": int(len(switch)), "matrix_free": True,
            "compiled": bool(problem.jit_dynamics is not None and compiled is not None and compiled(problem.G)),
            "shared_successors": bool(shared), "shared_successors_reason": why_not,
            "shared_successors_bytes": int(succ.nbytes) if shared else 0,
            "shared_successors_setup_s": round(t_plan, 3)}
    return VIResult(problem=problem, grid=grid, values=mapped, status=status, message=message, nit=n,
                    max_error=np.zeros(n), delta_v=np.zeros(n), wall_time=time.perf_counter() - t_start,
                    settings=settings.record(), info=info)


# the per-level pass's bound (the level below's cell maxima) is taken over blocks of cells, the smallest power of 2
# along every axis but the last that keeps it within this many bytes: its look-ups then stay in cache, where a bound
# as large as the level costs about as much as the interpolation it saves (geo-ns nominal, level 5: 22 MB, 95 % of
# the interpolations skipped, no faster; blocks of 2 x 2, 5.6 MB, 93 % skipped, 1.6x faster)
LEVEL_BOUND_BYTES = 8 * 2**20
# ... but never coarser than this many cells along an axis, where the values are so large that a bound within
# LEVEL_BOUND_BYTES would be loose: on the geo-ns dense grid (13.9 GB of values; an 8 MB bound is blocks of 16 x 16
# cells) a clock node far from the horizon, its values no longer saturated, interpolated 17-27 % of its successors
# with blocks of 16 x 16 and 6-11 % with 4 x 4 (79 MB a level), and its replays took 1.2-1.8x longer (the node
# 1.15-1.7x; 4 runs on a shared 2-core machine); 8 x 8 and 2 x 2 (318 MB a level) took 0.9-1.3x the time of 4 x 4,
# as noisy as the machine (benchmarks/bench_level_block.py)
LEVEL_BLOCK_MAX = 4


def level_bound(maxima: np.ndarray, shape, limit: int | None = None) -> tuple:
    """(bound, block) for the per-level pass: ``maxima`` (cell maxima of a level's slice of ``shape`` along every
    axis but the last) reduced over blocks of ``block`` cells, the smallest power of 2 that fits ``limit`` bytes
    (default LEVEL_BOUND_BYTES) or covers every axis but the last, at most LEVEL_BLOCK_MAX (:func:`level_block`)."""
    block = level_block(shape, maxima.itemsize, limit)
    return block_maxima(maxima, shape, block), block


def level_block(shape, itemsize: int, limit: int | None = None) -> int:
    """The block of :func:`level_bound`: the smallest power of 2 whose bound over ``shape`` fits ``limit`` bytes
    (default LEVEL_BOUND_BYTES) at ``itemsize`` bytes a value, or that covers every axis but the last, and at most
    LEVEL_BLOCK_MAX."""
    limit = LEVEL_BOUND_BYTES if limit is None else limit
    block = 1
    widest = min(max([int(q) for q in shape[:-1]], default=1), LEVEL_BLOCK_MAX)
    while block < widest and np.prod(block_shape(shape, block)) * itemsize > limit:
        block *= 2
    return block


def staged_bound(backend, V, grid: Grid, axis: int, level: int) -> dict:
    """The keywords of ``backend.staged_level`` that let it skip the successors on ``level`` of state ``axis``
    that cannot raise a start's maximum: that level's cell maxima of V (final) along every axis of its slice but the
    last, over blocks (:func:`level_bound`); {} where the backend has no ``cell_maxima`` or the grid no other axis."""
    maxima = getattr(backend, "cell_maxima", None)
    if not callable(maxima) or grid.ndim < 2:
        return {}
    shape = [q for i, q in enumerate(grid.shape) if i != axis]
    below = np.take(np.asarray(V).reshape(grid.shape), level, axis=axis).reshape(-1)
    bound, block = level_bound(maxima(below, shape, range(len(shape) - 1)), shape)
    return {"bound": bound, "stage": (axis, level), "block": block}


def _pair_values(V, idx, local, pairs, tsteps, base, frac, offsets, layer: int) -> np.ndarray:
    """The values of a layer's states under fixed maximizing pairs (k, j) (Remark 2.8's frozen pairs, their
    sweeps' limit): v_s = t_k + 1 + sum_c w_c V(corner_c) of (2.57), the corners on the layer's own states being
    unknowns, every other corner's value known (later layers final, 0 outside G). One sparse solve of
    (I - P) v = r."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import MatrixRankWarning, spsolve

    from ..kernels.reference import corner_weights

    M = base.shape[1]
    k, j = pairs // M, pairs % M
    b = base[k, j].astype(np.int64)
    w = corner_weights(frac[k, j], offsets.size)
    w[b < 0] = 0.0
    cols = np.where(b >= 0, b, 0)[:, None] + offsets[None, :]
    loc = local[cols]
    own = (loc >= 0) & (w != 0.0)
    rhs = tsteps[k] + 1.0 + np.where(own, 0.0, w * V[cols]).sum(axis=1)
    rows = np.broadcast_to(np.arange(idx.size)[:, None], own.shape)
    A = sp.identity(idx.size, format="csc") - sp.csc_matrix((w[own], (rows[own], loc[own])),
                                                             shape=(idx.size, idx.size))
    with warnings.catch_warnings():  # a singular system is reported below, by name
        warnings.simplefilter("ignore", MatrixRankWarning)
        v = spsolve(A, rhs)
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise FloatingPointError(f"layer {layer}: the system of the maximizing pairs is singular (pairs that stay in "
                                 "G forever); use layer_solve='sweeps'")
    return v


def _check_layers(problem: Problem, x: np.ndarray, axis: int, base_control, U_switch) -> None:
    """layer_axis applies: the base step and every switching control increase state ``axis``; checked on the
    starts of a layer."""
    ub = base_control(x) if callable(base_control) else np.broadcast_to(base_control, (x.shape[0], problem.p))
    for name, u in [("the base control", np.asarray(ub, dtype=float))] + [
            (f"control {v.tolist()}", np.broadcast_to(v, (x.shape[0], problem.p))) for v in U_switch]:
        Y = np.asarray(problem.step(x, u), dtype=float)
        if np.any(Y[:, axis] <= x[:, axis]):
            raise ValueError(f"{name} does not increase state {axis}: layer_axis does not apply")


def _layered(problem: Problem, grid: Grid, base_control, switch, settings, options, backend,
             t_start: float) -> VIResult:
    """Base-trajectory VI layer by layer of the time axis ``layer_axis``, from the last layer to the first. Every
    successor's time is later than its start's, so a layer's values depend on its own and on later (final) layers
    only: each layer is iterated by its own sweeps of (2.57) over its states (Jacobi or in place, as ``sweep``; or,
    with layer_solve='policy', improving sweeps each followed by the exact values of its pairs, ``_pair_values``),
    from V_0 = its base exit times (Algorithm 2.2), until max |V_n - V_n-1| <= eps, with only that layer's base
    trajectories and successors stored. The fixed point is the one of the global sweeps; the storage is one
    layer's instead of the grid's. Each layer is one step of the engine (progress, callback, Ctrl-C, checkpoint
    of the final layers with the values memory-mapped as in the per-level pass)."""
    axis = int(settings.layer_axis)
    if axis >= grid.ndim:
        raise ValueError(f"layer_axis must be a state index in 0 .. {grid.ndim - 1}, got {axis}")
    U_switch = problem.U.points[switch]
    S, n_layers = grid.size, grid.shape[axis]
    points = grid.points()
    layer_of = (np.arange(S) // grid.strides[axis]) % n_layers
    in_g = problem.in_G(points)
    offsets = corner_offsets(grid.strides, grid.shape)
    meta = _meta(problem, grid, settings, options)
    V, n0, restored = _level_values(grid, settings, options, meta,
                                    {"longest": np.zeros(1, dtype=np.int64),
                                     "sweeps": np.zeros(n_layers, dtype=np.int64),
                                     "failed": np.zeros(n_layers, dtype=np.int64),
                                     "stored": np.zeros(1, dtype=np.int64)})
    mapped = V
    V = np.asarray(V)
    other = V if settings.sweep == "inplace" else V.copy()  # Jacobi: V_n into the other array, then swapped
    # policy iteration: the improving sweep writes the new values and pairs into a second array
    picked = (V.copy() if other is V else other) if settings.layer_solve == "policy" else None
    state = {"n": n0, "longest": int(restored["longest"][0]), "sweeps": restored["sweeps"].copy(),
             "failed": restored["failed"].copy(), "stored": int(restored["stored"][0])}
    stop = Tolerance(settings.eps, settings.threshold, strict=True, label="max |V_n - V_n-1|", unit="sweeps")
    quiet = RunOptions()

    def step():
        layer = n_layers - 1 - state["n"]
        idx = np.nonzero((layer_of == layer) & in_g)[0]
        if idx.size:
            X = points[idx]
            _check_layers(problem, X[:: max(1, idx.size // 2000)], axis, base_control, U_switch)
            ptr_l, pts, tsteps, V0 = _base_trajectories(problem, X, base_control, settings.max_steps)
            base, frac = _successors(problem, grid, pts, switch, settings, where=f" of layer {layer}")
            state["stored"] = max(state["stored"], base.nbytes + frac.nbytes)
            counts = np.zeros(S, dtype=np.int64)
            counts[idx] = np.diff(ptr_l)
            state["longest"] = max(state["longest"], int(counts.max()))
            ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
            active = np.zeros(S, dtype=bool)
            active[idx] = True
            best, frozen = np.zeros(S, dtype=np.int64), np.zeros(S, dtype=bool)
            arrays = [V, other]
            V[idx] = other[idx] = V0
            order = idx.astype(np.int64)

            if settings.layer_solve == "policy":
                arrays = [V, picked]
                local = np.full(S, -1, dtype=np.int64)
                local[idx] = np.arange(idx.size)

            def sweep():
                if settings.layer_solve == "sweeps":
                    e = backend.base_trajectory_sweep(arrays[0], arrays[1], ptr, tsteps, base, frac, offsets,
                                                      active, best, frozen, order)
                    arrays.reverse()
                    return e, e
                # policy iteration: the improving sweep, then the improved pairs' values solved exactly
                e = backend.base_trajectory_sweep(V, arrays[1], ptr, tsteps, base, frac, offsets, active, best,
                                                  frozen, None)
                if e > settings.eps:
                    V[idx] = _pair_values(V, idx, local, best[idx], tsteps, base, frac, offsets, layer)
                else:
                    V[idx] = arrays[1][idx]
                return e, e

            status, _, m = iterate(sweep, stop, n0=0, max_iter=settings.max_iter,
                                   monitor=Monitor(quiet, settings.max_iter, 0, ""))
            if arrays[0] is not V:  # the layer's last iterate into the array that is returned
                V[idx] = arrays[0][idx]
            other[idx] = V[idx]
            state["sweeps"][layer] = m
            if status == Status.DIVERGED:
                return float("nan"), float("nan")
            if status == Status.INTERRUPTED:
                raise KeyboardInterrupt
            state["failed"][layer] = status != Status.CONVERGED
        state["n"] += 1
        return 0.0, 0.0

    def saved():
        mapped.flush()
        return {"longest": np.array([state["longest"]], dtype=np.int64), "sweeps": state["sweeps"],
                "failed": state["failed"], "stored": np.array([state["stored"]], dtype=np.int64)}

    monitor = Monitor(options, n_layers, n0, "base-trajectory VI layers", saved, meta, unit="layer")
    monitor.errs, monitor.dvs = [0.0] * n0, [0.0] * n0
    passes = Passes(n_layers, "")
    if n0 >= n_layers:
        status, message, n = Status.CONVERGED, None, n0  # the message is written below
    else:
        status, message, n = iterate(step, passes, n0=n0, max_iter=n_layers, monitor=monitor)
    total = int(state["sweeps"].sum())
    failed = np.nonzero(state["failed"])[0][::-1]
    if status == Status.CONVERGED and failed.size:
        status = Status.MAX_ITER
        message = (f"layer{'s' if failed.size > 1 else ''} {', '.join(map(str, failed))} did not reach "
                   f"max |V_n - V_n-1| <= {settings.eps:g} in {settings.max_iter} sweeps")
    elif status == Status.DIVERGED:
        message = f"non-finite values in layer {n_layers - n}"
    elif status == Status.CONVERGED:
        message = (f"every layer of state {axis} reached max |V_n - V_n-1| <= {settings.eps:g}; {total} layer "
                   f"sweeps{' (resumed)' if n0 else ''}")
    info = {"solver": "base_trajectory_vi", "grid_shape": list(grid.shape), "problem": problem.name,
            "layer_axis": axis, "sweeps_per_layer": state["sweeps"].tolist(), "longest_base_trajectory":
            state["longest"], "switch_controls": int(len(switch)), "stored_bytes_per_layer_max": state["stored"],
            "equivalent_global_sweeps": round(total / n_layers, 2)}
    return VIResult(problem=problem, grid=grid, values=mapped, status=status, message=message, nit=total,
                    max_error=np.zeros(n), delta_v=np.zeros(n), wall_time=time.perf_counter() - t_start,
                    settings=settings.record(), info=info)
