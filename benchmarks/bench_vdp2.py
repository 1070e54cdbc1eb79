"""VDP 2 (Section 2.6.3.1) solve times: base-trajectory VI (Algorithm 2.3, Remark 2.8) against conventional VI on
the nominal grids, and the backward layer pass against global in-place sweeps on a grid of one time step per
layer, all in the same process. Dissertation (C, 12 cores): one control 0.5 s base-trajectory, 0.2 s conventional.

    python benchmarks/bench_vdp2.py [--repeats 3]
"""

from __future__ import annotations

import argparse

import numpy as np
from _timing import median_time, once_time, peak_mb

from dcoc import value_iteration
from dcoc.dp.base_trajectory import base_trajectory_vi
from dcoc.dp.layered import layered_value_iteration
from dcoc.grid import Grid, gd
from dcoc.models.vdp2 import vdp2_grid, vdp2_problem


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    p1, g1 = vdp2_problem("1u"), vdp2_grid("nominal-1u")
    bt = median_time(lambda: base_trajectory_vi(p1, g1, base_control=[0.0, 5.0], i_th=150), args.repeats)
    vi = median_time(lambda: value_iteration(p1, g1, initial=0.0, eps=1e-3, max_iter=20_000), args.repeats)
    print(f"one control, nominal {g1.shape}: base-trajectory {bt:.3f} s, conventional {vi:.3f} s (median of "
          f"{args.repeats}); dissertation 0.5 s and 0.2 s")
    print(f"  peak {peak_mb(lambda: base_trajectory_vi(p1, g1, base_control=[0.0, 5.0], i_th=150)):.1f} MB")
    g = Grid([gd(1.0, 2.0, 21), gd(1.0, 2.0, 21), np.arange(0.0, 1001.0)])
    lay = once_time(lambda: layered_value_iteration(p1, g, 2, eps=1e-3))  # kernels compiled above
    glob = once_time(lambda: value_iteration(p1, g, initial=0.0, eps=1e-3, max_iter=20_000, sweep="inplace"))
    print(f"one time step per layer {g.shape}: layer pass {lay:.2f} s, global in-place sweeps {glob:.2f} s, "
          f"ratio {glob / lay:.1f}x")


if __name__ == "__main__":
    main()
