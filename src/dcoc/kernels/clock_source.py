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

The clock advances alike from every start, so a step k's successors lie on the same node and fraction of the last
axis whatever the start: the record keeps that table (``tct``, ``tft``: per step, as the first successor of that
step in each thread found it) and whether every successor agreed with it. Where it holds (and every successor goes
through the line check), the line check of a successor depends on its step only. Once a start's maximum is
saturated (geo-ns: the horizon's exit time, 90 % of the successors on a 41 x 41 x 11 x 2500 grid fail their line
check), the replay passes over each run of steps whose bounds cannot raise it by a query of a table of range
maxima of the bounds (:func:`line_table`, :func:`_next_step`) instead of checking each step: the same skips, so
the same values bit for bit.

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
           length, kk, ct, ft, dr, inv, bb, sbk, fr, bstr, shift, axis, last, clock, level, clock_min, threads,
           tct, tft, agree, drange):
    """Simulate the starts X (all on level ``level`` of ``axis``) and record their successors (see the module
    docstring) at ptr[s] .. ptr[s + 1] - 1; length[s] = the base exit time (-1: still in G after max_steps).
    Per thread th: tct[th, k], tft[th, k] the node and fraction on ``last`` of its first successor of step k
    (tct -1: none), agree[th] whether all its successors of a step had those, drange[th] = the least and the
    largest drop dr it recorded."""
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
        same, lo, hi = True, drange[th, 0], drange[th, 1]  # (kept here: the threads' entries share a cache line)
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
                        if tct[th, k] < 0:
                            tct[th, k] = ct[e]
                            tft[th, k] = ft[e]
                        elif tct[th, k] != ct[e] or tft[th, k] != ft[e]:
                            same = False
                        lo = min(lo, dr[e])
                        hi = max(hi, dr[e])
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
        agree[th], drange[th, 0], drange[th, 1] = same, lo, hi


@njit(error_model="numpy", cache=True)
def line_table(line, tct, tft, last, n):
    """The line bounds of the steps (:func:`dcoc.kernels.staged_source._along_last` of q = k + 1 at node tct[k],
    fraction tft[k], as the replay computes it; -inf where a step has no successor) as a table of range maxima:
    row p, column k = the largest bound of steps k .. k + 2^p - 1 (where they exist)."""
    K = tct.shape[0]
    P = 1
    while (1 << P) <= K:
        P += 1
    table = np.full((P, max(K, 1)), -np.inf)
    cix = np.zeros(n, dtype=np.int64)
    frac = np.zeros(n)
    for k in range(K):
        if tct[k] >= 0:
            if last >= 0:
                cix[last] = tct[k]
                frac[last] = tft[k]
            table[0, k] = _along_last(k + 1.0, line, 0, 1, last, cix, frac)
    for p in range(1, P):
        h = 1 << (p - 1)
        for k in range(K - (1 << p) + 1):
            table[p, k] = max(table[p - 1, k], table[p - 1, k + h])
    return table


@njit(inline="always")
def _next_step(table, k, v):
    """The first step from k on whose line bound may raise v (:func:`_may_raise`), or the table's length: whole
    runs of steps whose largest bound cannot are passed over, the longest first (each power of 2 once)."""
    K = table.shape[1]
    for p in range(table.shape[0] - 1, -1, -1):
        if k + (1 << p) <= K and not _may_raise(table[p, k], v):
            k += 1 << p
    return k


@njit(parallel=True, error_model="numpy", cache=True)
def replay(V, ptr, length, kk, ct, ft, dr, inv, bb, sbk, fr, strides, offsets, shift_to, m, bound, line, bstr,
           last, threads, best, table, M, seen):
    """best[s] at level m from a record made at a level ``shift_to`` / strides[axis] levels above it (``shift_to``
    = (m - recording level) x the stage axis's stride, added to the recorded corners): the staged pass's candidates
    in its order with its checks (the line and the block bound of level m - 1, where ``bound`` is not empty). A
    successor that drops d levels is on level m - d there, in V's domain where it was at the recording level and
    m - d >= 0; below the lowest level its stage coordinate is clamped to it, as the pass locates it. With the
    line bounds' ``table`` (:func:`line_table`; empty: none), where a successor fails its line check the replay
    goes on at the first later step whose bound may pass (M successors a step; the successors passed over would
    each have failed theirs); seen[th] counts the successors thread th looked at."""
    S = ptr.shape[0] - 1
    bounded = bound.shape[0] > 0
    jumps = table.shape[0] > 0
    n = fr.shape[1]
    st = bstr[last] if last >= 0 else 0
    size = 256
    for th in prange(threads):
        wbuf = np.empty(offsets.shape[0])
        obuf = np.empty(offsets.shape[0], dtype=np.int64)
        cix = np.zeros(n, dtype=np.int64)
        frac = np.zeros(n)
        looked = 0
        for s0 in range(th * size, S, threads * size):
            for s in range(s0, min(S, s0 + size)):
                v = 0.0
                e = ptr[s]
                while e < ptr[s + 1]:
                    looked += 1
                    q = kk[e] + 1.0
                    d = dr[e]
                    on_level = bounded and (d == 1 or (m == 1 and d > 1))
                    if on_level:
                        if last >= 0:
                            cix[last] = ct[e]
                            frac[last] = ft[e]
                        if not _may_raise(_along_last(q, line, 0, 1, last, cix, frac), v):
                            e = ptr[s] + M * _next_step(table, kk[e] + 1, v) if jumps else e + 1
                            continue
                    if inv[e] and m - d >= 0 and d >= 0:
                        for i in range(n):
                            frac[i] = fr[e, i]
                        if on_level:
                            if not _may_raise(_along_last(q, bound, sbk[e], st, last, cix, frac), v):
                                e += 1
                                continue
                        q += _linear_in_cell(V, bb[e] + shift_to, strides, frac, wbuf, obuf)
                    if q > v:
                        v = q
                    e += 1
                if length[s] > v:
                    v = np.float64(length[s])
                best[s] = v
        seen[th] = looked
