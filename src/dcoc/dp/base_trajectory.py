"""Base-trajectory value iteration, Section 2.5: Algorithms 2.2 and 2.3, the numerical form (2.57).

V_0(x) = tau(x, pi_0), the exit time along the base trajectory (Algorithm 2.2); then
V_n(x) = max over the base trajectory's states x* and the controls u of F_{n-1}(f(x*, u)) + t_{x*}(x), (2.57),
with t_{x*}(x) = t + 1 for the state reached after t base steps, (2.45). With the zero base policy the control
u = 0 is left out of the maximization (Remark 2.6); any other base policy (a constant control or a callable
pi_0(x)) is allowed, and then only a constant base control is left out. After ``i_th`` sweeps the maximizing pair
of each grid state is frozen (Remark 2.8, (2.62)-(2.63)). Sweeps run over all cores (Remark 2.9).

Reading of Algorithm 2.3, line 7: it adds t (starting at 0) where (2.45)-(2.49) add t_{x*}(x) = t + 1; the text's
own definitions are followed here (with "+ t" the switch at x itself would not count the step it takes).
Storage: the successors of every base-trajectory state for every switching control are kept in memory
(sum over the grid of tau(x, pi_0) x (|U| - 1) stencils); ``memory_limit`` refuses grids where that is too much.

Exact resource levels (``stage_axis``): where one state component is a resource on exact grid levels (the GEO
fuel of Section 2.6.3.2) that the base policy leaves unchanged and every switching control lowers by whole levels,
V_n at level m depends only on lower levels, so the iteration is exact after one pass per level ("base-trajectory
VI converges in 11 iterations due to the exact discretization of the variable fuel"). That path is matrix-free:
the base trajectories are simulated level by level (one compiled loop per trajectory, or NumPy lockstep when the
problem has no compiled dynamics) and nothing but the values is stored.
"""

from __future__ import annotations

import time

import numpy as np

from ..grid import Grid
from ..interpolation import ValueFunction, locate
from ..kernels import corner_offsets
from ..kernels.base_trajectory import base_trajectory_sweep
from ..problem import Problem
from .result import VIResult

__all__ = ["base_trajectory_vi"]


def _base_trajectories(problem: Problem, grid: Grid, base, max_steps: int):
    """The base trajectory of every grid state in G: (ptr, points, tsteps, V0)."""
    X = grid.points()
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


def base_trajectory_vi(problem: Problem, grid: Grid, *, base_control=None, eps: float = 1e-3,
                       max_iter: int = 10_000, i_th: int | None = None, max_steps: int = 1_000_000,
                       beyond_grid: str = "clamp", memory_limit: float = 8e9, stage_axis: int | None = None,
                       chunk: int = 400_000, progress: bool = False) -> VIResult:
    """Base-trajectory VI on ``grid`` (time maximization, g = 1).

    base_control : the base policy: None (u = 0, Assumption 2.3), a control vector, or a callable pi_0(x).
    eps : stop when max |V_n - V_{n-1}| < eps (Algorithm 2.3, line 3, over all grid states).
    i_th : freeze the maximizing pair after i_th sweeps (Remark 2.8); None: never.
    stage_axis : a state component on exact resource levels (see the module docstring): one matrix-free pass per
        level, in chunks of ``chunk`` trajectories; ``iterations`` is then the number of levels and i_th has no
        effect (every level is exact when it is computed).
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be a dcoc.Problem, got {type(problem).__name__}")
    if problem.time_varying:
        raise ValueError("base_trajectory_vi needs a time-invariant problem (put the time in the state)")
    if problem.constant_yield != 1.0:
        raise ValueError("base-trajectory VI is for time maximization (g = 1), Section 2.5")
    if grid.ndim != problem.n:
        raise ValueError(f"grid has {grid.ndim} axes but the problem's state has dimension {problem.n}")
    if not eps > 0:
        raise ValueError(f"eps must be > 0, got {eps}")
    if i_th is not None and (int(i_th) != i_th or i_th < 0):
        raise ValueError(f"i_th must be a non-negative integer or None, got {i_th}")
    t_start = time.perf_counter()
    U = problem.U.points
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
    if stage_axis is not None:
        return _staged(problem, grid, base_control, switch, int(stage_axis), max_steps, beyond_grid, chunk,
                       progress, t_start, eps, i_th)
    ptr, pts, tsteps, V0 = _base_trajectories(problem, grid, base_control, max_steps)
    K, M, d = pts.shape[0], switch.size, grid.ndim
    need = K * M * (4 + 4 * d)
    if need > memory_limit:
        raise MemoryError(f"base-trajectory successors need {need / 1e9:.1f} GB (> memory_limit "
                          f"{memory_limit / 1e9:.1f} GB): {K} trajectory states x {M} controls")
    base = np.full((K, M), -1, dtype=np.int32)
    frac = np.zeros((K, M, d), dtype=np.float32)
    for jj, j in enumerate(switch):
        Y = np.asarray(problem.step(pts, np.broadcast_to(U[j], (K, problem.p))), dtype=float)
        inside = problem.in_G(Y)
        if beyond_grid == "zero":
            inside &= np.all((Y >= grid.lower) & (Y <= grid.upper), axis=1)
        b, f = locate(grid, Y)
        b[~inside] = -1
        base[:, jj], frac[:, jj] = b, f
    active = problem.in_G(grid.points())
    offsets = corner_offsets(grid.strides, grid.shape)
    V, Vn = V0.copy(), V0.copy()
    best = np.zeros(grid.size, dtype=np.int64)
    errs, dvs = [], []
    status, message, n = "max_iter", f"max_iter={max_iter} reached before max |V_n - V_n-1| < {eps:g}", 0
    t_build = time.perf_counter() - t_start
    while n < max_iter:
        frozen = i_th is not None and n >= i_th
        e = base_trajectory_sweep(V, Vn, ptr, tsteps, base, frac, offsets, active, best, frozen)
        V, Vn = Vn, V
        n += 1
        errs.append(e)
        dvs.append(e)
        if e < eps:
            status, message = "converged", f"max |V_n - V_n-1| = {e:.3g} < eps = {eps:g} after {n} sweeps"
            break
    settings = {"solver": "base_trajectory_vi", "eps": eps, "i_th": i_th, "grid_shape": list(grid.shape),
                "trajectory_states": int(K), "switch_controls": int(M), "beyond_grid": beyond_grid,
                "build_s": round(t_build, 3), "problem": problem.name,
                "base": "callable" if callable(base_control) else base_control.tolist()}
    return VIResult(problem=problem, grid=grid, values=V, status=status, message=message, iterations=n,
                    max_error=np.asarray(errs), delta_v=np.asarray(dvs), wall_time=time.perf_counter() - t_start,
                    settings=settings)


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


def _staged(problem: Problem, grid: Grid, base_control, switch, axis: int, max_steps: int, beyond_grid: str,
            chunk: int, progress: bool, t_start: float, eps: float, i_th) -> VIResult:
    """Matrix-free base-trajectory VI, one exact pass per resource level of ``axis`` (lowest level first):
    V(x) = max over the base trajectory's states x_k (k = 0, 1, ...) and the switching controls u_j of
    k + 1 + F(f(x_k, u_j)), F interpolating the already final lower levels, and the base exit time itself.
    Runs the compiled kernel when the problem has ``jit_dynamics`` and G is a Box, a Polytope or a Predicate with
    ``jit_fn``; else NumPy lockstep."""
    from ..interpolation import GridArrays
    from ..kernels.base_trajectory import polytope_membership, staged_pass
    from ..sets import Box, Polytope, Predicate, polytope_form

    if not 0 <= axis < grid.ndim:
        raise ValueError(f"stage_axis must be a state index in 0 .. {grid.ndim - 1}, got {axis}")
    if callable(base_control):
        raise ValueError("stage_axis needs a constant base control (the base trajectory must keep the level)")
    U_switch = np.ascontiguousarray(problem.U.points[switch], dtype=np.float64)
    levels = grid.axes[axis]
    V = np.zeros(grid.size)
    others = [i for i in range(grid.ndim) if i != axis]
    slice_shape = tuple(grid.shape[i] for i in others)
    slice_size = int(np.prod(slice_shape))

    def slice_points(m, lo, hi):
        """Flat indices and points of the level-m slice's states lo .. hi - 1 (in grid order)."""
        sub = np.unravel_index(np.arange(lo, hi), slice_shape)
        flat = m * grid.strides[axis] + sum(sub[j] * grid.strides[i] for j, i in enumerate(others))
        pts = np.empty((hi - lo, grid.ndim))
        pts[:, axis] = levels[m]
        for j, i in enumerate(others):
            pts[:, i] = grid.axes[i][sub[j]]
        return flat.astype(np.int64), pts

    G = problem.G
    jit_set = isinstance(G, (Box, Polytope)) or (isinstance(G, Predicate) and G.jit_fn is not None)
    compiled = problem.jit_dynamics is not None and jit_set
    if compiled:
        if isinstance(G, Predicate):
            g_inside = v_inside = G.jit_fn
            if beyond_grid == "zero":
                raise ValueError("beyond_grid='zero' with a Predicate G is not compiled; use 'clamp'")
        else:
            C, b = polytope_form(G)
            g_inside = v_inside = polytope_membership(C, b)
            if beyond_grid == "zero":
                eye = np.eye(problem.n)
                v_inside = polytope_membership(np.vstack([C, eye, -eye]),
                                               np.concatenate([b, grid.upper, -grid.lower]))
        ga = GridArrays.from_grid(grid)
        ub = np.ascontiguousarray(base_control, dtype=np.float64)
    bar = None
    if progress:
        from ..progress import iteration_bar

        bar = iteration_bar(len(levels), desc="base-trajectory VI levels", unit="level")
    longest = 0
    for m, level in enumerate(levels):
        F = ValueFunction(grid, V, problem.G, beyond_grid=beyond_grid)  # the lower levels are final
        Um = U_switch if m else U_switch[:0]  # at the lowest level every switch leaves G: the base exit time
        checked = False
        for c0 in range(0, slice_size, chunk):
            flat, pts = slice_points(m, c0, min(slice_size, c0 + chunk))
            keep = problem.in_G(pts)
            idx, pts = flat[keep], np.ascontiguousarray(pts[keep])
            if idx.size == 0:
                continue
            if not checked:
                _check_levels(problem, pts[:: max(1, idx.size // 2000)], axis, levels[m - 1] if m else None,
                              base_control, U_switch)
                checked = True
            if compiled:
                best = np.zeros(idx.size)
                length = np.zeros(idx.size, dtype=np.int64)
                staged_pass(problem.jit_dynamics, g_inside, v_inside, pts, Um, ub, V,
                            ga.axes, ga.starts, ga.lens, ga.strides, ga.uniform, ga.spacing, ga.offsets,
                            int(max_steps), best, length)
                if np.any(length < 0):
                    raise ValueError(f"{int(np.sum(length < 0))} base trajectories are still in G after max_steps"
                                     f" = {max_steps} (Assumption 2.4 needs a finite exit time)")
                longest = max(longest, int(length.max()))
            else:
                best, k = _lockstep(problem, pts, Um, base_control, F, max_steps)
                longest = max(longest, k)
            V[idx] = best
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    n = len(levels)
    settings = {"solver": "base_trajectory_vi", "eps": eps, "i_th": i_th, "grid_shape": list(grid.shape),
                "stage_axis": axis, "longest_base_trajectory": longest, "switch_controls": int(len(switch)),
                "beyond_grid": beyond_grid, "problem": problem.name, "base": np.asarray(base_control).tolist(),
                "matrix_free": True, "compiled": compiled}
    return VIResult(problem=problem, grid=grid, values=V, status="converged",
                    message=f"exact after one pass per level of state {axis} ({n} levels)", iterations=n,
                    max_error=np.zeros(n), delta_v=np.zeros(n), wall_time=time.perf_counter() - t_start,
                    settings=settings)


def _lockstep(problem: Problem, x: np.ndarray, U_switch, base_control, F, max_steps: int):
    """The NumPy form of the staged pass: all trajectories of a chunk advanced together."""
    alive = np.arange(x.shape[0])
    best = np.zeros(x.shape[0])
    x = x.copy()
    for k in range(max_steps + 1):
        if alive.size == 0:
            return best, k
        if k == max_steps:
            raise ValueError(f"{alive.size} base trajectories are still in G after max_steps = {max_steps} "
                             "(Assumption 2.4 needs a finite exit time)")
        for u in U_switch:
            Y = np.asarray(problem.step(x, np.broadcast_to(u, (x.shape[0], problem.p))), dtype=float)
            best[alive] = np.maximum(best[alive], k + 1.0 + F(Y))
        x = np.asarray(problem.step(x, np.broadcast_to(base_control, (x.shape[0], problem.p))), dtype=float)
        stay = problem.in_G(x)
        best[alive[~stay]] = np.maximum(best[alive[~stay]], k + 1.0)
        alive, x = alive[stay], x[stay]
    return best, max_steps
