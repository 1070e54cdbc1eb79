"""Source of the stochastic sweep kernel of :mod:`dcoc.kernels.stochastic`.

:func:`dcoc.kernels.stochastic._sweep_kernel` compiles this file's text followed by the line ``MODE = k``, the gain
rule (a compile-time constant, so the other rules' branches are not in the loop). It is loaded through
:mod:`dcoc.kernels.codecache`, so numba keeps the compiled kernel on disk. Imported as it is, the file gives the
kernel of the constant gain rule.
"""

from numba import njit

from dcoc.kernels.cpu import gain_update
from dcoc.kernels.stochastic import _expected_q

MODE = 0


@njit(cache=True)
def stochastic_sweep_arrays(V_read, V_write, base, frac, prob, rows, table, gy, use_gy, gconst, offsets, active,
                            K, e_prev, delta, zeta, kmin, kmax, EV, use_ev):
    """One sweep; in place (Gauss-Seidel, w fastest) when V_write is V_read. Returns (max |e|, signed Delta V).
    The gain rule is that of :class:`dcoc.kernels.common.GainState`. ``use_ev``: the expectations over w' at
    the grid nodes, EV[node, row] = sum_w' P_W(w' | row) V(node, w'), are given (Jacobi sweeps only)."""
    nW = table.shape[1]
    emax = 0.0
    dvabs = -1.0
    dvs = 0.0
    for s in range(base.shape[0]):
        for w in range(nW):
            sv = s * nW + w
            if not active[sv]:
                V_write[sv] = V_read[sv]
                continue
            best = _expected_q(V_read, s, w, base, frac, prob, rows, table, gy, use_gy, gconst, offsets, EV,
                               use_ev)
            e, dv = gain_update(V_read, V_write, sv, best, K, e_prev, MODE, delta, zeta, kmin, kmax)
            ae = abs(e)
            if not ae <= emax:
                emax = ae
            if abs(dv) > dvabs:
                dvabs = abs(dv)
                dvs = dv
    return emax, dvs
