"""Source of the point-evaluation kernels of :mod:`dcoc.kernels.cpu`: an interpolant at points, in batches, and
the closed-loop step loop of a greedy policy (``greedy_loop``), whose value at a successor is ``loop_value``: the
grid interpolant, or SMT's Kriging predictor where a specialization rebinds ``loop_value`` and ``scratch`` to
``kriging_value`` and ``kriging_scratch`` (:func:`dcoc.kernels.cpu.simulate_kriging_greedy`).

:func:`dcoc.kernels.cpu._point_kernels` compiles this file's text followed by the lines that specialize it for
the grid's number of axes: ``D``, ``stencil_value`` (the multilinear stencil unrolled) and ``cubic_sum`` (the cubic
tensor-product sum as nested loops). It is loaded through :mod:`dcoc.kernels.codecache`, so numba keeps the
compiled batch kernels on disk. The step loop ``simulate`` takes the model's compiled dynamics ``step`` as an
argument, which numba keys by the dispatcher itself (compiled again for every model, never kept on disk);
``simulate_first_class``, added by :func:`dcoc.kernels.cpu.simulate_greedy`'s specialization, is the same loop
compiled once for a first-class ``step`` (numba's ``FunctionType``, called through its address) and kept on disk.
"""

import numpy as np
from numba import njit, prange, types

from dcoc.kernels.cpu import _cubic_weights, _in_poly, _locate, _stencil_value, _value_nearest, first_class_step

D = 1
stencil_value = _stencil_value
cubic_sum = None  # set by the specialization (no generic form)


def first_class_arguments(values: str):
    """The argument types of ``simulate`` with ``step(x, u, t, out)`` a first-class function and the values V of
    dtype ``values``."""
    vec, mat, ints = types.float64[::1], types.float64[:, ::1], types.int64[::1]
    i, f = types.int64, types.float64
    return (first_class_step(), vec, i, mat, ints, f, getattr(types, values)[::1], i, vec, ints, ints, ints,
            types.boolean[::1], vec, ints, mat, vec, mat, vec, i, i, f)


def kriging_arguments():
    """The argument types of ``greedy_loop`` with a first-class ``step`` and the Kriging predictor's P."""
    vec, mat, ints = types.float64[::1], types.float64[:, ::1], types.int64[::1]
    i, f = types.int64, types.float64
    P = types.Tuple((mat, vec, vec, vec, vec, f, f, i))
    return (first_class_step(), vec, i, mat, ints, f, vec, P, mat, vec, mat, vec, i, i, f)


@njit(inline="always")
def value_at(V, x, method, axes, starts, lens, strides, uni, spacing, offsets, fr, idx, wts, cnt, w):
    if method == 1:
        return _value_nearest(V, x, axes, starts, lens, strides, uni, spacing)
    if method == 0:
        b = 0
        for i in range(D):
            c, f = _locate(x[i], axes, starts[i], lens[i], uni[i], spacing[i])
            b += c * strides[i]
            fr[i] = f
        return stencil_value(V, b, fr, offsets)
    _cubic_weights(x, axes, starts, lens, uni, spacing, idx, wts, cnt, w)
    return cubic_sum(V, idx, wts, cnt, strides)


@njit(inline="always")
def interpolate_range(V, X, lo, hi, method, axes, starts, lens, strides, uni, spacing, offsets, out):
    fr = np.empty(D)
    idx = np.empty((D, 4), dtype=np.int64)
    wts = np.empty((D, 4))
    cnt = np.empty(D, dtype=np.int64)
    w = np.empty(4)
    for p in range(lo, hi):
        out[p] = value_at(V, X[p], method, axes, starts, lens, strides, uni, spacing, offsets, fr, idx, wts,
                          cnt, w)


@njit(parallel=True, cache=True)
def interpolate_parallel(V, X, method, axes, starts, lens, strides, uni, spacing, offsets, out, nchunks):
    N = X.shape[0]
    size = (N + nchunks - 1) // nchunks
    for ci in prange(nchunks):
        interpolate_range(V, X, ci * size, min(N, (ci + 1) * size), method, axes, starts, lens, strides, uni,
                          spacing, offsets, out)


@njit(cache=True)
def interpolate_serial(V, X, method, axes, starts, lens, strides, uni, spacing, offsets, out):
    interpolate_range(V, X, 0, X.shape[0], method, axes, starts, lens, strides, uni, spacing, offsets, out)


@njit(inline="always")
def scratch():
    """The work arrays of ``loop_value``."""
    return (np.empty(D), np.empty((D, 4), dtype=np.int64), np.empty((D, 4)), np.empty(D, dtype=np.int64), np.empty(4))


@njit(inline="always")
def loop_value(V, y, P, S):
    """The value the closed loop maximizes at a successor y: the grid interpolant, P its grid arrays."""
    method, axes, starts, lens, strides, uni, spacing, offsets = P
    fr, idx, wts, cnt, w = S
    return value_at(V, y, method, axes, starts, lens, strides, uni, spacing, offsets, fr, idx, wts, cnt, w)


@njit(inline="always")
def kriging_scratch():
    """The work array of ``kriging_value``: the normalized successor."""
    return (np.empty(D),)


@njit(inline="always")
def kriging_value(V, y, P, S):
    """SMT's universal-Kriging predictor at y (see :meth:`dcoc.approximators.Kriging.compiled_form`): V = gamma,
    P = (training inputs normalized, theta, offset, scale, beta, y mean, y std, correlation code: 0 abs_exp,
    1 squar_exp, 2 matern32, 3 matern52)."""
    Xn, theta, off, scale, beta, ym, ys, corr = P
    z = S[0]
    trend = beta[0]
    for i in range(D):
        z[i] = (y[i] - off[i]) / scale[i]
        if beta.shape[0] > 1:
            trend += z[i] * beta[i + 1]
    total = 0.0
    for k in range(Xn.shape[0]):
        a = 0.0
        poly = 1.0
        for i in range(D):
            d = abs(z[i] - Xn[k, i])
            if corr == 0:
                a += theta[i] * d
            elif corr == 1:
                a += theta[i] * d * d
            else:
                L = (1.7320508075688772 if corr == 2 else 2.23606797749979) * d * theta[i]
                a += L
                poly *= 1.0 + L if corr == 2 else 1.0 + L + L * L / 3.0
        total += poly * np.exp(-a) * V[k]
    return ym + ys * (trend + total)


@njit
def greedy_loop(step, x0, t0, U, order, gconst, V, P, C, b, Cv, bv, max_steps, record_every, tie_tol):
    """The closed loop of the greedy policy (2.7): the run ends when C x <= b fails; ``loop_value(V, y, P, S)`` is
    used where Cv y <= bv (0 elsewhere). Returns (tau, exited, recorded states, their times, recorded control
    indices; -1 for the final state)."""
    n = x0.shape[0]
    S = scratch()
    x = x0.copy()
    y = np.empty(n)
    ybest = np.empty(n)
    nrec = max_steps // record_every + 2
    X = np.empty((nrec, n))
    T = np.empty(nrec, dtype=np.int64)
    J = np.empty(nrec, dtype=np.int64)
    rec = 0
    t = 0
    exited = False
    while t < max_steps:
        if not _in_poly(x, C, b):
            exited = True
            break
        best = -np.inf
        jbest = -1
        for jj in range(order.shape[0]):
            j = order[jj]
            step(x, U[j], t0 + t, y)
            q = gconst
            if _in_poly(y, Cv, bv):
                q += loop_value(V, y, P, S)
            if q > best + tie_tol:
                best = q
                jbest = j
                ybest[:] = y
        if t % record_every == 0:
            X[rec] = x
            T[rec] = t
            J[rec] = jbest
            rec += 1
        x[:] = ybest
        t += 1
    if not exited and not _in_poly(x, C, b):
        exited = True
    X[rec] = x
    T[rec] = t
    J[rec] = -1
    rec += 1
    return t, exited, X[:rec], T[:rec], J[:rec]


@njit
def simulate(step, x0, t0, U, order, gconst, V, method, axes, starts, lens, strides, uni, spacing, offsets,
             C, b, Cv, bv, max_steps, record_every, tie_tol):
    """:func:`greedy_loop` with the grid interpolant of V."""
    return greedy_loop(step, x0, t0, U, order, gconst, V, (method, axes, starts, lens, strides, uni, spacing, offsets),
                       C, b, Cv, bv, max_steps, record_every, tie_tol)
