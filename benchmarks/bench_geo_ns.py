"""N-S GEO station keeping (Section 2.6.3.2) solve times: the exact per-fuel-level base-trajectory pass (compiled)
against its NumPy lockstep form, conventional VI by the backward layer pass against global in-place sweeps, all
in the same process. Dissertation (C, 12 cores), nominal grid 75 x 75 x 11 x 500: base-trajectory 1871 s,
conventional 959 s.

    python benchmarks/bench_geo_ns.py [--grid reduced|nominal|25] [--repeats 3]
    python benchmarks/bench_geo_ns.py --levels [--grid reduced|nominal|25]
    python benchmarks/bench_geo_ns.py --clock-jump [--grid reduced|nominal|25]

The nominal grid's base-trajectory solve takes about 1.5 minutes by the clock's nodes on 2 idle cores (95 s on the
machine of 2026-12-24) and 3 minutes level by level (181 s: 16-19 s a level; 256 s before ties with the bound were
skipped, when levels 9-10, whose values saturate at the horizon, took 43-54 s); the layer pass holds one time
layer's operator at a time (peak 0.78 GB; 4.0 GB when it held the whole grid's); its global sweeps
(about 2000 of 31 M states) are not run, only the reduced grid's. ``--levels`` runs only the base-trajectory solve
as ``dcoc run geo-ns`` calls it (the coast past the horizon, i_th = 30, max_steps, by the nodes of t), then level by
level, printing the wall time of every fuel level (level 0 has no switching and includes the compilation), the
ratio and whether the values agree. ``--clock-jump`` runs the study's solve by the nodes of t once and replays every
level of every node's record twice, with the jump over the steps whose line bounds cannot raise a start's maximum
and checking every successor in turn (alternating which goes first), printing both kernels' total times, the ratio,
the successors each looked at and whether their values agree (``25``: a 25 x 25 x 11 x 2500 grid, the dense
grid's clock).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _timing import median_time, once_time, peak_mb

from dcoc import Problem, value_iteration
from dcoc.dp.base_trajectory import base_trajectory_vi
from dcoc.dp.layered import layered_value_iteration
from dcoc.grid import Grid, gd
from dcoc.kernels import get_backend
from dcoc.models.geo_ns import STEPS, X0, GeoNSModel, geo_ns_grid


def _reduced_grid() -> Grid:
    return Grid([gd(-7400.0, 7400.0, 15), gd(-0.65, 0.65, 15), np.arange(11.0), gd(0.0, 120000.0, 60)])


def _grid(which: str) -> Grid:
    """The grid that ``--grid`` names: reduced, nominal, or 25 (25 x 25 x 11 x 2500, the dense grid's clock)."""
    if which == "nominal":
        return geo_ns_grid("nominal")
    if which == "25":
        return Grid([gd(-7400.0, 7400.0, 25), gd(-0.65, 0.65, 25), np.arange(11.0),
                     gd(0.0, float(GeoNSModel().horizon), 2500)])
    return _reduced_grid()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--grid", choices=["reduced", "nominal", "25"], default="reduced")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--levels", action="store_true", help="one solve as the study runs it, timed per fuel level")
    ap.add_argument("--clock-jump", action="store_true", help="the clocked replay with and without its jump")
    args = ap.parse_args()
    if args.levels:
        return time_levels(args.grid)
    if args.clock_jump:
        return time_clock_jump(args.grid)
    model = GeoNSModel()
    problem = model.problem()
    reduced = _reduced_grid()
    reps = args.repeats if args.grid == "reduced" else 1
    grid = _grid(args.grid)
    bt = median_time(lambda: base_trajectory_vi(problem, grid, stage_axis=2), reps)
    bt_clock = median_time(lambda: base_trajectory_vi(problem, grid, stage_axis=2, clock_axis=3), reps)
    lay = median_time(lambda: layered_value_iteration(problem, grid, 3, eps=1e-3), reps)
    print(f"{args.grid} grid {grid.shape}: base-trajectory (compiled) level by level {bt:.2f} s, by the clock's "
          f"nodes {bt_clock:.2f} s ({bt / bt_clock:.2f}x), conventional VI by the layer pass {lay:.2f} s (median of "
          f"{reps}); dissertation nominal 1871 s and 959 s")
    print(f"  peak: base-trajectory {peak_mb(lambda: base_trajectory_vi(problem, reduced, stage_axis=2)):.1f} MB, "
          f"layer pass {peak_mb(lambda: layered_value_iteration(problem, reduced, 3, eps=1e-3)):.1f} MB "
          f"(reduced grid)")
    numpy_problem = Problem(problem.dynamics, problem.G, problem.U, name="geo-ns numpy")
    small = Grid([gd(-7400.0, 7400.0, 9), gd(-0.65, 0.65, 9), np.arange(11.0), gd(0.0, 120000.0, 30)])
    fast = median_time(lambda: base_trajectory_vi(problem, small, stage_axis=2), args.repeats)
    ref = once_time(lambda: base_trajectory_vi(numpy_problem, small, stage_axis=2))
    print(f"base-trajectory pass {small.shape}: compiled {fast:.2f} s, NumPy lockstep {ref:.2f} s, "
          f"ratio {ref / fast:.1f}x")
    glob = once_time(lambda: value_iteration(problem, reduced, initial=0.0, eps=1e-3, max_iter=50_000, sweep="inplace"))
    lay_r = median_time(lambda: layered_value_iteration(problem, reduced, 3, eps=1e-3), args.repeats)
    print(f"conventional VI {reduced.shape}: layer pass {lay_r:.2f} s, global in-place sweeps {glob:.2f} s, "
          f"ratio {glob / lay_r:.1f}x")


def time_levels(which: str) -> None:
    """One base-trajectory solve with the study's settings (by the clock's nodes, ``clock_axis=3``), then the same
    solve level by level, with the wall time of every fuel level from the callback: the two times, the ratio and
    whether the values are the same bit for bit."""
    model = GeoNSModel(coast_steps=60_000)
    grid = _grid(which)
    kw = dict(stage_axis=2, i_th=30, max_steps=2 * model.horizon // STEPS)
    clocked = base_trajectory_vi(model.problem(), grid, clock_axis=3, **kw)
    print(f"{which} grid {grid.shape}, by the clock's nodes (as the study runs it): {clocked.status} in "
          f"{clocked.wall_time:.1f} s, V(x0) = {float(clocked.value_function()(X0)):.3f} steps", flush=True)
    marks = [time.perf_counter()]

    def level_done(n, _):
        marks.append(time.perf_counter())
        print(f"  level {n - 1}: {marks[-1] - marks[-2]:.1f} s", flush=True)

    res = base_trajectory_vi(model.problem(), grid, callback=level_done, **kw)
    same = np.array_equal(np.asarray(res.values), np.asarray(clocked.values))
    print(f"level by level: {res.status} in {res.wall_time:.1f} s; the clock's nodes "
          f"{res.wall_time / clocked.wall_time:.2f}x faster, the same values bit for bit: {same}; dissertation "
          f"nominal 1871 s")


class _BothReplays:
    """The numba backend whose clock_replay runs each replay with and without the jump, times both, checks that
    they agree and returns one (so the solve goes on as usual)."""

    def __init__(self):
        self._be = get_backend("numba")
        self.time = {True: 0.0, False: 0.0}
        self.seen = {True: 0, False: 0}
        self.calls, self.same = 0, True

    def __getattr__(self, name):
        return getattr(self._be, name)

    def clock_replay(self, rec, V, m, bound=None, line=None):
        out = {}
        for jump in ((True, False) if self.calls % 2 else (False, True)):
            before = rec.get("replayed", 0)
            t = time.perf_counter()
            out[jump] = self._be.clock_replay(rec, V, m, bound, line, jump=jump)
            self.time[jump] += time.perf_counter() - t
            self.seen[jump] += rec["replayed"] - before
        self.calls += 1
        self.same &= bool(np.array_equal(out[True], out[False]))
        return out[True]


def time_clock_jump(which: str) -> None:
    model = GeoNSModel(coast_steps=60_000)
    grid = _grid(which)
    both = _BothReplays()
    res = base_trajectory_vi(model.problem(), grid, stage_axis=2, clock_axis=3, i_th=30,
                             max_steps=2 * model.horizon // STEPS, backend=both)
    t_j, t_p = both.time[True], both.time[False]
    print(f"{which} grid {grid.shape}, {both.calls} replays ({res.status}, {res.wall_time:.1f} s in all): with the "
          f"jump {t_j:.1f} s, every successor in turn {t_p:.1f} s ({t_p / t_j:.2f}x); successors looked at "
          f"{both.seen[True]:.3e} against {both.seen[False]:.3e} ({both.seen[True] / both.seen[False]:.1%}); the "
          f"same values bit for bit: {both.same}")


if __name__ == "__main__":
    main()
