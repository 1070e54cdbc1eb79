"""One stochastic value-iteration sweep (4.60) of the ACC problem (Section 4.6.3: 15 x 10 grid, 21 lead speeds,
5 controls, 2 modes) and of the same problem on a grid 10 times finer per axis (150 x 100, 100 times the states).

Times, in the same process, the compiled kernel (the ``numba`` backend, Jacobi order) and the package's NumPy
reference backend on the same sweep (gather the 2^d corners, weight them, multiply by the transition rows, sum over
modes, max over controls), checks that both give the same iterate, and prints medians, the ratio and peak memory
(tracemalloc, NumPy allocations). Then the greedy policy's value F(x, w') at 10,000 located successors for all
21 lead speeds (``interpolate_rows``, what a Monte-Carlo step of the DP policy spends most of its time on),
compiled against the NumPy reference, bit for bit.

    python benchmarks/bench_stochastic_sweep.py [--repeats 15]
"""

from __future__ import annotations

import argparse

import numpy as np
from _timing import median_time, peak_mb

from dcoc.grid import Grid, gd
from dcoc.kernels import GainState, get_backend
from dcoc.models.acc import acc_problem
from dcoc.stochastic_operator import StochasticOperator


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    problem = acc_problem()
    for label, grid in (("ACC grid 15 x 10", Grid([gd(10.0, 80.0, 15), gd(25.4, 30.0, 10)])),
                        ("100x states 150 x 100", Grid([gd(10.0, 80.0, 150), gd(25.4, 30.0, 100)]))):
        op = StochasticOperator(problem, grid)
        nW = len(problem.disturbance)
        rng = np.random.default_rng(0)
        V = np.where(np.repeat(op.in_G, nW), rng.uniform(0, 100, grid.size * nW), 0.0)
        active = np.repeat(op.in_G, nW)
        out = np.empty_like(V)
        gain = GainState.unit()
        fast, reference = get_backend("numba"), get_backend("numpy")
        ref = np.empty_like(V)

        def compiled():
            op.sweep(fast, V, out, active, gain)

        def numpy_sweep(op, V):
            op.sweep(reference, V, ref, active, gain)

        compiled()
        numpy_sweep(op, V)
        err = float(np.max(np.abs(out - ref)))
        tc = median_time(compiled, args.repeats)
        tn = median_time(lambda: numpy_sweep(op, V), max(3, args.repeats // 3))
        print(f"{label}: {grid.size * nW} states x {len(problem.U)} controls x {problem.n_modes} modes")
        print(f"  compiled sweep   {1e3 * tc:9.3f} ms  (peak {peak_mb(compiled):7.2f} MB)")
        print(f"  NumPy reference  {1e3 * tn:9.3f} ms  (peak {peak_mb(lambda: numpy_sweep(op, V)):7.2f} MB)")
        print(f"  ratio {tn / tc:7.1f}x, max |difference| {err:.2e}, operator {op.nbytes / 2**20:.2f} MB")
    policy_values(problem, args.repeats)


def policy_values(problem, repeats):
    """F(x, w') for every w' at 10,000 points of G, compiled against the reference."""
    from dcoc.interpolation import locate
    from dcoc.kernels import corner_offsets

    grid = Grid([gd(10.0, 80.0, 15), gd(25.4, 30.0, 10)])
    rng = np.random.default_rng(1)
    values = rng.uniform(0, 100, (grid.size, len(problem.disturbance)))
    X = np.column_stack([rng.uniform(10.0, 80.0, 10_000), rng.uniform(25.4, 30.0, 10_000)])
    base, frac = locate(grid, X)
    offsets = corner_offsets(grid.strides, grid.shape)
    fast, reference = get_backend("numba"), get_backend("numpy")
    a, b = fast.interpolate_rows(values, base, frac, offsets), reference.interpolate_rows(values, base, frac, offsets)
    tc = median_time(lambda: fast.interpolate_rows(values, base, frac, offsets), repeats)
    tn = median_time(lambda: reference.interpolate_rows(values, base, frac, offsets), repeats)
    print(f"policy values F(x, w'), 10,000 points x {values.shape[1]} speeds: compiled {1e3 * tc:.3f} ms, NumPy "
          f"{1e3 * tn:.3f} ms, ratio {tn / tc:.1f}x, bit-identical {np.array_equal(a, b)}")


if __name__ == "__main__":
    main()
