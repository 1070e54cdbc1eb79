"""Kernels of the per-level pass run by the nodes of a clock axis (:mod:`dcoc.dp.clocked`): each start state's
base trajectory and switching successors are simulated once, recorded, and replayed for every level of the stage
axis with the checks and the arithmetic of :func:`dcoc.kernels.staged_source._staged_pass`, so each level's values
are that pass's bit for bit.

A record holds, per switching successor e of the starts' trajectories (in the pass's order: step k, then switch j):
its step ``kk``, its node ``ct`` and fraction ``ft`` on the last axis (the bound's line), its drop ``dr`` in levels
below the recording level (-1 where its stage coordinate is on no level), whether it is in V's domain there
(``inv``), its lower corner ``bb`` at the recording level, the position ``sbk`` of its block in the bound, and its
fractions ``fr`` on every axis (from :func:`dcoc.kernels.base_trajectory._cell_at`). ``clock_min`` is the lowest
position (node + fraction) on the clock axis that a start's successors reach, so that the driver can check that
they lie at or after the start's node.

The dynamics ``step(x, u, t, out)`` and the membership tests are numba dispatchers compiled into the recording
kernel (as in ``staged_pass``: one compile per model instance and process).
"""

import numpy as np
from numba import njit, prange

from dcoc.kernels.base_trajectory import _axis_at, _base_step, _cell_at, _linear_in_cell, _may_raise
from dcoc.kernels.cpu import EXACT_TOL
from dcoc.kernels.staged_source import _along_last, _block_of


@njit(parallel=True, error_model="numpy")
def count_successors(step, in_g, X, U_switch, u_base, max_steps, per):
    """per[s] = the number of switching successors of start X[s] (M a step of its base trajectory in G, the
    exiting step included)."""
    S, n = X.shape
    M, nu = U_switch.shape
    for s in prange(S):
        x = np.empty(n)
        y = np.empty(n)
        uj = np.empty(nu)
        for i in range(n):
            x[i] = X[s, i]
        c = 0
        for k in range(max_steps):
            c += M
            if not _base_step(step, in_g, x, y, uj, u_base):
                break
        per[s] = c


@njit(parallel=True, error_model="numpy")
def record(step, in_g, in_v, X, U_switch, u_base, axes, starts, lens, strides, uni, spacing, max_steps, ptr,
           length, kk, ct, ft, dr, inv, bb, sbk, fr, bstr, shift, axis, last, clock, level, clock_min, threads):
    """Simulate the starts X (all on level ``level`` of ``axis``) and record their successors (see the module
    docstring) at ptr[s] .. ptr[s + 1] - 1; length[s] = the base exit time (-1: still in G after max_steps)."""
    S, n = X.shape
    M, nu = U_switch.shape
    size = 256
    for th in prange(threads):
        x = np.empty(n)
        y = np.empty(n)
        uj = np.empty(nu)
        yprev = np.full(n, np.nan)
        cell = np.zeros(n, dtype=np.int64)
        cix = np.zeros(n, dtype=np.int64)
        frac = np.zeros(n)
        for s0 in range(th * size, S, threads * size):
            for s in range(s0, min(S, s0 + size)):
                for i in range(n):
                    x[i] = X[s, i]
                e = ptr[s]
                length[s] = -1
                low = np.float64(lens[clock])
                for k in range(max_steps):
                    for j in range(M):
                        for i in range(nu):
                            uj[i] = U_switch[j, i]
                        step(x, uj, 0, y)
                        _axis_at(axis, y, axes, starts, lens, strides, uni, spacing, yprev, cell, cix, frac)
                        _axis_at(last, y, axes, starts, lens, strides, uni, spacing, yprev, cell, cix, frac)
                        _axis_at(clock, y, axes, starts, lens, strides, uni, spacing, yprev, cell, cix, frac)
                        if cix[clock] + frac[clock] < low:
                            low = cix[clock] + frac[clock]
                        kk[e] = k
                        ct[e] = cix[last]
                        ft[e] = frac[last]
                        dr[e] = level - cix[axis] if frac[axis] <= EXACT_TOL else -1
                        inv[e] = in_v(y)
                        if inv[e]:
                            bb[e] = _cell_at(y, axes, starts, lens, strides, uni, spacing, yprev, cell, cix, frac)
                            sbk[e] = _block_of(bstr, shift, axis, last, cix)
                            for i in range(n):
                                fr[e, i] = frac[i]
                        e += 1
                    if not _base_step(step, in_g, x, y, uj, u_base):
                        length[s] = k + 1
                        break
                clock_min[s] = low


@njit(parallel=True, error_model="numpy", cache=True)
def replay(V, ptr, length, kk, ct, ft, dr, inv, bb, sbk, fr, strides, offsets, shift_to, m, bound, line, bstr,
           last, threads, best):
    """best[s] at level m from a record made at a level ``shift_to`` / strides[axis] levels above it (``shift_to``
    = (m - recording level) x the stage axis's stride, added to the recorded corners): the staged pass's candidates
    in its order with its checks (the line and the block bound of level m - 1, where ``bound`` is not empty). A
    successor that drops d levels is on level m - d there, in V's domain where it was at the recording level and
    m - d >= 0; below the lowest level its stage coordinate is clamped to it, as the pass locates it."""
    S = ptr.shape[0] - 1
    bounded = bound.shape[0] > 0
    n = fr.shape[1]
    st = bstr[last] if last >= 0 else 0
    size = 256
    for th in prange(threads):
        wbuf = np.empty(offsets.shape[0])
        obuf = np.empty(offsets.shape[0], dtype=np.int64)
        cix = np.zeros(n, dtype=np.int64)
        frac = np.zeros(n)
        for s0 in range(th * size, S, threads * size):
            for s in range(s0, min(S, s0 + size)):
                v = 0.0
                for e in range(ptr[s], ptr[s + 1]):
                    q = kk[e] + 1.0
                    d = dr[e]
                    on_level = bounded and (d == 1 or (m == 1 and d > 1))
                    if on_level:
                        if last >= 0:
                            cix[last] = ct[e]
                            frac[last] = ft[e]
                        if not _may_raise(_along_last(q, line, 0, 1, last, cix, frac), v):
                            continue
                    if inv[e] and m - d >= 0 and d >= 0:
                        for i in range(n):
                            frac[i] = fr[e, i]
                        if on_level:
                            if not _may_raise(_along_last(q, bound, sbk[e], st, last, cix, frac), v):
                                continue
                        q += _linear_in_cell(V, bb[e] + shift_to, strides, frac, wbuf, obuf)
                    if q > v:
                        v = q
                if length[s] > v:
                    v = np.float64(length[s])
                best[s] = v
