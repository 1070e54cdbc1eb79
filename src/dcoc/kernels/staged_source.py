"""Source of the matrix-free base-trajectory level pass of :mod:`dcoc.kernels.base_trajectory`, in two compiled
forms of one function.

- ``staged_pass``: the model's dynamics ``step`` and the membership tests are numba dispatchers, compiled into the
  pass (called directly, and inlined where LLVM sees fit). numba keys such an argument by the dispatcher itself, so
  the pass is compiled again for every model instance, in every process (10 to 20 s), and never kept on disk. It is
  the faster form per successor (about 20 % on rocket-attitude), so the large grids use it.
- ``staged_pass_first_class`` (the specialization below, one per dtype of the values ``VALUES``): the same function
  compiled once for first-class function arguments (numba's ``FunctionType``: ``step`` and the tests are called
  through their addresses). Its signature does not name the model, so it is compiled once for all models and kept
  on disk by :mod:`dcoc.kernels.codecache`; a new model only compiles its own small ``step``.

Imported as it is, the file gives ``staged_pass``.
"""

import numpy as np
from numba import njit, prange, types

from dcoc.kernels.base_trajectory import _axis_at, _base_step, _cell_at, _linear_in_cell, _may_raise, _upper
from dcoc.kernels.cpu import EXACT_TOL, first_class_step

VALUES = "float64"


def first_class_signature(values: str):
    """The pass's signature with ``step(x, u, t, out)`` and ``inside(x)`` as first-class functions and the values
    V (and their bound) of dtype ``values``."""
    vec, mat, ints = types.float64[::1], types.float64[:, ::1], types.int64[::1]
    inside = types.FunctionType(types.boolean(vec))
    vals = getattr(types, values)[::1]
    return types.void(first_class_step(), inside, inside, mat, mat, vec, vals, vec, ints, ints, ints,
                      types.boolean[::1], vec, ints, types.int64, vec, ints, vals, vals, ints, types.int64,
                      types.int64, types.int64, types.int64)


@njit(inline="always")
def _along_last(q, bound, sb, stride, last, cix, frac):
    """q + ``bound`` at the successor's node of ``last`` (from :func:`_cell_at`; entries ``stride`` apart from the
    flat position ``sb``), interpolated along ``last``; bound[sb] where there is no such axis (``last`` < 0)."""
    if last < 0:
        return q + np.float64(bound[sb])
    sb += cix[last] * stride
    if frac[last] <= EXACT_TOL:
        return q + np.float64(bound[sb])
    return _upper(q, bound, sb, frac[last], stride)


@njit(inline="always")
def _slice_upper(q, bound, bstr, shift, axis, level, last, cix, frac):
    """q + the bound of the interpolant at a successor on level ``level`` of the stage axis (its cell from
    :func:`_cell_at`); inf where the successor is not on that level. ``bound`` holds, flat with strides ``bstr``,
    that level's largest corner values over blocks of 2^shift cells along every other axis but ``last``, per node
    of ``last``: interpolated along ``last``, an upper bound of the interpolant in every cell of the block."""
    if cix[axis] != level or frac[axis] > EXACT_TOL:
        return np.inf
    return _along_last(q, bound, _block_of(bstr, shift, axis, last, cix), bstr[last] if last >= 0 else 0, last, cix,
                       frac)


@njit(inline="always")
def _block_of(bstr, shift, axis, last, cix):
    """The flat position in ``bound`` (strides ``bstr``) of the block of 2^shift cells, along every axis but
    ``axis`` and ``last``, that holds the cell of lower corner ``cix``; ``last``'s node not added."""
    sb = 0
    for i in range(cix.shape[0]):
        if i != axis and i != last:
            sb += (cix[i] >> shift) * bstr[i]
    return sb


def _staged_pass(step, in_g, in_v, X, U_switch, u_base, V, axes, starts, lens, strides, uni, spacing, offsets,
                 max_steps, best, length, bound, line, bstr, shift, axis, level, threads):
    """Matrix-free base-trajectory pass with compiled dynamics ``step(x, u, t, out)``: for every start X[s],
    best[s] = max over the base trajectory's states x_k and switching controls u_j of k + 1 + F(f(x_k, u_j))
    (F = the linear interpolant of V where in_v(y), 0 elsewhere) and the base exit time; length[s] = that exit
    time (-1 when the trajectory is still in G, in_g, after max_steps). The starts are dealt to ``threads``
    threads (numba's get_num_threads(), an argument: called in here it would keep the pass off the disk).

    With a non-empty ``bound`` (block maxima of level ``level`` of state ``axis``, see :func:`_slice_upper`) a
    successor on that level whose k + 1 + bound is not above the best so far cannot raise it beyond the rounding
    of its interpolation (:func:`dcoc.kernels.base_trajectory._may_raise`): it is skipped, and best[s] is the
    plain pass's to within that rounding, never above it. It is
    checked first against ``line``, the bound's maxima per node of the last axis (:func:`_along_last`: two axes
    located, no membership test, no look-up outside the cache), then against the bound of its block. (The
    shared pass's lead, the best switch of the level below evaluated first, does not pay here: reaching it means
    simulating its prefix of the base trajectory twice; geo-ns nominal, level 5: 97 % skipped instead of 93 %,
    8 % slower.)"""
    S, n = X.shape
    M, nu = U_switch.shape
    size = 256
    bounded = bound.shape[0] > 0
    last = n - 1 if axis != n - 1 else n - 2
    for th in prange(threads):
        # chunks of starts dealt round-robin to the threads (neighbouring starts have similar trajectories, so
        # contiguous halves would not balance); scratch once per thread (an allocation costs about as much as a
        # successor); the controls copied into a local vector instead of row views of U_switch (a view counts
        # references on the shared array, which the threads would contend for)
        x = np.empty(n)
        y = np.empty(n)
        uj = np.empty(nu)
        wbuf = np.empty(offsets.shape[0])
        obuf = np.empty(offsets.shape[0], dtype=np.int64)
        yprev = np.full(n, np.nan)  # the per-axis cell cache of _cell_at: valid across starts
        cell = np.zeros(n, dtype=np.int64)
        cix = np.zeros(n, dtype=np.int64)
        frac = np.zeros(n)
        for s0 in range(th * size, S, threads * size):
            for s in range(s0, min(S, s0 + size)):
                v = 0.0
                for i in range(n):
                    x[i] = X[s, i]
                length[s] = -1
                for k in range(max_steps):
                    for j in range(M):
                        for i in range(nu):
                            uj[i] = U_switch[j, i]
                        step(x, uj, 0, y)
                        q = k + 1.0
                        # first ``line``, the level's largest value per node of ``last`` (over the whole slice),
                        # from the cells of two axes and before in_v: a successor outside V's domain, worth k + 1,
                        # may then be skipped too, which never changes best[s] (the base exit time, at least
                        # k + 1, is in it)
                        if bounded:
                            _axis_at(axis, y, axes, starts, lens, strides, uni, spacing, yprev, cell, cix, frac)
                            if last >= 0:
                                _axis_at(last, y, axes, starts, lens, strides, uni, spacing, yprev, cell, cix, frac)
                            if cix[axis] == level and frac[axis] <= EXACT_TOL:
                                if not _may_raise(_along_last(q, line, 0, 1, last, cix, frac), v):
                                    continue
                        if in_v(y):
                            b = _cell_at(y, axes, starts, lens, strides, uni, spacing, yprev, cell, cix, frac)
                            if bounded:
                                ub = _slice_upper(q, bound, bstr, shift, axis, level, last, cix, frac)
                                if not _may_raise(ub, v):
                                    continue
                            q += _linear_in_cell(V, b, strides, frac, wbuf, obuf)
                        if q > v:
                            v = q
                    if not _base_step(step, in_g, x, y, uj, u_base):
                        if k + 1.0 > v:
                            v = k + 1.0
                        length[s] = k + 1
                        break
                best[s] = v


staged_pass = njit(parallel=True, error_model="numpy")(_staged_pass)
