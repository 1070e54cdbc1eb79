"""The closed-form LQ solution of Section 6.2 against the numerical TPBVP with the actual disturbance, on the two
orbital cases of Section 6.4, in the same process: medians of build (6.11)/(6.20), solve (6.15) and trajectory
(6.16)/(6.17) times, the numerical TPBVP's (linear shooting with DOP853, rtol 1e-10; the dissertation's ode45 +
fsolve took 7.8 s and 9.3 s), the ratio, and the MPC step of Section 6.4.3 (1.5 / 1.8 ms worst in MATLAB) on
its own. Peak memory by tracemalloc. The disturbance samples are computed once (NRLMSISE-00 calls excluded from
the closed-form times; the numerical TPBVP evaluates d(t) where its integrator needs it, as ode45 did).

    python benchmarks/bench_lq_preview.py [--repeats 7] [--dt 100]
"""

from __future__ import annotations

import argparse

import numpy as np

from _timing import median_time, peak_mb
from dcoc.lq import preview_matrices, solve_lq_preview, solve_tpbvp_numeric
from dcoc.mpc.lq_preview import LQPreviewMPC
from dcoc.studies.lq_orbit import CASES, case_problem


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--dt", type=float, default=100.0)
    args = ap.parse_args()
    for case in CASES:
        orbit, model, problem = case_problem(case)
        x0, T = np.array(CASES[case]["x0"]), orbit.period
        M = preview_matrices(problem, T, args.dt)
        D = model.disturbance(M.t)
        t_build = median_time(lambda: preview_matrices(problem, T, args.dt), args.repeats)
        res = solve_lq_preview(problem, x0, T, D, matrices=M)
        t_solve = median_time(lambda: solve_lq_preview(problem, x0, T, D, matrices=M), args.repeats)
        t_num = median_time(lambda: solve_tpbvp_numeric(problem, x0, T, model.disturbance, t_eval=M.t),
                            max(1, args.repeats // 2))
        mpc = LQPreviewMPC(problem, T, D, matrices=M)
        xs, ks = res.x[:-1], np.arange(mpc.steps)
        steps = [median_time(lambda i=i: mpc(xs[i:i + 1], ks[i:i + 1]), args.repeats) for i in range(mpc.steps)]
        pk_closed = peak_mb(lambda: solve_lq_preview(problem, x0, T, D, dt=args.dt))
        pk_num = peak_mb(lambda: solve_tpbvp_numeric(problem, x0, T, model.disturbance, t_eval=M.t))
        print(f"case {case}: T = {T:.1f} s, dt = {M.dt:.2f} s, nu = {M.nu}, method {M.method!r}")
        print(f"  closed form: build {1e3 * t_build:8.3f} ms, solve + trajectory {1e3 * t_solve:8.3f} ms, "
              f"peak {pk_closed:.2f} MB")
        print(f"  numerical TPBVP: {1e3 * t_num:8.1f} ms, peak {pk_num:.2f} MB; "
              f"numerical / closed form (build + solve): {t_num / (t_build + t_solve):.1f}x")
        print(f"  MPC step (6.15)-(6.17): median {1e3 * np.median(steps):.3f} ms, worst {1e3 * max(steps):.3f} ms")


if __name__ == "__main__":
    main()
