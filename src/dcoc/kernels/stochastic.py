"""Numba kernel (the ``numba`` backend) of one stochastic sweep, (4.34) with (4.35), (4.48) or (4.49), on a grid
times W.

The flat state index is s |W| + w (grid state s in C order, the disturbance index fastest). For each (s, w, u_j)
and branch p (a hybrid mode, Section 4.5.2; one branch without modes) the successor f(x_s, u_j, w, p) is stored as
a lower-corner index and d fractions, as in the deterministic kernels, with the branch probability
P_theta(p | x_s, u_j, w) and a row of the transition table P_W(. | w, x_s, p). The expectation is (4.18), or
(4.60) with modes.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from .common import GAIN_CONSTANT, GainState


@njit(inline="always")
def _expected_q(V, s, w, base, frac, prob, rows, table, gy, use_gy, gconst, offsets, EV, use_ev):
    nW = table.shape[1]
    d = frac.shape[4]
    nB = base.shape[3]
    best = -np.inf
    for j in range(base.shape[2]):
        q = gy[s, j] if use_gy else gconst
        for p in range(nB):
            b = base[s, w, j, p]
            pp = prob[s, w, j, p]
            if b < 0 or pp == 0.0:
                continue
            r = rows[s, w, p]
            acc = 0.0
            for c in range(offsets.shape[0]):
                wgt = 1.0
                for i in range(d):
                    f = frac[s, w, j, p, i]
                    wgt *= f if (c >> i) & 1 else 1.0 - f
                if wgt != 0.0:
                    if use_ev:
                        acc += wgt * EV[b + offsets[c], r]
                        continue
                    idx = (b + offsets[c]) * nW
                    ev = 0.0
                    for w2 in range(nW):
                        ev += table[r, w2] * V[idx + w2]
                    acc += wgt * ev
            q += pp * acc
        if q > best:
            best = q
    return best


@functools.lru_cache(maxsize=None)
def _sweep_kernel(MODE: int):
    """The stochastic sweep (:mod:`dcoc.kernels.stochastic_source`) compiled for one gain rule ``MODE`` (a
    compile-time constant), kept on disk between processes (:mod:`dcoc.kernels.codecache`)."""
    from .codecache import specialize

    module = specialize("stochastic_source.py", f"MODE = {int(MODE)}\n")
    return module.stochastic_sweep_arrays


_NO_YIELDS = np.zeros((1, 1))


def stochastic_sweep(V_read, V_write, op, active, gain: GainState):
    """One sweep of (4.34) over grid x W with the arrays of a :class:`dcoc.stochastic_operator.StochasticOperator`.

    Reading of (4.49) (``GAIN_DAMPED``): its increment delta e_n is taken with the error of the sweep that makes
    the sign test, k_{n+1} = k_n + delta e_{n+1}. With it the stochastic pendulum needs 489 in-place sweeps at
    delta = 0.00375, zeta = 0.95 (the dissertation's 488 counts the sweep that passes the test out); the literal
    k_n + delta e_n, applied before or after the update, takes 515 or 535."""
    gain.require(V_read.shape[0])
    use_gy = op.gy is not None
    # Jacobi sweeps read V of the last sweep only, so the expectation over w' is taken once per grid node and row
    # (a matrix product) and interpolated after: linear interpolation commutes with the expectation. It pays where
    # the successors outnumber the nodes times the rows (many controls and modes); in-place sweeps cannot use it.
    # Only with a constant gain: the sign tests of the adaptive gains (4.48)-(4.49) are decided at round-off level
    # in places, and the other summation order changed published iteration counts of acc-dp and pendulum there.
    nW, R = op.table.shape[1], op.table.shape[0]
    use_ev = (V_write is not V_read and gain.mode == GAIN_CONSTANT
              and op.base.shape[1] * op.base.shape[2] * op.base.shape[3] * 4 > R)
    EV = (np.ascontiguousarray(V_read.reshape(-1, nW) @ op.table.T) if use_ev else _NO_YIELDS)
    emax, dv = _sweep_kernel(int(gain.mode))(V_read, V_write, op.base, op.frac, op.prob, op.rows, op.table,
                                             op.gy if use_gy else _NO_YIELDS, use_gy, op.gconst, op.offsets, active,
                                             gain.K, gain.e_prev, gain.delta, gain.zeta, gain.kmin, gain.kmax, EV,
                                             use_ev)
    return float(emax), float(dv)
