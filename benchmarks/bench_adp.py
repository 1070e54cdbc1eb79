"""ADP with Kriging on LEO 2 (Section 2.6.2.2, Algorithm 2.1), all in the same process:

- one ADP iteration on the study's first training set (GD(a, b, [3, 3, 0, 3, 3]) union lhs(250), SMT KRG with the
  linear term and abs_exp, theta fitted once): the batched residual (every successor of every training point and
  control predicted at once, the package's path) beside a plain per-point Python loop that steps the model and calls
  SMT's own ``predict_values`` for one successor at a time; then the refit, which both share;
- the closed loop with the GP policy from the 300 km circular orbit (m_0 = 4.04 kg): ``dcoc.simulate``'s compiled
  loop (the Kriging predictor compiled with the dynamics) and its NumPy loop (``compiled=False``, the batched
  predictor called each step) beside a per-step Python loop of the same argmax with ``predict_values``, per step
  (the slower loops run a prefix of the horizon; the study's horizon, about 31 days, is 1.34 million steps of 2 s).

The paths must agree: the benchmark prints the largest difference of the residuals and the first step at which
each closed loop parts from the reference by more than 1e-9 relative (none expected). Peak NumPy memory
(tracemalloc) is printed for each path.

    python benchmarks/bench_adp.py [--repeats 5] [--steps 100000] [--ref-steps 2000] [--full]

``--full`` runs the compiled closed loop over the whole 31-day horizon once.
"""

from __future__ import annotations

import argparse

import numpy as np
from _timing import median_time, peak_mb, timed

from dcoc.approximators import Kriging
from dcoc.dp import adp_value_iteration, training_set
from dcoc.models.leo import DT2, M2_0, circular_orbit, leo2_box, leo2_problem
from dcoc.simulation import simulate

DAY = 86400.0


def reference_q(problem, policy, krg, x) -> np.ndarray:
    """g(x, u) + V~(f(x, u)) for every control, one successor and one SMT prediction at a time."""
    lo, hi = policy.box
    q = np.empty(len(problem.U))
    for j, u in enumerate(problem.U.points):
        y = np.asarray(problem.step(x[None], u[None], None))[0]
        inside = bool(problem.in_G(y[None])[0]) and bool(np.all((y >= lo) & (y <= hi)))
        v = float(krg._model.predict_values(y[None]).ravel()[0]) if inside else 0.0
        q[j] = float(problem.yield_value(x[None], u[None])[0]) + v
    return q


def reference_residual(problem, policy, krg, X, V) -> np.ndarray:
    """e_n (2.25) point by point."""
    return np.array([reference_q(problem, policy, krg, x).max() for x in X]) - V


def reference_loop(problem, policy, krg, x0, steps) -> np.ndarray:
    """The greedy closed loop step by step (ties to the smallest ||u||, as the policy breaks them)."""
    X = np.empty((steps + 1, problem.n))
    X[0] = x = np.asarray(x0, float)
    for t in range(steps):
        if not problem.in_G(x[None])[0]:
            return X[:t + 1]
        q = reference_q(problem, policy, krg, x)
        order = policy.order
        j = order[int(np.argmax(q[order] >= q.max() - policy.tie_tol))]
        x = np.asarray(problem.step(x[None], problem.U.points[j][None], None))[0]
        X[t + 1] = x
    return X


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--nlhs", type=int, default=250)
    ap.add_argument("--iterations", type=int, default=200, help="ADP iterations before timing (a non-trivial V~)")
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--ref-steps", type=int, default=2000)
    ap.add_argument("--full", action="store_true")
    args = ap.parse_args()
    problem = leo2_problem()
    a, b = leo2_box()
    X = training_set(a, b, [3, 3, 3, 3], args.nlhs, seed=0)
    krg = Kriging(correlation="abs_exp", optimize="first", seed=0)
    res = adp_value_iteration(problem, X, krg, gain=1.8, eps=0.5, initial=1.0, max_iter=args.iterations,
                              beyond_training="zero")
    policy, V = res.policy(), res.values
    N, M = X.shape[0], len(problem.U)
    print(f"LEO 2 ADP, {N} training points x {M} controls, after {res.nit} iterations ({res.status})")

    def fast_residual():
        return policy.q_values(X).max(axis=1) - V

    fast = median_time(fast_residual, args.repeats)
    ref, e_ref = timed(lambda: reference_residual(problem, policy, krg, X, V))
    gap = float(np.max(np.abs(fast_residual() - e_ref)))
    fit = median_time(lambda: krg.fit(X, V), args.repeats)  # theta kept: the fit of every later iteration
    print(f"  residual e_n: batched {fast * 1e3:.2f} ms (median of {args.repeats}), per-point reference "
          f"{ref * 1e3:.1f} ms, ratio {ref / fast:.0f}x; max |difference| {gap:.2e}; "
          f"peak {peak_mb(fast_residual):.1f} MB")
    print(f"  refit (SMT, theta kept) {fit * 1e3:.2f} ms: one iteration {(fast + fit) * 1e3:.2f} ms against "
          f"{(ref + fit) * 1e3:.1f} ms, ratio {(ref + fit) / (fast + fit):.1f}x")

    x0 = circular_orbit(300e3, M2_0)
    steps, horizon = args.steps, int(31 * DAY / DT2)
    ref_loop, ref_states = timed(lambda: reference_loop(problem, policy, krg, x0, args.ref_steps))
    per_ref = ref_loop / (len(ref_states) - 1)
    print(f"  closed loop, per-step reference: {per_ref * 1e6:.0f} us a step ({len(ref_states) - 1} steps); "
          f"31 days ({horizon} steps) about {per_ref * horizon / 3600:.1f} h")
    for label, compiled, n_steps in (("compiled loop", True, steps), ("NumPy loop", False, args.ref_steps * 10)):
        traj = simulate(problem, policy, x0, args.ref_steps, compiled=compiled)  # warm-up; the states to compare
        loop = median_time(lambda: simulate(problem, policy, x0, n_steps, compiled=compiled),
                           max(1, args.repeats // 2))
        n = min(len(ref_states), len(traj.states))
        diff = np.nonzero(np.any(np.abs(ref_states[:n] - traj.states[:n]) > 1e-9 * np.abs(ref_states[:n]), 1))[0]
        per = loop / n_steps
        peak = peak_mb(lambda: simulate(problem, policy, x0, 5000, compiled=compiled))
        print(f"  {label}: {per * 1e6:.1f} us a step ({n_steps} steps in {loop:.2f} s), ratio {per_ref / per:.1f}x "
              f"to the reference; parts from it at step {int(diff[0]) if diff.size else 'none'} of {n - 1}; "
              f"31 days about {per * horizon / 60:.2f} min; peak {peak:.1f} MB for 5000 steps")
    if args.full:
        t, full = timed(lambda: simulate(problem, policy, x0, horizon))
        print(f"  full horizon: {t / 60:.2f} min, exit after {full.exit_time * DT2 / DAY:.2f} days")


if __name__ == "__main__":
    main()
