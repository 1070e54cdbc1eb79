"""Source of the value-iteration sweep and backup kernels of :mod:`dcoc.kernels.cpu`.

:func:`dcoc.kernels.cpu._sweep_kernels` compiles this file's text followed by the lines that specialize it:
``MODE``, the gain rule (a compile-time constant, so the other rules' branches are not in the loop), and
``stencil_value`` or ``best_q`` (the stencils unrolled for the grid's axes; the maximum over controls unrolled,
each control's stencil without its exact axes' corners). It is loaded through :mod:`dcoc.kernels.codecache`, so
numba keeps the compiled kernels on disk. Imported as it is, the file gives the generic kernels (any number of
axes, the constant gain rule).
"""

import numpy as np
from numba import njit, prange

from dcoc.kernels.cpu import _stencil_value, gain_update

MODE = 0
stencil_value = _stencil_value


@njit(inline="always")
def best_q(V, s, base, frac, gy, use_gy, gconst, offsets):
    best = -np.inf
    for j in range(base.shape[1]):
        q = gy[s, j] if use_gy else gconst
        b = base[s, j]
        if b >= 0:
            q += stencil_value(V, b, frac[s, j], offsets)
        if q > best:
            best = q
    return best


@njit(inline="always")
def sweep_range(V_read, V_write, lo, hi, s0, base, frac, gy, use_gy, gconst, offsets, active, K, e_prev,
                delta, zeta, kmin, kmax):
    emax = 0.0
    dvabs = -1.0
    dvs = 0.0
    for si in range(lo, hi):
        # unsigned indices: numba leaves out the negative-index wrap-around of every array access
        s = np.uint64(si)
        sv = np.uint64(s0 + si)
        if not active[sv]:
            V_write[sv] = V_read[sv]
            continue
        best = best_q(V_read, s, base, frac, gy, use_gy, gconst, offsets)
        e, dv = gain_update(V_read, V_write, sv, best, K, e_prev, MODE, delta, zeta, kmin, kmax)
        ae = abs(e)
        if not ae <= emax:  # NaN propagates
            emax = ae
        if abs(dv) > dvabs:
            dvabs = abs(dv)
            dvs = dv
    return emax, dvs


@njit(parallel=True, cache=True)
def sweep_parallel(V_read, V_write, s0, base, frac, gy, use_gy, gconst, offsets, active, K, e_prev,
                   delta, zeta, kmin, kmax, nchunks, emax_out, dv_out):
    S = base.shape[0]
    size = (S + nchunks - 1) // nchunks
    for ci in prange(nchunks):
        lo = ci * size
        hi = min(S, lo + size)
        emax_out[ci], dv_out[ci] = sweep_range(V_read, V_write, lo, hi, s0, base, frac, gy, use_gy, gconst,
                                               offsets, active, K, e_prev, delta, zeta, kmin, kmax)


# compiled without numba's reference counting (the loop allocates nothing): in this serial loop numba counted
# references to the arrays handed to the inlined helpers, six atomic operations a state that doubled the in-place
# sweep's time (LEO 1, 540,000 states: 22.4 ms with them, 9.6 ms without; benchmarks/bench_vi_sweep.py). The
# parallel kernel's loop body (a parfor) has none.
@njit(cache=True, _nrt=False)
def sweep_serial(V_read, V_write, s0, base, frac, gy, use_gy, gconst, offsets, active, K, e_prev,
                 delta, zeta, kmin, kmax):
    """Jacobi when V_write is another array, Gauss-Seidel in lexicographic order when it is V_read."""
    return sweep_range(V_read, V_write, 0, base.shape[0], s0, base, frac, gy, use_gy, gconst, offsets, active,
                       K, e_prev, delta, zeta, kmin, kmax)


@njit(parallel=True, cache=True)
def backup(V_next, V_out, s0, base, frac, gy, use_gy, gconst, offsets, active):
    for s in prange(base.shape[0]):
        sv = s0 + s
        if active[sv]:
            V_out[sv] = best_q(V_next, s, base, frac, gy, use_gy, gconst, offsets)
        else:
            V_out[sv] = 0.0
