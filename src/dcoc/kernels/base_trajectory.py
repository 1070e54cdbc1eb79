"""Numba kernel of one base-trajectory VI sweep (2.57) over all grid states, in parallel (Remark 2.9).

For grid state s, its base trajectory holds the points k = ptr[s] .. ptr[s + 1] - 1, point k being t_k steps
from x_s; for every point and every switching control j the successor f(x_k, u_j) is stored as a lower-corner
index (-1 outside G) and d fractions. V_new[s] = max over (k, j) of F(f(x_k, u_j)) + t_k + 1, the t_{x*}(x) of
(2.45) being t_k + 1. Where ``frozen[s]`` (Remark 2.8) only the stored maximizer best[s] is evaluated.

``staged_pass`` is the matrix-free form for exact resource levels: it simulates each base trajectory with the
problem's compiled dynamics and interpolates the successors on the fly, storing nothing but the values. Its source
is :mod:`dcoc.kernels.staged_source`, compiled in one of two forms (the dynamics compiled in, or called as a
first-class function and kept on disk), which give the same numbers bit for bit. Given the level below's cell
maxima (over blocks of cells, :func:`dcoc.kernels.common.block_maxima`) it skips the interpolation of the successors
that cannot raise a start's maximum beyond the rounding of that interpolation (:func:`_may_raise`).
"""

from __future__ import annotations

import functools

import numpy as np
from numba import get_num_threads, njit, prange

from .common import line_axis
from .cpu import EXACT_TOL, _in_poly, _locate
from .cpu import _stencil_value as _interp


@njit(inline="always")
def _state_value(V, s, ptr, tsteps, base, frac, offsets, best, frozen_s):
    """(2.57) at grid state s from the values V: the stored maximizer's where ``frozen_s``, else the maximum over
    the base trajectory's states and the switching controls (written to best[s])."""
    M = base.shape[1]
    if frozen_s:
        kj = best[s]
        k, j = kj // M, kj % M
        b = base[k, j]
        return tsteps[k] + 1.0 + (_interp(V, b, frac[k, j], offsets) if b >= 0 else 0.0)
    v = -1.0
    arg = -1
    for k in range(ptr[s], ptr[s + 1]):
        for j in range(M):
            b = base[k, j]
            q = tsteps[k] + 1.0 + (_interp(V, b, frac[k, j], offsets) if b >= 0 else 0.0)
            if q > v:
                v = q
                arg = k * M + j
    best[s] = arg
    return v


@njit(parallel=True, cache=True)
def base_trajectory_sweep(V_read, V_write, ptr, tsteps, base, frac, offsets, active, best, frozen):
    """One Jacobi sweep (V_n from F_{n-1}, as Algorithm 2.3 prints it); returns max |V_new - V_read| over active
    states. ``best`` (S,) holds the flat (k, j) maximizer k * M + j of each state, written where not ``frozen``
    (S,) and read where ``frozen``."""
    S = ptr.shape[0] - 1
    err = np.zeros(S)
    for s in prange(S):
        if not active[s]:
            V_write[s] = V_read[s]
            continue
        v = _state_value(V_read, s, ptr, tsteps, base, frac, offsets, best, frozen[s])
        err[s] = abs(v - V_read[s])
        V_write[s] = v
    return err.max() if S > 0 else 0.0


@njit(cache=True)
def base_trajectory_sweep_inplace(V, ptr, tsteps, base, frac, offsets, active, best, frozen, order):
    """One in-place (Gauss-Seidel) sweep over the states in ``order``: each state's new value is used by the
    states after it; returns max |V_new - V_old|."""
    err = 0.0
    for s in order:
        if not active[s]:
            continue
        v = _state_value(V, s, ptr, tsteps, base, frac, offsets, best, frozen[s])
        e = abs(v - V[s])
        if not e <= err:
            err = e
        V[s] = v
    return err


def polytope_membership(C, b):
    """A compiled x -> (C x <= b) for the staged pass. Where every row of C is a bound on one coordinate (one
    entry +1 or -1, the others 0: a Box), the test compares each such coordinate with its bound instead of forming
    the row's sum: the same result for every x (the sum is the signed coordinate exactly, the zero terms add +-0),
    including non-finite ones (a zero coefficient times inf or nan makes the sum nan, the test false: so a
    coordinate with a zero coefficient in some row must be finite)."""
    C = np.ascontiguousarray(C, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    nonzero = C != 0.0
    if C.ndim == 2 and C.shape[0] > 0 and np.all(nonzero.sum(axis=1) == 1) and np.all(np.abs(C[nonzero]) == 1.0):
        col = np.ascontiguousarray(np.argmax(nonzero, axis=1), dtype=np.int64)
        sign = np.ascontiguousarray(C[np.arange(C.shape[0]), col])
        finite = np.ascontiguousarray(np.nonzero(~nonzero.all(axis=0))[0], dtype=np.int64)

        @njit
        def inside_box(x):
            for i in finite:
                if not x[i] - x[i] == 0.0:
                    return False
            for r in range(col.shape[0]):
                if not sign[r] * x[col[r]] <= b[r]:
                    return False
            return True

        return inside_box

    @njit
    def inside(x):
        return _in_poly(x, C, b)

    return inside


@njit(inline="always")
def _base_step(step, in_g, x, y, uj, u_base):
    """One step of a base trajectory in place, x <- f(x, u_base) (y, uj: scratch); whether x is still in G."""
    for i in range(uj.shape[0]):
        uj[i] = u_base[i]
    step(x, uj, 0, y)
    for i in range(x.shape[0]):
        x[i] = y[i]
    return in_g(x)


@njit(inline="always")
def _may_raise(upper, best):
    """Whether a candidate q0 + F whose bound (q0 + the largest corner values, :func:`_upper`) is ``upper`` may
    raise the maximum ``best`` by more than the rounding of its own interpolation; where not, it is skipped.

    F is a convex combination of corner values at most the bound, so a skipped candidate can exceed ``best`` only
    by the rounding of F and of the bound: about (2^d + 2d + 5) u |best| at most for d interpolated axes
    (u = 2^-53: the weights' factors, the sum of 2^d products, the bound's lerp; 5e-15 relative for d = 5), the
    size of the rounding in which two exact forms of the interpolant differ anyway. A tie, a candidate whose exact
    value is the best's (values that saturate at a horizon: every switch then reaches the same exit time), is
    skipped rather than evaluated for its rounding: on geo-ns levels 9-10 three successors in four tie, and their
    look-ups had made those levels 2.5-3x slower than the others. So the bounded passes give the plain pass's maxima
    to within that rounding, never above them (the candidates they evaluate are the same numbers)."""
    return upper > best


@njit(inline="always")
def _upper(q0, bound, b, f, step):
    """q0 + the bound of a multilinear interpolant in a cell: the largest values of the faces across one axis
    (bound[b], bound[b + step]) interpolated along it with the fraction f."""
    lo = np.float64(bound[b])
    return q0 + lo + f * (np.float64(bound[b + step]) - lo)


@njit(inline="always")
def _axis_at(i, y, axes, starts, lens, strides, uni, spacing, yprev, cell, cix, frac):
    """Locate y[i] on axis i into the cache of :func:`_cell_at` (``cix``, ``cell``, ``frac`` at i), unless y[i]
    equals ``yprev[i]``, whose cell the cache holds."""
    if y[i] != yprev[i]:
        c, f = _locate(y[i], axes, starts[i], lens[i], uni[i], spacing[i])
        if f >= 1.0 - EXACT_TOL and c < lens[i] - 2:
            c += 1
            f = 0.0
        yprev[i] = y[i]
        cix[i] = c
        cell[i] = c * strides[i]
        frac[i] = f


@njit(inline="always")
def _cell_at(y, axes, starts, lens, strides, uni, spacing, yprev, cell, cix, frac):
    """The flat index of the lower corner of y's cell; per axis, ``cix`` its node, ``cell`` that node times the
    axis's stride and ``frac`` the fraction, a fraction within EXACT_TOL of 1 taken as the next node (the sweeps'
    rule, so that resource levels reached by rounding still count as exact). The three are a cache kept by the
    caller across calls: an axis whose coordinate equals ``yprev``'s is not located again (:func:`_axis_at`)."""
    b = 0
    for i in range(y.shape[0]):
        _axis_at(i, y, axes, starts, lens, strides, uni, spacing, yprev, cell, cix, frac)
        b += cell[i]
    return b


@njit(inline="always")
def _linear_in_cell(V, b, strides, frac, wbuf, obuf):
    """The multilinear interpolant of V in the cell of lower corner b with the fractions ``frac`` (from
    :func:`_cell_at`), skipping the corners of axes where the fraction is within EXACT_TOL of 0.

    The weights and flat offsets of the 2^k corners of the k axes that are not on a node are built as a tensor
    product, one axis at a time (2^(k+1) - 2 multiplications instead of 2^d d), in the corner order of
    ``corner_offsets`` and with each weight's factors multiplied in axis order, so the sum is the one of the
    plain 2^d-corner loop. ``wbuf`` / ``obuf``: scratch of 2^d entries."""
    n = 1
    wbuf[0] = 1.0
    obuf[0] = 0
    for i in range(frac.shape[0]):
        f = frac[i]
        if f <= EXACT_TOL:
            continue
        st = strides[i]
        g = 1.0 - f
        for j in range(n):
            wbuf[n + j] = wbuf[j] * f
            obuf[n + j] = obuf[j] + st
            wbuf[j] = wbuf[j] * g
        n *= 2
    if n == 1:
        return V[b]
    total = 0.0
    for j in range(n):
        total += wbuf[j] * V[b + obuf[j]]
    return total


@functools.lru_cache(maxsize=None)
def _shared_kernel(d: int):
    """:mod:`dcoc.kernels.shared_source`'s level kernels with the stencil unrolled for d axes (generic beyond
    MAX_UNROLLED_AXES), kept on disk (the module)."""
    from .codecache import specialize
    from .cpu import MAX_UNROLLED_AXES, _stencil_source

    lines = "" if d > MAX_UNROLLED_AXES else (_stencil_source(d) + "\nstencil_value = njit(inline='always')("
                                               "stencil_value)\n")
    return specialize("shared_source.py", lines)


def shared_level(W, ptr, base, q0, frac, L, offsets, best, bound=None, lead=None) -> None:
    """One level over stored successors shared by every level (:mod:`dcoc.kernels.shared_source`): best[s] =
    max(L[s], max_e q0[e] + F(W at base[e], frac[e])) for the successors e = ptr[s] .. ptr[s + 1] - 1; with
    ``bound`` (the cells' largest corner values along every axis but the last, :func:`cell_maxima`) and ``lead``,
    skipping those that cannot raise it beyond rounding (``shared_level_bounded``, :func:`_may_raise`)."""
    module = _shared_kernel(frac.shape[1])
    if bound is None:
        module.shared_level(W, ptr, base, q0, frac, L, offsets, best)
    else:
        module.shared_level_bounded(W, ptr, base, q0, frac, L, offsets, bound, lead, best)


@njit(parallel=True, cache=True)
def _neighbour_max(A, B, n, inner):
    """B[o, j, k] = max(A[o, j, k], A[o, min(j + 1, n - 1), k]) over the flat arrays A, B (axis j of n nodes)."""
    rows = A.shape[0] // inner
    for r in prange(rows):
        j = r % n
        a = r * inner
        c = a + inner if j + 1 < n else a
        for k in range(inner):
            x, y = A[a + k], A[c + k]
            B[a + k] = x if x >= y else y


def cell_maxima(values: np.ndarray, shape, axes=None) -> np.ndarray:
    """M[x] = the largest of ``values`` at the corners along ``axes`` (default: all) of the cell whose lower
    corner is node x (corners clamped to the grid ``shape``; rows of prod(shape) values each, flat), by one pass
    of neighbour maxima per axis. The multilinear interpolant in that cell, restricted to a line along the other
    axes, is at most the interpolation of M along it; with every axis, it is at most M[x]."""
    values = np.ascontiguousarray(values).reshape(-1)
    size = int(np.prod(shape))
    if values.size % max(size, 1):
        raise ValueError(f"values must hold whole rows of {size} entries, got {values.size}")
    axes = range(len(shape)) if axes is None else axes
    A, B = values.copy(), np.empty_like(values)
    for i in axes:
        if shape[i] > 1:
            _neighbour_max(A, B, int(shape[i]), int(np.prod(shape[i + 1:])))
            A, B = B, A
    return A


# grids of this many states and more use the pass with the model's dynamics compiled in: its compile (10 to 20 s for
# each model and process) is then small beside the solve, and it is the faster form per successor; smaller grids
# use the first-class form, compiled once and kept on disk
DIRECT_MIN_STATES = 10_000_000


@functools.lru_cache(maxsize=None)
def _first_class_pass(values: str):
    """The pass compiled for first-class ``step`` / ``inside`` arguments and values of dtype ``values``, loaded
    through the kernel cache (:mod:`dcoc.kernels.codecache`)."""
    from .codecache import specialize

    lines = (f"VALUES = {values!r}\n"
             "staged_pass_first_class = njit(first_class_signature(VALUES), parallel=True, error_model='numpy',\n"
             "                               cache=True)(_staged_pass)\n")
    return specialize("staged_source.py", lines).staged_pass_first_class


def staged_pass(step, in_g, in_v, X, U_switch, u_base, V, axes, starts, lens, strides, uni, spacing, offsets,
                max_steps, best, length, bound=None, bstr=None, shift: int = 0, axis: int = 0, level: int = -1,
                direct: bool | None = None):
    """Run the matrix-free pass of :mod:`dcoc.kernels.staged_source` (arguments as its ``staged_pass``; ``bound``
    and ``bstr`` None: no skipping): with the dynamics compiled in where ``direct`` (default: V has at least
    DIRECT_MIN_STATES entries), else through the first-class form. That form needs ``step`` and the tests to fit
    its signature (float64 vectors, an int64 time, a bool result) and V writable; where they do not, the direct
    form runs."""
    from . import staged_source

    bound = np.zeros(0, dtype=V.dtype) if bound is None else np.ascontiguousarray(bound, dtype=V.dtype)
    bstr = np.zeros(X.shape[1], dtype=np.int64) if bstr is None else np.ascontiguousarray(bstr, dtype=np.int64)
    last = line_axis(X.shape[1], axis)
    # the bound's largest value per node of the last axis (its innermost): the level's maximum over each slice
    line = bound.reshape(-1, int(lens[last]) if last >= 0 else 1).max(axis=0) if bound.size else bound
    args = (step, in_g, in_v, X, U_switch, u_base, V, axes, starts, lens, strides, uni, spacing, offsets,
            max_steps, best, length, bound, line, bstr, int(shift), int(axis), int(level), get_num_threads())
    if direct is None:
        direct = V.size >= DIRECT_MIN_STATES
    if not direct and V.dtype.name in ("float32", "float64"):
        try:
            return _first_class_pass(V.dtype.name)(*args)
        except TypeError:  # a step or V that does not fit the signature (the direct form raises a real error again)
            pass
    staged_source.staged_pass(*args)
