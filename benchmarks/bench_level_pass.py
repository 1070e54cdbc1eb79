"""The base-trajectory level pass (``base_trajectory_vi(..., stage_axis=...)``) counted and timed on one resource
level of the nominal grids of rocket-attitude (29 x 29 x 17 x 17 x 160 x 40) and geo-ns (75 x 75 x 11 x 500).

The operation count is computed independently of the compiled pass, with the model's NumPy step on the level's
start states: base-trajectory steps per start state, switching successors evaluated, those interpolated (inside
V's domain), and the interpolation corners each needs (2^k for its k axes that are not exactly on a grid node: the
resource level always is, other axes where the dynamics keep them on a node). The compiled pass runs the same
start states; its rate (interpolations and corner gathers per second) is set against the machine's measured peak
for the same gathers: a compiled loop that sums random entries of an array as large as the values the level reads
(the two lower levels and one, the worst case), and of a 1 MiB one (cache resident, the best case). The NumPy
lockstep pass (the reference backend) runs a subsample of the same starts in the same process.

    python benchmarks/bench_level_pass.py [--model rocket|geo|both] [--repeats 3] [--level L] [--solved]

The whole solve is about the level's time times the number of levels (the lowest level has no switching).

With ``--solved``, geo-ns's levels up to the one timed are first solved by the per-level pass and the level is timed
on those values, also with the bound the solve uses (the level below's cell maxima over blocks of cells, and
first their largest value per node of the last axis, which skip the successors that cannot raise a start's
maximum beyond the rounding of their interpolation): its time, the ratio, and the largest relative amount by
which its values lie below the plain pass's (never above; a few units in the last place at most).

Where the other axes move alike at every level (rocket-attitude; ``shared_successors``), the base trajectories and
switches of the level's starts are also stored once and the level evaluated from them, beside the pass above in the
same process: the time to store them (once for all levels), a level's time, the ratio and the largest difference
of the values (float32 fractions); and the same level with the bounds that skip the successors that cannot raise a
start's maximum (the previous level's best successors evaluated first), which give the same values to within
rounding. For these, the
levels below the one timed are first solved by the shared pass, so that every form meets the values of the solve
(the skipping depends on them; on random values it skips far less).
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from _timing import median_time

from dcoc.dp.base_trajectory import SharedSuccessors, base_trajectory_vi, staged_bound
from dcoc.dp.settings import BaseTrajectorySettings
from dcoc.grid import Grid
from dcoc.interpolation import locate
from dcoc.kernels import get_backend
from dcoc.kernels.cpu import EXACT_TOL
from dcoc.models.geo_ns import STEPS, GeoNSModel, geo_ns_grid
from dcoc.models.rocket_attitude import DT, T_BURN, RocketAttitudeModel, rocket_grid


@numba.njit(parallel=True)
def _below_by(got, plain) -> str:
    """How far a bounded pass's values lie below the plain pass's: the largest relative amount, and whether any lies
    above (it never should)."""
    got, plain = np.asarray(got, dtype=float), np.asarray(plain, dtype=float)
    gap = float(np.max((plain - got) / np.maximum(np.abs(plain), 1.0))) if plain.size else 0.0
    return f"at most {gap:.1e} relative ({int(np.sum(got != plain))} of {plain.size} differ, " \
           f"{int(np.sum(got > plain))} above)"


def _gather_sum(V, idx, nthreads):
    part = np.zeros(nthreads)
    size = (idx.shape[0] + nthreads - 1) // nthreads
    for t in numba.prange(nthreads):
        s = 0.0
        for i in range(t * size, min(idx.shape[0], (t + 1) * size)):
            s += V[idx[i]]
        part[t] = s
    return part.sum()


def gather_peak(footprint: int, n: int = 20_000_000, repeats: int = 3) -> float:
    """Nanoseconds per random gather (all threads) from an array of ``footprint`` float64 values."""
    V = np.random.default_rng(0).random(footprint)
    idx = np.random.default_rng(1).integers(0, footprint, n)
    return median_time(lambda: _gather_sum(V, idx, numba.get_num_threads()), repeats) / n * 1e9


def level_points(problem, grid: Grid, axis: int, level: int) -> np.ndarray:
    """The grid states of one level of ``axis`` that lie in G, in grid order."""
    axes = [grid.axes[i] if i != axis else grid.axes[i][level:level + 1] for i in range(grid.ndim)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, grid.ndim)
    return np.ascontiguousarray(pts[problem.in_G(pts)])


def _exact_axes(grid: Grid, Y: np.ndarray) -> np.ndarray:
    """Per point and axis: whether the coordinate is on a grid node (the compiled pass's rule, within EXACT_TOL of
    a cell, after clamping onto the grid as the pass's beyond_grid='clamp' does)."""
    _, f = locate(grid, Y)
    return (f <= EXACT_TOL) | (f >= 1 - EXACT_TOL)


def count(problem, grid: Grid, pts: np.ndarray, U_switch: np.ndarray, max_steps: int) -> dict:
    """Base-trajectory steps, switching successors, interpolations and corners for the start states ``pts``,
    by the NumPy step (zero base control), independently of the compiled pass. With beyond_grid='clamp' (the
    default, as run here) every successor in G is interpolated, one beyond the grid at its clamped point."""
    x = pts.copy()
    alive = np.ones(len(x), dtype=bool)
    steps = np.zeros(len(x), dtype=np.int64)
    n_switch = n_interp = n_corners = 0
    for _ in range(max_steps):
        xa = x[alive]
        if xa.size == 0:
            break
        for u in U_switch:
            Y = problem.step(xa, np.broadcast_to(u, (len(xa), len(u))))
            inside = problem.in_G(Y)
            n_switch += len(xa)
            n_interp += int(inside.sum())
            n_corners += int(np.sum(2 ** np.sum(~_exact_axes(grid, Y[inside]), axis=1)))
        x[alive] = problem.step(xa, np.zeros((len(xa), U_switch.shape[1])))
        steps[alive] += 1
        alive[alive] = problem.in_G(x[alive])
    return {"starts": len(pts), "steps": steps, "switch": n_switch, "interp": n_interp, "corners": n_corners}


def report(name, problem, grid, axis, level, max_steps, repeats, peaks, count_starts, reference_starts,
           shared=False, solved=False):
    backend, reference = get_backend("numba"), get_backend("numpy")
    U = problem.U.points
    U_switch = np.ascontiguousarray(U[np.any(U != 0, axis=1)])
    pts = level_points(problem, grid, axis, level)
    succ = None
    # random values, or, where the levels below are solved by the shared pass, zeros (outside G, as in the solve)
    V = np.zeros(grid.size) if shared else np.random.default_rng(0).uniform(0.0, 100.0, grid.size)
    if solved:  # the levels below solved by the per-level pass itself (on the grid cut above the level)
        t0 = time.perf_counter()
        below = Grid([ax if i != axis else ax[:level + 1] for i, ax in enumerate(grid.axes)])
        Vb = np.asarray(base_trajectory_vi(problem, below, stage_axis=axis, max_steps=max_steps).values)
        V = np.zeros(grid.shape)
        V[(slice(None),) * axis + (slice(0, level + 1),)] = Vb.reshape(below.shape)
        V = V.reshape(-1)
        print(f"{name}: levels 0 .. {level} solved by the per-level pass in {time.perf_counter() - t0:.0f} s")
    if shared:  # the levels below computed by the shared pass: every form is timed on the values the solve meets
        t0 = time.perf_counter()
        succ = SharedSuccessors(problem, grid, axis, np.zeros(U.shape[1]), U_switch,
                                BaseTrajectorySettings(stage_axis=axis, max_steps=max_steps), backend)
        t_build = time.perf_counter() - t0
        t0 = time.perf_counter()
        for m in range(level):
            succ.level(backend, V, grid, m)
        print(f"{name}: levels 0 .. {level - 1} solved by the shared pass in {time.perf_counter() - t0:.0f} s")
    stride = max(1, len(pts) // count_starts)
    c = count(problem, grid, pts[::stride], U_switch, max_steps)  # per start state: a strided subsample suffices
    run = lambda: backend.staged_level(problem, pts, U_switch, np.zeros(U.shape[1]), V, grid, "clamp", max_steps)
    t = median_time(run, repeats)
    sub = pts[:: max(1, len(pts) // reference_starts)]
    t0 = time.perf_counter()
    reference.staged_level(problem, sub, U_switch, np.zeros(U.shape[1]), V, grid, "clamp", max_steps)
    t_ref = (time.perf_counter() - t0) * len(pts) / len(sub)
    S, L = len(pts), c["steps"]
    per = c["starts"]
    threads = backend.threads()
    footprint = int(3 * grid.size // grid.shape[axis])
    print(f"{name} {grid.shape}, level {level} of state {axis} ({S} start states in G, "
          f"{grid.size // grid.shape[axis]} in the slice):")
    print(f"  count per start state: {L.mean():.2f} base-trajectory steps (max {L.max()}), "
          f"{c['switch'] / per:.1f} switching successors ({len(U_switch)} controls a step), "
          f"{c['interp'] / per:.1f} interpolated, {c['corners'] / max(c['interp'], 1):.1f} corners each: "
          f"{c['corners'] / per:.0f} gathers (counted on {per} of the starts)")
    print(f"  compiled pass ({threads} threads): {t:.3f} s = {t / S * 1e9:.0f} ns a start state, "
          f"{t * threads / (c['switch'] * S / per) * 1e9:.1f} core-ns a switching successor (dynamics, membership, "
          f"interpolation); NumPy lockstep reference {t_ref:.1f} s ({t_ref / t:.0f}x)")
    best = None
    if peaks:
        worst, best = gather_peak(footprint), gather_peak(2**17)
        rate = t / (c["corners"] * S / per) * 1e9
        print(f"  gathers: {rate:.2f} ns each (wall, all threads); random gathers take {worst:.2f} ns in "
              f"{footprint * 8 / 2**20:.0f} MiB (the levels read; the pass does better by locality) and {best:.2f} ns "
              f"in 1 MiB (cache resident, the upper bound): the pass reaches {100 * best / rate:.0f} % of that rate")
    print(f"  whole pass: about {t * (grid.shape[axis] - 1):.0f} s ({grid.shape[axis] - 1} levels with switching)")
    if solved:  # the level again, skipping by the level below's cell maxima over blocks (as the solve runs it)
        keywords = staged_bound(backend, V, grid, axis, level - 1)
        bound, block = keywords["bound"], keywords["block"]
        bounded = lambda: backend.staged_level(problem, pts, U_switch, np.zeros(U.shape[1]), V, grid, "clamp",
                                               max_steps, **keywords)
        t_b = median_time(bounded, repeats)
        same = _below_by(bounded()[0], run()[0])
        print(f"  with the bound (the level below's cell maxima over blocks of {block} cells, "
              f"{bound.nbytes / 2**20:.1f} MiB; skipping the successors that cannot raise a start's maximum): "
              f"{t_b:.3f} s, {t / t_b:.2f}x faster than without; values below the plain pass's by {same}")
    if shared:
        args, bounded = succ.inputs(backend, V, grid, level)
        lead = bounded["lead"].copy()  # the previous level's best successors, as the solve has them
        t_sh = median_time(lambda: backend.shared_level(*args), repeats)
        t_b = median_time(lambda: backend.shared_level(*args, bound=bounded["bound"], lead=lead.copy()), repeats)
        got = backend.shared_level(*args)
        same = _below_by(backend.shared_level(*args, bound=bounded["bound"], lead=lead.copy()), got)
        gap = np.max(np.abs(got - run()[0]))
        gathers = succ.base.size * succ.offsets.size  # every corner of the other axes, exact or not
        print(f"  shared successors (stored once for every level, {succ.nbytes / 2**30:.2f} GiB, in {t_build:.1f} s): "
              f"{t_sh:.3f} s a level, {t / t_sh:.1f}x faster than the pass above; {succ.base.size / S:.1f} stored "
              f"successors a start, {succ.offsets.size} gathers each: {t_sh / gathers * 1e9:.2f} ns a gather"
              + (f" ({100 * best / (t_sh / gathers * 1e9):.0f} % of the cache-resident rate)" if peaks else "")
              + f"; max |difference| {gap:.1e} steps (float32 fractions)")
        print(f"  with the bounds (skipping successors that cannot raise a start's maximum): {t_b:.3f} s a level, "
              f"{t_sh / t_b:.2f}x faster than without; values below the unbounded ones by {same}; whole pass about "
              f"{t_build + t_b * (grid.shape[axis] - 1):.0f} s at this level's rate")
        del succ


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", choices=["rocket", "geo", "both"], default="both")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--level", type=int, default=None, help="the resource level (default: the middle one)")
    ap.add_argument("--no-peaks", action="store_true")
    ap.add_argument("--solved", action="store_true", help="geo-ns: time the level on the solve's values (the levels "
                    "below solved first, about 10 minutes), with and without the bound")
    args = ap.parse_args()
    if args.model in ("rocket", "both"):
        grid = rocket_grid()
        report("rocket-attitude", RocketAttitudeModel().problem(), grid, 4,
               args.level if args.level is not None else 80, int(np.ceil(T_BURN / DT - 1e-9)) + 5, args.repeats,
               not args.no_peaks, 200_000, 20_000, shared=True)
    if args.model in ("geo", "both"):
        model = GeoNSModel(coast_steps=60_000)  # as the study builds it
        grid = geo_ns_grid("nominal")
        report("geo-ns", model.problem(), grid, 2, args.level if args.level is not None else 5,
               2 * model.horizon // STEPS, args.repeats, not args.no_peaks, 5_000, 2_000, solved=args.solved)


if __name__ == "__main__":
    main()
