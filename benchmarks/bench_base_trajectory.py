"""Algorithm 2.3 as the dissertation computes it (the successors of every base-trajectory state stored, V_0 from
Algorithm 2.2 or, as Section 2.6.4.4 does for rocket-attitude, 1 on K0 and 2 elsewhere, sweeps until
max |V_n - V_{n-1}| < eps, the maximizing pair frozen after i_th sweeps by Remark 2.8: uniform, or rocket-attitude's
"i_th(x) = 8 for all x with m >= 0.77 kg")
beside the exact per-level pass (``stage_axis``: one matrix-free pass per resource level), on rocket-attitude and
geo-ns grids on which the stored form fits in memory, in the same process: time, sweeps, the memory of the stored
successors, and the largest difference of the values.

    python benchmarks/bench_base_trajectory.py [--repeats 1]

The nominal grids (rocket-attitude 1.56e9 states, geo-ns 3.1e7 states with base trajectories of up to 2000 steps)
do not fit the stored form on this machine; there only the per-level pass runs (``dcoc run rocket-attitude``,
``dcoc run geo-ns``), and its time is the one to compare with the dissertation's 439 s and 1871 s.
"""

from __future__ import annotations

import argparse

import numpy as np
from _timing import median_time

from dcoc.dp.base_trajectory import base_trajectory_vi
from dcoc.grid import Grid, gd
from dcoc.models.geo_ns import STEPS, GeoNSModel
from dcoc.models.geo_ns import X0 as GEO_X0
from dcoc.models.rocket_attitude import DT, T_BURN, RocketAttitudeModel, rocket_grid
from dcoc.models.rocket_attitude import X0 as ROCKET_X0


def rocket_i_th(X):
    """Section 2.6.4.4: "i_th(x) = 8 is used for all x with m >= 0.77 kg" (never frozen below)."""
    return np.where(X[:, 4] >= 0.77, 8.0, np.inf)


def compare(name, problem, grid, stage_axis, i_ths, max_steps, repeats, x0, initial="base-exit", sweep="jacobi",
            sweep_axis=None):
    staged = base_trajectory_vi(problem, grid, stage_axis=stage_axis, max_steps=max_steps)
    t_staged = median_time(lambda: base_trajectory_vi(problem, grid, stage_axis=stage_axis, max_steps=max_steps),
                           repeats)
    print(f"{name} {grid.shape} ({grid.size} states): per-level pass {t_staged:.2f} s ({staged.iterations} levels, "
          f"longest base trajectory {staged.info['longest_base_trajectory']} steps)")
    for i_th in i_ths:
        run = (lambda: base_trajectory_vi(problem, grid, i_th=i_th, eps=1e-3, max_iter=2000, max_steps=max_steps,
                                          memory_limit=12e9, initial=initial, sweep=sweep, sweep_axis=sweep_axis))
        stored = run()
        t_stored = median_time(run, repeats)
        K, M = stored.info["trajectory_states"], stored.info["switch_controls"]
        gap = float(np.max(np.abs(stored.values - staged.values)))
        at_x0 = (float(stored.value_function()(x0)), float(staged.value_function()(x0)))
        label = "8 for m >= 0.77 kg" if callable(i_th) else i_th
        how = sweep if sweep_axis is None else f"{sweep} in increasing state {sweep_axis}"
        print(f"  Algorithm 2.3 stored, {how}, V_0 {initial}, i_th = {label}: {t_stored:.2f} s ({stored.iterations} "
              f"sweeps, "
              f"{stored.status}; build {stored.info['build_s']:.1f} s; {K} trajectory states x {M} controls = "
              f"{stored.info['stored_bytes'] / 2**30:.2f} GiB stored), {t_stored / t_staged:.1f}x the per-level "
              f"pass; max |V_stored - V_levels| = {gap:.3g} steps; at the study's x0 {at_x0[0]:.2f} against "
              f"{at_x0[1]:.2f} steps")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    rocket = RocketAttitudeModel().problem()
    steps = int(np.ceil(T_BURN / DT - 1e-9)) + 5
    compare("rocket-attitude", rocket, rocket_grid(5, 5, 160, 8), 4, (None, 8), steps, args.repeats, ROCKET_X0)
    # the dissertation's own computation of Section 2.6.4.4: V_0 = 1 on K0 and 2 elsewhere, i_th(x) per state
    compare("rocket-attitude", rocket, rocket_grid(5, 5, 160, 8), 4, (rocket_i_th,), steps, args.repeats,
            ROCKET_X0, initial="exit-sets")
    # the same in place, in increasing propellant: every lower level is final when a level is reached
    compare("rocket-attitude", rocket, rocket_grid(5, 5, 160, 8), 4, (rocket_i_th,), steps, args.repeats,
            ROCKET_X0, initial="exit-sets", sweep="inplace", sweep_axis=4)
    model = GeoNSModel()
    geo = model.problem()
    grid = Grid([gd(-7400.0, 7400.0, 15), gd(-0.65, 0.65, 15), np.arange(11.0), gd(0.0, float(model.horizon), 60)])
    compare("geo-ns", geo, grid, 2, (None, 30), 2 * model.horizon // STEPS, args.repeats, GEO_X0)


if __name__ == "__main__":
    main()
