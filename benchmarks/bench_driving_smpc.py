"""The driving SMPC of Section 5.5.3 per control step, on states of closed loops of the calibrated model (seeded):

- the lane-change MILP (5.51), N = 50, on the states where zero controls leave G: the lane-state form without
  presolve, as the controller solves it (the zero-control point as MIP start), against the printed form with z as
  the controller solved it before (MIP start, HiGHS's defaults) and a plain HiGHS solve of the printed form;
- the one-lane ACC-MILP (5.55), N = 35: HiGHS without presolve (what the hybrid SMPC uses) against HiGHS's defaults;
- the whole step of Algorithm 5.3 and of Algorithm 5.4.

Medians and worst cases over the states, the same optimal objective checked for every pair (to 1e-7).
Dissertation (MATLAB): Algorithm 5.3 mean 81 ms, worst 1.03 s; Algorithm 5.4 mean 17 ms, worst 145 ms.

    python benchmarks/bench_driving_smpc.py [--states 120]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from dcoc.mathprog.solver import HighsSolver
from dcoc.models import driving
from dcoc.models.driving_smpc import gap_bound
from dcoc.montecarlo import monte_carlo
from dcoc.smpc import build_tree_program
from dcoc.smpc.driving import LANE_CHANGE_FORMS, HybridLaneSMPC, LaneChangeSMPC
from dcoc.smpc.programs import solve_from_zero


def closed_loop_states(count: int):
    """(x, w) pairs visited by the hybrid SMPC on the calibrated model (seed 0)."""
    pr = driving.driving_problem(lane_limit=False)
    mc = monte_carlo(pr, HybridLaneSMPC(N=35), driving.driving_x0(lane_limit=False), driving.driving_w0(), runs=8,
                     seed=0, max_steps=200, record=8)
    pairs = [(x, int(w)) for tr in mc.trajectories for x, w in zip(tr.states[:-1], tr.disturbances[:-1])]
    return pairs[:count]


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def compare(solves, times):
    """Time each of ``solves`` (callables returning a SolveOutcome), check they reach the same objective (to 1e-7),
    append the times to ``times`` (one list per solve) and return the outcomes."""
    outs = []
    for fn, ts in zip(solves, times):
        t, out = timed(fn)
        ts.append(t)
        outs.append(out)
    for out in outs[1:]:
        assert abs(out.objective - outs[0].objective) < 1e-7, [o.objective for o in outs]
    return outs


def summary(name, ts):
    ts = 1e3 * np.asarray(ts)
    print(f"  {name:44s} median {statistics.median(ts):8.2f} ms  mean {ts.mean():8.2f}  worst {ts.max():8.2f}")
    return float(np.median(ts)), float(ts.mean())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=120)
    args = ap.parse_args()
    pairs = closed_loop_states(args.states)
    print(f"{len(pairs)} closed-loop states of the hybrid SMPC on the calibrated model")
    lc = LaneChangeSMPC(N=50)
    names = ("lane-state form, no presolve (the controller)", "printed form, MIP start (before)",
             "printed form, plain HiGHS solve")
    times, skipped = [[], [], []], 0
    for x, w in pairs:
        sc, so, vm = x[:3]
        tree = lc.trees(w)
        big = gap_bound((sc, so), vm, int(tree.depth.max()))
        progs = []
        for form in ("lane-state", "printed"):
            factory, root, _ = LANE_CHANGE_FORMS[form]
            m = factory(big=big)
            progs.append(build_tree_program(m.model, tree, root(sc, so, vm), lc.chain.values, kind="milp", E=m.E,
                                            beta=m.weights(0.01), links=m.links))
        if progs[0].c @ progs[0].point(np.zeros((progs[0].n_inner, progs[0].p))) == 0.0:
            skipped += 1  # zero controls cost 0: no solve in either form
            continue
        compare([lambda: solve_from_zero(progs[0], HighsSolver(options={"presolve": "off"})),
                 lambda: solve_from_zero(progs[1], HighsSolver()), lambda: HighsSolver().solve(progs[1])], times)
    print(f"MILP (5.51), N = 50, no time limit, on the {len(pairs) - skipped} of {len(pairs)} states where zero "
          "controls leave G:")
    means = [summary(nm, ts)[1] for nm, ts in zip(names, times)]
    print(f"  ratio of means, before / lane-state form: {means[1] / means[0]:5.2f}x")
    hy = HybridLaneSMPC(N=35)
    off, default = [], []
    for x, w in pairs:
        sc, vm = x[0], x[2]
        tree = hy.trees(w)
        m = hy.follow[0]
        prog = build_tree_program(m.model, tree, [sc, vm], hy.chain.values, kind="milp", E=m.E,
                                  beta=m.weights(0.01))
        compare([lambda: HighsSolver(options={"presolve": "off"}).solve(prog), lambda: HighsSolver().solve(prog)],
                [off, default])
    print("ACC-MILP (5.55), N = 35, lane 1:")
    f = summary("HiGHS without presolve", off)
    p = summary("HiGHS defaults", default)
    print(f"  ratio of means {p[1] / f[1]:5.2f}x")
    print("whole control steps (tree cached, programs built, solved):")
    for name, ctl in (("Algorithm 5.3 (N = 50, t_max = 1 s)", LaneChangeSMPC(N=50)),
                      ("Algorithm 5.4 (N = 35, t_max = 1 s)", HybridLaneSMPC(N=35))):
        for x, w in pairs:
            ctl(x[None, :3], np.array([0]), np.array([w]))
        summary(name, [r.wall_time for r in ctl.records])
        print(f"  {'':44s} fallbacks {ctl.timing()['fallbacks']} of {len(pairs)}")


if __name__ == "__main__":
    main()
