"""Tree-based SMPC timings (Chapter 5): tree building (Algorithm 5.1) for N = 1000 against a naive reference
(a linear scan of the candidate list instead of a heap), and per-step SMPC times (Steps 4-14 of Algorithm 5.2)
for (5.43) at N = 100, 300, 500 and for ACC at N = 100, over closed loops from x0; and the MILPs of an ACC closed
loop on the persistent-0.95 chain (100-step trees) solved from the zero controls (the driving SMPCs' path,
``SMPCController(zero_start=True)``) against HiGHS from scratch (the default), the same programs in one process.

Dissertation (MATLAB 2015a, Hybrid Toolbox, laptop): ACC N = 100 mean 5 ms, worst 60 ms; (5.43) grows nearly
exponentially with N and reaches t_max = 10 s for N >= 400.

    python benchmarks/bench_smpc.py [--steps 40]
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc

import numpy as np

from dcoc.models import acc
from dcoc.models import smpc_example as S
from dcoc.mathprog import HighsSolver
from dcoc.smpc import SMPCController, build_tree, solve_from_zero


def naive_tree(chain, w0, N):
    P = chain.P
    nodes = [(1.0, int(w0), -1)]
    cand = [(1.0 * P[w0, j], j, 0) for j in range(len(chain))]
    while len(nodes) < N + 1:
        k = max(range(len(cand)), key=lambda i: cand[i][0])
        rho, j, par = cand.pop(k)
        nodes.append((rho, j, par))
        cand += [(rho * P[j, m], m, len(nodes) - 1) for m in range(len(chain))]
    return nodes


def closed_loop_steps(ctl, plant_step, x, w, steps, rng, chain):
    cum = np.cumsum(chain.P, axis=1)
    for t in range(steps):
        u = ctl.control(x, w, t)
        x = plant_step(x, u, w, t)
        w = int(min(np.searchsorted(cum[w], rng.random(), side="right"), len(chain) - 1))
        if not ctl.model.in_G(x, t + 1):
            break
    return ctl.timing()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args()
    chain = S.chain()
    ts = []
    for _ in range(7):
        t = time.perf_counter()
        build_tree(chain, 0, 1000)
        ts.append(time.perf_counter() - t)
    t = time.perf_counter()
    naive_tree(chain, 0, 1000)
    tn = time.perf_counter() - t
    tracemalloc.start()
    build_tree(chain, 0, 1000)
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    tb = statistics.median(ts)
    print(f"tree N = 1000: {1e3 * tb:.2f} ms (median of 7), naive scan {1e3 * tn:.1f} ms, ratio {tn / tb:.1f}x, "
          f"peak {peak:.2f} MB")
    model = S.linear_model()

    def step_543(x, u, w, t):
        return model.step(x, u, t) + S.E[:, 0] * S.W_VALUES[w]

    for N in (100, 300, 500):
        ctl = SMPCController(model, chain, N, t_max=10.0, E=S.E)
        tm = closed_loop_steps(ctl, step_543, S.X0.copy(), S.W0, args.steps, np.random.default_rng(0), chain)
        print(f"(5.43) N = {N}: {tm['steps']} steps, mean {tm['mean_ms']:.1f} ms, worst {tm['worst_ms']:.1f} ms, "
              f"LP fallbacks {tm['lp_fallbacks']}")
    lm, lc = acc.acc_linear_model(), acc.lead_speed_chain()
    ctl = SMPCController(lm, lc, 100, t_max=10.0, E=acc.ACC_E, normalize_leaves=True)

    def step_acc(x, u, w, t):
        return lm.step(x, u, t) + acc.ACC_E[:, 0] * acc.LEAD_SPEEDS[w]

    tm = closed_loop_steps(ctl, step_acc, acc.acc_x0(), 10, args.steps, np.random.default_rng(0), lc)
    print(f"ACC N = 100: {tm['steps']} steps, mean {tm['mean_ms']:.1f} ms, worst {tm['worst_ms']:.1f} ms "
          "(dissertation: mean 5 ms, worst 60 ms)")
    zero_start_against_cold(lm, args.steps)


def zero_start_against_cold(lm, steps):
    """The MILPs (5.27) met along an ACC closed loop on the persistent-0.95 chain, each solved from the zero
    controls and from scratch: medians per program, the ratio, and the largest objective difference."""
    chain = acc.lead_speed_chain("persistent-0.95")
    ctl = SMPCController(lm, chain, 100, t_max=10.0, E=acc.ACC_E, normalize_leaves=True)
    progs, solve = [], ctl._solve

    def keep(prog, solver):
        if prog.kind == "milp":
            progs.append(prog)
        return solve(prog, solver)

    ctl._solve = keep

    def step_acc(x, u, w, t):
        return lm.step(x, u, t) + acc.ACC_E[:, 0] * acc.LEAD_SPEEDS[w]

    closed_loop_steps(ctl, step_acc, acc.acc_x0(), 10, steps, np.random.default_rng(0), chain)
    solver = HighsSolver(time_limit=10.0)
    zero, cold, gap = [], [], 0.0
    for prog in progs:
        a, b = solve_from_zero(prog, solver), solver.solve(prog)
        zero.append(a.wall_time)
        cold.append(b.wall_time)
        gap = max(gap, abs(a.objective - b.objective))
    if progs:
        skipped = sum(t == 0.0 for t in zero)
        solved = [(z, c) for z, c in zip(zero, cold) if z > 0.0]
        print(f"ACC N = 100, persistent-0.95 chain, {len(progs)} MILPs: from zero {1e3 * sum(zero):.0f} ms in all, "
              f"from scratch {1e3 * sum(cold):.0f} ms, ratio {sum(cold) / max(sum(zero), 1e-12):.2f}x; {skipped} "
              f"needed no solve (zero controls cost 0); max |objective difference| {gap:.2g}")
        if solved:
            mz, mc = statistics.median(z for z, _ in solved), statistics.median(c for _, c in solved)
            print(f"  the {len(solved)} solved: medians from zero {1e3 * mz:.1f} ms, from scratch {1e3 * mc:.1f} ms, "
                  f"ratio {mc / mz:.2f}x (the MIP start itself)")


if __name__ == "__main__":
    main()
