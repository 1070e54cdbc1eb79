"""VDP 2 (Section 2.6.3.1) solve times, all in the same process:

- base-trajectory VI (Algorithm 2.3, Remark 2.8) against conventional VI on the nominal grid (dissertation, C on
  12 cores: one control 0.5 s base-trajectory, 0.2 s conventional);
- the backward layer pass of conventional VI against global in-place sweeps on a grid of one time step per layer;
- base-trajectory VI by time layers (``layer_axis``) against the global stored sweeps as the study runs them
  (eps = 1e-3, i_th = 150), on the nominal grid: by the layers' own sweeps and by policy iteration; time, sweeps,
  the stored successors (the whole grid's against the largest layer's), peak NumPy memory, the largest difference
  of the values against a tight reference (policy iteration at eps = 1e-9) and the exit time from x0.
  ``--dense`` adds the dense grid by policy iteration only (its stored successors need 37.8 GB; 1,301 s when it
  was measured with another job on the cores).

    python benchmarks/bench_vdp2.py [--repeats 3] [--dense]

Time on idle cores only: the compiled sweeps use both cores, and on busy ones every sweep waits for a descheduled
thread.
"""

from __future__ import annotations

import argparse

import numpy as np
from _timing import median_time, once_time, peak_mb

from dcoc import value_iteration
from dcoc.dp.base_trajectory import base_trajectory_vi
from dcoc.dp.layered import layered_value_iteration
from dcoc.grid import Grid, gd
from dcoc.models.vdp2 import X0, vdp2_grid, vdp2_problem
from dcoc.simulation import simulate

BASE = [0.0, 5.0]  # the base control alpha = 0 (omega = 5)
LAYER_CALLS = {
    "Algorithm 2.3, stored, i_th = 150": dict(i_th=150, max_iter=20_000, memory_limit=12e9),
    "layers by their own sweeps": dict(layer_axis=2, layer_solve="sweeps", max_iter=20_000),
    "layers by policy iteration": dict(layer_axis=2, layer_solve="policy"),
}


def layers_against_stored(problem, grid, repeats):
    """The layer form beside the global stored sweeps (see the module docstring)."""
    print(f"base-trajectory VI by t layers against the stored sweeps, {list(grid.shape)} ({grid.size} states)")
    ref = np.asarray(base_trajectory_vi(problem, grid, base_control=BASE, eps=1e-9, layer_axis=2,
                                        layer_solve="policy").values)
    times = {}
    for label, kw in LAYER_CALLS.items():
        def solve(kw=kw):
            return base_trajectory_vi(problem, grid, base_control=BASE, eps=1e-3, **kw)
        res = solve()
        times[label] = median_time(solve, repeats)
        stored = res.info["stored_bytes_per_layer_max" if "layer_axis" in kw else "stored_bytes"] / 1e9
        gap = float(np.max(np.abs(np.asarray(res.values) - ref)))
        print(f"  {label:<34} {times[label]:8.3f} s {res.iterations:6d} sweeps {res.status:<9} stored {stored:.4f} "
              f"GB, peak {peak_mb(solve):6.1f} MB, max |V - V_ref| {gap:.2e}, exit from x0 "
              f"{simulate(problem, res.policy(), X0, 5000).exit_time}")
    stored_time = times["Algorithm 2.3, stored, i_th = 150"]
    print("  time against the stored sweeps: " + ", ".join(f"{k} {v / stored_time:.2f}x" for k, v in times.items()
                                                           if "layers" in k))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--dense", action="store_true")
    args = ap.parse_args()
    p1, g1 = vdp2_problem("1u"), vdp2_grid("nominal-1u")
    bt = median_time(lambda: base_trajectory_vi(p1, g1, base_control=BASE, i_th=150), args.repeats)
    vi = median_time(lambda: value_iteration(p1, g1, initial=0.0, eps=1e-3, max_iter=20_000), args.repeats)
    print(f"one control, nominal {g1.shape}: base-trajectory {bt:.3f} s, conventional {vi:.3f} s (median of "
          f"{args.repeats}); dissertation 0.5 s and 0.2 s")
    print(f"  peak {peak_mb(lambda: base_trajectory_vi(p1, g1, base_control=BASE, i_th=150)):.1f} MB")
    g = Grid([gd(1.0, 2.0, 21), gd(1.0, 2.0, 21), np.arange(0.0, 1001.0)])
    lay = once_time(lambda: layered_value_iteration(p1, g, 2, eps=1e-3))  # kernels compiled above
    glob = once_time(lambda: value_iteration(p1, g, initial=0.0, eps=1e-3, max_iter=20_000, sweep="inplace"))
    print(f"one time step per layer {g.shape}: layer pass {lay:.2f} s, global in-place sweeps {glob:.2f} s, "
          f"ratio {glob / lay:.1f}x")
    layers_against_stored(p1, g1, args.repeats)
    if args.dense:
        gd_ = vdp2_grid("dense-1u")
        res = base_trajectory_vi(p1, gd_, base_control=BASE, eps=1e-3, layer_axis=2, layer_solve="policy")
        print(f"dense {list(gd_.shape)}: layers by policy iteration {res.wall_time:.0f} s, {res.iterations} sweeps "
              f"({res.info['equivalent_global_sweeps']} global), {res.info['stored_bytes_per_layer_max'] / 1e9:.2f} "
              f"GB stored per layer (the stored sweeps would need 37.8 GB), exit from x0 "
              f"{simulate(p1, res.policy(), X0, 5000).exit_time}")


if __name__ == "__main__":
    main()
