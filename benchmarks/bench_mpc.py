"""Per-step solve times of the LP-based MPC (Algorithm 3.3) for the two studies of Section 3.4.1, with the HiGHS
model kept between steps (only bounds and costs change) against rebuilding every LP, in the same process.

Dissertation (MATLAB 2015a, Hybrid Toolbox, i5-6300 laptop): VDP mean 2 ms, worst 7 ms (alpha_LP = 25);
attitude mean 0.33 s, worst 1.14 s (alpha_LP = 50). Prints, over ``--runs`` closed loops, the median of the
per-run mean step time, the worst step, the reuse/rebuild ratio and peak memory (tracemalloc).

    python benchmarks/bench_mpc.py [--runs 5]
"""

from __future__ import annotations

import argparse
import statistics
import tracemalloc

import numpy as np

from dcoc.models.attitude import X0 as XA
from dcoc.models.attitude import attitude_linear_model
from dcoc.models.vdp_linear import X0 as XV
from dcoc.models.vdp_linear import vdp_linear_model
from dcoc.mpc import lp_mpc


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    cases = (("vdp-linear", vdp_linear_model(), XV, 25, (2.0, 7.0)),
             ("attitude-linear", attitude_linear_model(), XA, 50, (330.0, 1140.0)))
    for name, model, x0, alpha, (ref_mean, ref_worst) in cases:
        lp_mpc(model, x0, alpha)  # warm-up
        stats = {}
        for reuse in (True, False):
            means, worst, exits = [], [], set()
            for _ in range(args.runs):
                r = lp_mpc(model, x0, alpha, reuse=reuse)
                means.append(r.mean_step_time)
                worst.append(r.max_step_time)
                exits.add(r.exit_time)
            tracemalloc.start()
            lp_mpc(model, x0, alpha, reuse=reuse)
            peak = tracemalloc.get_traced_memory()[1] / 2**20
            tracemalloc.stop()
            stats[reuse] = (statistics.median(means), float(np.max(worst)), sorted(exits), peak)
        print(f"{name} (alpha_LP = {alpha}); dissertation mean {ref_mean:g} ms, worst {ref_worst:g} ms")
        for reuse, label in ((True, "model kept"), (False, "rebuilt   ")):
            m, w, ex, pk = stats[reuse]
            print(f"  {label}: mean step {1e3 * m:8.2f} ms (median of {args.runs} runs), worst {1e3 * w:8.2f} ms, "
                  f"exit {ex}, peak {pk:.1f} MB")
        print(f"  rebuild / kept: {stats[False][0] / stats[True][0]:.2f}x")


if __name__ == "__main__":
    main()
