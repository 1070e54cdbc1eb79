"""The driving problem of Section 4.5.4 on the largest grid of Table 4.3 (8 x 8 x 4 x 8 nodes, 25 speed pairs,
6 controls, 7 modes): one Jacobi sweep of (4.60) by the compiled kernel (which takes the expectation over w' at the
nodes once per sweep, a matrix product, and interpolates after) against the NumPy reference backend, in the same
process; a Monte-Carlo batch of the greedy policy on the model; SUMO steps per second (libsumo, 15 cars, the
scene observed every step) and SUMO episodes per second (that policy driving the ego in SUMO until it leaves G, the
closed loop of the studies). Medians, ratios and peak memory (tracemalloc, NumPy allocations).

    python benchmarks/bench_driving.py [--repeats 9]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _timing import median_time, peak_mb

from dcoc.dp.stochastic import stochastic_value_iteration
from dcoc.kernels import GainState, get_backend
from dcoc.models import driving
from dcoc.montecarlo import monte_carlo
from dcoc.stochastic_operator import StochasticOperator


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    problem = driving.driving_problem()
    grid = driving.driving_grid(8)
    op = StochasticOperator(problem, grid)
    nW = len(problem.disturbance)
    rng = np.random.default_rng(0)
    active = op.value_in_G
    V = np.where(active, rng.uniform(0, 500, grid.size * nW), 0.0)
    out, ref = np.empty_like(V), np.empty_like(V)
    gain = GainState.unit()
    fast, reference = get_backend("numba"), get_backend("numpy")

    def compiled():
        op.sweep(fast, V, out, active, gain)

    def numpy_sweep():
        op.sweep(reference, V, ref, active, gain)

    compiled()
    numpy_sweep()
    tc = median_time(compiled, args.repeats)
    tn = median_time(numpy_sweep, max(3, args.repeats // 3))
    print(f"driving 8^3 grid: {grid.size * nW} states x {len(problem.U)} controls x {problem.n_modes} modes")
    print(f"  compiled Jacobi sweep {1e3 * tc:9.2f} ms  (peak {peak_mb(compiled):7.2f} MB)")
    print(f"  NumPy reference       {1e3 * tn:9.2f} ms  (peak {peak_mb(numpy_sweep):7.2f} MB)")
    print(f"  ratio {tn / tc:6.1f}x, max |difference| {float(np.max(np.abs(out - ref))):.2e}")

    sol = stochastic_value_iteration(problem, grid, operator=op, gain=1.0, initial=0.0, sweep="jacobi", max_iter=300)
    policy = sol.policy()
    runs = 2000
    t0 = time.perf_counter()
    mc = monte_carlo(problem, policy, driving.driving_x0(), driving.driving_w0(), runs=runs, seed=0, max_steps=5000)
    t = time.perf_counter() - t0
    steps = float(mc.exit_times.sum())
    print(f"  Monte Carlo: {runs} runs, {steps:.0f} steps in {t:.2f} s ({steps / t:,.0f} steps/s)")

    from dcoc.traffic import TrafficSimulation

    with TrafficSimulation() as sim:
        sim.reset(seed=0)
        n = 2000
        t0 = time.perf_counter()
        for k in range(n):
            sim.step(0.0, 0)
            if sim.near_road_end:
                break
        t = time.perf_counter() - t0
    print(f"  SUMO: {k + 1} steps in {t:.2f} s ({(k + 1) / t:,.0f} steps/s, scene observed every step)")

    from dcoc.traffic import sumo_closed_loop

    episodes = 20
    ep = sumo_closed_loop(problem, policy, episodes=episodes, seed=1000)
    print(f"  SUMO closed loop: {episodes} episodes of the greedy policy, {ep.exit_times.sum():.0f} s driven, in "
          f"{ep.wall_time:.2f} s ({episodes / ep.wall_time:.2f} episodes/s, "
          f"{ep.exit_times.sum() / ep.wall_time:,.0f} steps/s, policy {1e3 * np.mean(ep.step_times):.2f} ms/step)")


if __name__ == "__main__":
    main()
