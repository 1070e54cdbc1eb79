"""One value-iteration sweep on the LEO 1 grid (90 x 30 x 20 x 10 = 540,000 states, 2 controls).

Times, in the same process, the compiled stencil sweep (Jacobi on all cores, and in place; with the corners of exact
axes left out, as the sweeps run, and with all 2^d corners, as before that), a SciPy CSR sweep
(one sparse matrix-vector product per control, float64) and the straightforward reference: SciPy's
RegularGridInterpolator evaluated at every successor in every sweep. Prints medians, ratios, peak memory
(tracemalloc, NumPy allocations) and the memory bandwidth the compiled sweep reaches against a plain copy.

    python benchmarks/bench_vi_sweep.py [--repeats 15] [--full]

``--full`` also runs the whole conventional-VI solve (Section 2.6.1.1 initialization, eps = 1e-3) and times it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _timing import median_time, peak_mb
from scipy.interpolate import RegularGridInterpolator

from dcoc import value_iteration
from dcoc.kernels import GainState, get_backend
from dcoc.models.leo import leo_grid, leo_problem
from dcoc.operator import StencilBlock, build_operator


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--full", action="store_true")
    args = ap.parse_args()

    problem, grid = leo_problem(), leo_grid()
    t = time.perf_counter()
    op, msg = build_operator(problem, grid, "stencil")
    t_build = time.perf_counter() - t
    blk = op.block
    S = grid.size
    rng = np.random.default_rng(0)
    V = np.where(op.in_G, 1.0 + rng.random(S), 0.0)
    V2 = V.copy()
    gain = GainState.unit()
    fast = get_backend("numba")
    active = op.in_G.copy()

    def jacobi():
        fast.sweep(V, V2, 0, blk, active, gain, 4 * fast.threads())

    full = StencilBlock(blk.base, blk.frac, blk.gy, blk.gconst, blk.offsets, exact=((),) * len(problem.U))
    V3 = V.copy()

    def jacobi_all_corners():
        fast.sweep(V, V3, 0, full, active, gain, 4 * fast.threads())

    Vi = V.copy()

    def inplace():
        fast.sweep(Vi, Vi, 0, blk, active, gain)

    mats = op.to_csr()

    def csr():
        Q = np.maximum(1.0 + mats[0] @ V, 1.0 + mats[1] @ V)
        return np.where(active, Q, V)

    # reference: the interpolant is rebuilt from V and evaluated at every successor in every sweep
    pts = grid.points()
    succ = [problem.step(pts, np.broadcast_to(u, (S, 1))) for u in problem.U.points]
    inside = [problem.in_G(y) for y in succ]
    clamped = [np.clip(y, grid.lower, grid.upper) for y in succ]

    def reference():
        F = RegularGridInterpolator(grid.axes, V.reshape(grid.shape), method="linear")
        Q = np.max([1.0 + np.where(ins, F(y), 0.0) for y, ins in zip(clamped, inside)], axis=0)
        return np.where(active, Q, V)

    # the three agree
    jacobi()
    jacobi_all_corners()
    np.testing.assert_allclose(V2[active], V3[active], rtol=1e-12)
    np.testing.assert_allclose(V2[active], reference()[active], rtol=1e-6)
    np.testing.assert_allclose(V2[active], csr()[active], rtol=1e-6)

    t_j = median_time(jacobi, args.repeats)
    t_a = median_time(jacobi_all_corners, args.repeats)
    t_i = median_time(inplace, args.repeats)
    t_c = median_time(csr, max(3, args.repeats // 3))
    t_r = median_time(reference, 3)
    m_j, m_c, m_r = peak_mb(jacobi), peak_mb(csr), peak_mb(reference)
    csr_mb = sum(m.data.nbytes + m.indices.nbytes + m.indptr.nbytes for m in mats) / 2**20

    bytes_sweep = blk.base.nbytes + blk.frac.nbytes + 3 * V.nbytes + gain.K.nbytes + active.nbytes
    big = np.ones(50_000_000)
    dst = np.empty_like(big)
    t_copy = median_time(lambda: np.copyto(dst, big), 5)
    bw_copy = 2 * big.nbytes / t_copy / 1e9

    print(f"LEO 1 grid {grid.shape}: {S} states x {len(problem.U)} controls; operator built in {t_build:.2f} s "
          f"({op.nbytes / 2**20:.1f} MiB; CSR would be {csr_mb:.0f} MiB)")
    print(f"exact axes per control (left out of its stencil): {blk.exact}")
    print("peak MiB: NumPy allocations in one sweep")
    print(f"{'method':<38}{'median ms/sweep':>16}{'speed-up':>10}{'peak MiB':>10}")
    for name, tm, mem in [("reference RegularGridInterpolator", t_r, m_r), ("SciPy CSR SpMV per control", t_c, m_c),
                          ("dcoc stencil, Jacobi, all 2^d corners", t_a, peak_mb(jacobi_all_corners)),
                          ("dcoc stencil, Jacobi (all cores)", t_j, m_j),
                          ("dcoc stencil, in place (1 core)", t_i, peak_mb(inplace))]:
        print(f"{name:<38}{tm * 1e3:>16.2f}{t_r / tm:>9.1f}x{mem:>10.1f}")
    print(f"compiled Jacobi sweep moves ~{bytes_sweep / 2**20:.0f} MiB: {bytes_sweep / t_j / 1e9:.1f} GB/s "
          f"({bytes_sweep / t_a / 1e9:.1f} GB/s with all corners); a plain NumPy copy reaches {bw_copy:.1f} GB/s "
          f"(read + write): {100 * bytes_sweep / t_j / 1e9 / bw_copy:.0f} % of it")
    print(f"estimated conventional-VI solve (20,000 sweeps): {20_000 * t_j / 60:.1f} min Jacobi, "
          f"{20_000 * t_i / 60:.1f} min in place")
    if args.full:
        res = value_iteration(problem, grid, operator=op, initial="exit-sets", eps=1e-3, max_iter=60_000)
        print(f"full solve: {res.status} after {res.iterations} iterations in {res.wall_time:.0f} s "
              f"({res.wall_time / res.iterations * 1e3:.2f} ms/sweep)")


if __name__ == "__main__":
    main()
