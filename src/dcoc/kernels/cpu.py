"""Numba CPU kernels (the ``numba`` backend): value-iteration sweeps, Bellman backups, interpolation and the
closed-loop step loop.

The successor operator is stored compactly (see :mod:`dcoc.operator`): for each grid state s and control j, the
flat index ``base[s, j]`` of the lower corner of the grid cell holding f(x_s, u_j) (or -1 when f(x_s, u_j) is
outside G, where F = 0 by (2.56)) and the d cell fractions ``frac[s, j, :]``. The 2^d multilinear weights are
formed on the fly, so a sweep reads 4 (1 + d) bytes per (state, control) instead of 12 * 2^d for a CSR matrix.
Where all of a control's successors lie on the nodes of an axis (:func:`exact_axes`), that control's stencil
leaves out the axis's corners: 2^(d-1) loads instead of 2^d (the LEO coast keeps the mass on its node). The value
is the full stencil's up to rounding: fractions within EXACT_TOL = 1e-12 of 0 or 1 are taken as 0 or 1, far below
the 6e-8 relative rounding of the stored float32 fractions.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from .common import GainState


@njit(inline="always")
def _stencil_value(V, b, fr, offsets):
    d = fr.shape[0]
    total = 0.0
    for c in range(offsets.shape[0]):
        w = 1.0
        for i in range(d):
            if (c >> i) & 1:
                w *= fr[i]
            else:
                w *= 1.0 - fr[i]
        total += w * V[b + offsets[c]]
    return total


@njit(inline="always")
def gain_update(V_read, V_write, sv, best, K, e_prev, mode, delta, zeta, kmin, kmax):
    """The update of one state under the gain rule of :class:`dcoc.kernels.common.GainState`; returns (e, k e)."""
    v = V_read[sv]
    e = best - v
    k = K[sv] if K.shape[0] > 1 else K[0]  # one gain for all states (a uniform constant gain) or one per state
    if mode == 2:  # GAIN_DAMPED, (4.49)
        if e_prev[sv] * e >= 0.0:
            k = k + delta * e
        else:
            k = zeta * k
        if k < kmin:
            k = kmin
        elif k > kmax:
            k = kmax
        K[sv] = k
        e_prev[sv] = e
    dv = k * e
    V_write[sv] = v + dv
    if mode == 1:  # GAIN_ADAPTIVE, (2.37) / (4.48)
        kn = k + delta * e
        if kn < kmin:
            kn = kmin
        elif kn > kmax:
            kn = kmax
        K[sv] = kn
    return e, dv


def _stencil_source(d: int, exact=(), name: str = "stencil_value") -> str:
    """Source of an unrolled multilinear evaluation for d axes: 2^k loads and 2^k - 1 lerps over the k axes not in
    ``exact``. An exact axis's fraction is 0 or 1 (within EXACT_TOL): its node is taken, f(1) moving the lower
    corner up one stride (``off[1 << i]``), and its corners are left out."""
    free = [i for i in range(d) if i not in exact]
    lines = [f"def {name}(V, b, fr, off):"]
    lines += [f"    b = b + int(fr[{i}] + 0.5) * off[{1 << i}]" for i in exact]
    lines += [f"    f{i} = fr[{i}]" for i in free]
    corners = [sum(((c >> m) & 1) << a for m, a in enumerate(free)) for c in range(2 ** len(free))]
    # np.float64: with float32 values the lerps still run in float64 (numba's float() keeps float32)
    # the corner index unsigned: numba then leaves out the negative-index wrap-around of every load
    lines.append("    ub = np.uint64(b)")
    lines += [f"    a{c} = np.float64(V[ub + np.uint64(off[{full}])])" for c, full in enumerate(corners)]
    level = [f"a{c}" for c in range(len(corners))]
    for i in free:
        nxt = []
        for k in range(0, len(level), 2):
            name_ = f"l{i}_{k // 2}"
            lines.append(f"    {name_} = {level[k]} + f{i} * ({level[k + 1]} - {level[k]})")
            nxt.append(name_)
        level = nxt
    lines.append(f"    return {level[0]}")
    return "\n".join(lines)


# stencils are unrolled for up to MAX_UNROLLED_AXES axes (the generic loop beyond). An axis on which every successor
# of a control lies on a grid node (fraction within EXACT_TOL of 0 or 1: the fuel of a coasting spacecraft, a time
# axis the step is aligned with) is left out of that control's stencil, specialized per control for at most
# MAX_SPECIALIZED_CONTROLS controls
MAX_UNROLLED_AXES = 6
EXACT_TOL = 1e-12
MAX_SPECIALIZED_CONTROLS = 8


def exact_axes(base: np.ndarray, frac: np.ndarray, chunk: int = 1 << 20) -> tuple:
    """Per control j, the axes i with every successor in G (base >= 0) on a node: frac[s, j, i] within EXACT_TOL
    of 0 or 1 (the stored float32 fraction is then exactly 0, 1 or below 1e-12). Scanned ``chunk`` states at a
    time; () for a control where none is."""
    S, M, d = frac.shape
    if S == 0:
        return ((),) * M
    exact = np.ones((M, d), dtype=bool)
    for lo in range(0, S, chunk):
        fr = frac[lo:lo + chunk]
        on_node = (fr <= EXACT_TOL) | (fr >= 1.0 - EXACT_TOL)
        on_node |= (base[lo:lo + chunk] < 0)[:, :, None]
        exact &= on_node.all(axis=0)
        if not exact.any():
            break
    return tuple(tuple(int(i) for i in np.nonzero(row)[0]) for row in exact)


def _best_q_source(d: int, pattern: tuple) -> str:
    """Source of the maximum over controls, unrolled with one specialized stencil per control (``st{j}``)."""
    lines = ["def best_q(V, s, base, frac, gy, use_gy, gconst, off):", "    best = -np.inf"]
    for j in range(len(pattern)):
        lines += [f"    q = gy[s, {j}] if use_gy else gconst", f"    b = base[s, {j}]", "    if b >= 0:",
                  f"        q += st{j}(V, b, frac[s, {j}], off)", "    if q > best:", "        best = q"]
    lines.append("    return best")
    return "\n".join(lines)


def _sweep_specialization(d: int, MODE: int, pattern: tuple) -> str:
    """The lines appended to :mod:`dcoc.kernels.sweep_source` for d axes, gain rule MODE and ``pattern``."""
    lines = [f"MODE = {int(MODE)}"]
    if pattern:
        for j, exact in enumerate(pattern):
            lines += [_stencil_source(d, exact, f"st{j}"), f"st{j} = njit(inline='always')(st{j})"]
        lines += [_best_q_source(d, pattern), "best_q = njit(inline='always')(best_q)"]
    elif d <= MAX_UNROLLED_AXES:
        lines += [_stencil_source(d), "stencil_value = njit(inline='always')(stencil_value)"]
    return "\n".join(lines) + "\n"


@functools.lru_cache(maxsize=None)
def _sweep_kernels(d: int, MODE: int = 0, pattern: tuple = ()):
    """Sweep, in-place sweep and backup kernels (:mod:`dcoc.kernels.sweep_source`) specialized (unrolled) for d
    grid axes and compiled for one gain rule ``MODE`` (a compile-time constant: the branches of the other rules are
    not in the loop). ``pattern`` (:func:`exact_axes`, when some control has an exact axis): the maximum over
    controls unrolled, each control's stencil without its exact axes' corners. Kept on disk between processes
    (:mod:`dcoc.kernels.codecache`)."""
    from .codecache import specialize

    module = specialize("sweep_source.py", _sweep_specialization(d, MODE, pattern))
    return module.sweep_parallel, module.sweep_serial, module.backup


_EMPTY_G = np.zeros((1, 1))
# below this many (state, control) pairs a sweep runs on one thread: starting threads costs more
PARALLEL_MIN_PAIRS = 200_000


def _pattern(block) -> tuple:
    """The sweep kernels' ``pattern`` for a StencilBlock: its exact axes per control (found on the first call and
    kept on the block), or () for the generic kernel: where no control has one, or the block has more axes or
    controls than are unrolled."""
    _, M, d = block.frac.shape
    if d > MAX_UNROLLED_AXES or M > MAX_SPECIALIZED_CONTROLS:
        return ()
    if block.exact is None:
        block.exact = exact_axes(block.base, block.frac)
    return block.exact if any(block.exact) else ()


def _yield_args(gy, gconst):
    if gy is None:
        return _EMPTY_G, False, float(gconst)
    return gy, True, 0.0


def sweep(V_read, V_write, s0, block, active, gain: GainState, nchunks: int = 8):
    """One sweep of (2.24) under ``gain`` over the states s0 .. s0 + len(block) - 1.

    ``block`` has ``base``, ``frac``, ``offsets``, ``gy`` (None when g is constant ``gconst``). Jacobi when
    ``V_write is not V_read``, in place (Gauss-Seidel, lexicographic order) when it is. Returns
    (max |e_n| over active states, the signed Delta V of (2.68))."""
    gain.require(V_read.shape[0])
    gy, use_gy, gconst = _yield_args(block.gy, block.gconst)
    parallel, serial, _ = _sweep_kernels(block.frac.shape[2], gain.mode, _pattern(block))
    g = (gain.K, gain.e_prev, gain.delta, gain.zeta, gain.kmin, gain.kmax)  # the rule itself is compiled in
    if V_write is V_read or block.base.size < PARALLEL_MIN_PAIRS:
        emax, dvs = serial(V_read, V_write, s0, block.base, block.frac, gy, use_gy, gconst, block.offsets, active,
                           *g)
        return float(emax), float(dvs)
    e_out = np.zeros(nchunks)
    dv_out = np.zeros(nchunks)
    parallel(V_read, V_write, s0, block.base, block.frac, gy, use_gy, gconst, block.offsets, active, *g,
             nchunks, e_out, dv_out)
    if not np.all(np.isfinite(e_out)):
        return float("nan"), float("nan")
    i = int(np.argmax(np.abs(dv_out)))
    return float(e_out.max()), float(dv_out[i])


def backup(V_next, V_out, s0, block, active):
    """V_out = max_u g + F_next(f(x, u)) on the block's states (one backward step of a time-indexed DP)."""
    gy, use_gy, gconst = _yield_args(block.gy, block.gconst)
    kernel = _sweep_kernels(block.frac.shape[2], 0, _pattern(block))[2]
    kernel(V_next, V_out, s0, block.base, block.frac, gy, use_gy, gconst, block.offsets, active)


# --------------------------------------------------------------------------------------------------------------
# point evaluation of interpolants


@njit(inline="always")
def _locate(x, axes, start, q, uni, h):
    if q == 1:
        return 0, 0.0
    a0 = axes[start]
    a1 = axes[start + q - 1]
    if x <= a0:
        return 0, 0.0
    if x >= a1:
        return q - 2, 1.0
    if uni:
        pos = (x - a0) / h
        c = int(pos)
        if c > q - 2:
            c = q - 2
        f = pos - c
    else:
        lo = 0
        hi = q - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if axes[start + mid] <= x:
                lo = mid
            else:
                hi = mid
        c = lo
        f = (x - axes[start + c]) / (axes[start + c + 1] - axes[start + c])
    if f < 0.0:
        f = 0.0
    elif f > 1.0:
        f = 1.0
    return c, f


@njit
def _value_nearest(V, x, axes, starts, lens, strides, uni, spacing):
    b = 0
    for i in range(x.shape[0]):
        c, f = _locate(x[i], axes, starts[i], lens[i], uni[i], spacing[i])
        if f >= 0.5:
            c += 1
        b += c * strides[i]
    return V[b]


@njit(inline="always")
def _keys_weights(t, w):
    t2 = t * t
    t3 = t2 * t
    w[0] = 0.5 * (-t3 + 2.0 * t2 - t)
    w[1] = 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0)
    w[2] = 0.5 * (-3.0 * t3 + 4.0 * t2 + t)
    w[3] = 0.5 * (t3 - t2)


@njit
def _cubic_weights(x, axes, starts, lens, uni, spacing, idx, wts, cnt, w):
    """Per-axis nodes and weights of Keys cubic convolution (a = -1/2), as MATLAB's interpn 'cubic' on uniform
    grids; the ghost nodes at the ends follow Keys' rule f(-1) = 3 f(0) - 3 f(1) + f(2). Axes of fewer than 3
    points fall back to linear."""
    for i in range(x.shape[0]):
        q = lens[i]
        c, f = _locate(x[i], axes, starts[i], q, uni[i], spacing[i])
        if q < 3:
            cnt[i] = 2 if q == 2 else 1
            idx[i, 0] = c
            wts[i, 0] = 1.0 - f
            idx[i, 1] = c + 1 if q == 2 else c
            wts[i, 1] = f if q == 2 else 0.0
            continue
        _keys_weights(f, w)
        if c == 0:  # ghost node -1
            w[1] += 3.0 * w[0]
            w[2] -= 3.0 * w[0]
            w[3] += w[0]
            w[0] = 0.0
        if c + 2 > q - 1:  # ghost node q
            w[2] += 3.0 * w[3]
            w[1] -= 3.0 * w[3]
            w[0] += w[3]
            w[3] = 0.0
        cnt[i] = 4
        for k in range(4):
            j = c - 1 + k
            if j < 0:
                j = 0
            elif j > q - 1:
                j = q - 1
            idx[i, k] = j
            wts[i, k] = w[k]


def _cubic_sum_source(d: int) -> str:
    """Source of the tensor-product sum over the per-axis cubic nodes, nested loops for d axes."""
    lines = ["def cubic_sum(V, idx, wts, cnt, strides):", "    total = 0.0"]
    ind = "    "
    for i in range(d):
        prev_w = "1.0" if i == 0 else f"w{i - 1}"
        prev_o = "0" if i == 0 else f"o{i - 1}"
        lines += [f"{ind}for k{i} in range(cnt[{i}]):",
                  f"{ind}    w{i} = {prev_w} * wts[{i}, k{i}]",
                  f"{ind}    if w{i} == 0.0:", f"{ind}        continue",
                  f"{ind}    o{i} = {prev_o} + idx[{i}, k{i}] * strides[{i}]"]
        ind += "    "
    lines += [f"{ind}total += w{d - 1} * V[o{d - 1}]", "    return total"]
    return "\n".join(lines)


def _point_specialization(d: int) -> str:
    """The lines appended to :mod:`dcoc.kernels.point_source` for d grid axes."""
    lines = [f"D = {int(d)}", _cubic_sum_source(d), "cubic_sum = njit(inline='always')(cubic_sum)"]
    if d <= MAX_UNROLLED_AXES:
        lines += [_stencil_source(d), "stencil_value = njit(inline='always')(stencil_value)"]
    return "\n".join(lines) + "\n"


@functools.lru_cache(maxsize=None)
def _point_kernels(d: int):
    """Point evaluation, batch interpolation and the closed-loop step loop (:mod:`dcoc.kernels.point_source`),
    specialized for d grid axes; the batch kernels kept on disk between processes (:mod:`dcoc.kernels.codecache`)."""
    from .codecache import specialize

    module = specialize("point_source.py", _point_specialization(d))
    return module.interpolate_serial, module.interpolate_parallel, module.simulate


def interpolate(values, ga, points, method: int) -> np.ndarray:
    """Evaluate the interpolant of flat grid ``values`` at ``points`` (N, d); ``ga`` from GridArrays."""
    X = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, ga.ndim)
    out = np.empty(X.shape[0])
    serial, parallel, _ = _point_kernels(ga.ndim)
    args = (values, X, method, ga.axes, ga.starts, ga.lens, ga.strides, ga.uniform, ga.spacing, ga.offsets, out)
    if X.shape[0] < 20_000:
        serial(*args)
    else:
        parallel(*args, 16)
    return out


@njit(cache=True)
def _interpolate_rows(values, base, frac, offsets, out):
    n, d = frac.shape
    W = values.shape[1]
    for i in range(n):
        for c in range(offsets.shape[0]):
            w = 1.0
            for a in range(d):
                if (c >> a) & 1:
                    w *= frac[i, a]
                else:
                    w *= 1.0 - frac[i, a]
            if w != 0.0:
                r = base[i] + offsets[c]
                for j in range(W):
                    out[i, j] += w * values[r, j]


def interpolate_rows(values, base, frac, offsets) -> np.ndarray:
    """The multilinear interpolant of every column of ``values`` (S, k) at N points located on the grid (lower
    corners ``base`` (N,), cell fractions ``frac`` (N, d), corner ``offsets`` (2^d,)): shape (N, k). The corners
    are summed in order with each weight's factors in axis order, zero weights skipped, as the NumPy reference, so
    the results are the same to the bit."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    out = np.zeros((len(base), values.shape[1]))
    _interpolate_rows(values, np.ascontiguousarray(base, dtype=np.int64), np.ascontiguousarray(frac, dtype=np.float64),
                      np.ascontiguousarray(offsets, dtype=np.int64), out)
    return out


# --------------------------------------------------------------------------------------------------------------
# compiled closed-loop simulation


@njit(inline="always")
def _in_poly(x, C, b):
    for r in range(C.shape[0]):
        s = 0.0
        for i in range(x.shape[0]):
            s += C[r, i] * x[i]
        if not s <= b[r]:
            return False
    return True


def first_class_step():
    """numba's type of the compiled dynamics ``step(x, u, t, out)`` (float64 vectors, an int64 time) as a first-class
    function argument: a kernel compiled for it serves every model."""
    from numba import types

    vec = types.float64[::1]
    return types.FunctionType(types.void(vec, vec, types.int64, vec))


@functools.lru_cache(maxsize=None)
def _simulate_first_class(d: int, values: str):
    """The closed-loop step loop for d axes compiled for a first-class ``step`` and values of dtype ``values``
    (:mod:`dcoc.kernels.point_source`), kept on disk."""
    from .codecache import specialize

    lines = (_point_specialization(d) + f"simulate_first_class = njit(first_class_arguments({values!r}), "
             "cache=True)(simulate.py_func)\n")
    return specialize("point_source.py", lines).simulate_first_class


def _loop_arguments(step, x0, t0, U, order, gconst, value_args, C, b, Cv, bv, max_steps, record_every, tie_tol):
    """The closed-loop kernels' arguments in their types, ``value_args`` (a tuple: the value function's part)
    between the run's own."""
    f64 = np.float64
    return (step, np.ascontiguousarray(x0, f64), int(t0), np.ascontiguousarray(U, f64),
            np.ascontiguousarray(order, np.int64), float(gconst), *value_args, np.ascontiguousarray(C, f64),
            np.ascontiguousarray(b, f64), np.ascontiguousarray(Cv, f64), np.ascontiguousarray(bv, f64),
            int(max_steps), int(record_every), float(tie_tol))


def simulate_greedy(step, x0, t0, U, order, gconst, values, ga, method, C, b, Cv, bv, max_steps, record_every,
                    tie_tol):
    """Closed-loop run of the greedy policy (2.7) with compiled dynamics ``step(x, u, t, out)``; the run ends
    when C x <= b fails, the interpolant is used where Cv x <= bv (0 elsewhere). The loop is the one compiled for
    a first-class ``step`` (once for all models, kept on disk); a ``step`` or values that do not fit its signature
    run the loop compiled with ``step`` in it.

    Returns (tau, exited, recorded states, their times, recorded control indices; -1 for the final state)."""
    grid = (values, int(method), ga.axes, ga.starts, ga.lens, ga.strides, ga.uniform, ga.spacing, ga.offsets)
    args = _loop_arguments(step, x0, t0, U, order, gconst, grid, C, b, Cv, bv, max_steps, record_every, tie_tol)
    if values.dtype.name in ("float32", "float64"):
        try:
            return _simulate_first_class(ga.ndim, values.dtype.name)(*args)
        except TypeError:  # a step or values that do not fit the signature (the other form raises a real error)
            pass
    return _point_kernels(ga.ndim)[2](*args)


@functools.lru_cache(maxsize=None)
def _kriging_loops(d: int):
    """The closed-loop step loop with SMT's Kriging predictor for d inputs (:mod:`dcoc.kernels.point_source`'s
    ``greedy_loop`` with ``kriging_value``): compiled for a first-class ``step`` (kept on disk), and the loop that
    takes ``step`` as it is."""
    from .codecache import specialize

    lines = (f"D = {int(d)}\nscratch = kriging_scratch\nloop_value = kriging_value\n"
             "simulate_first_class = njit(kriging_arguments(), cache=True)(greedy_loop.py_func)\n")
    module = specialize("point_source.py", lines)
    return module.simulate_first_class, module.greedy_loop


def simulate_kriging_greedy(step, x0, t0, U, order, gconst, gamma, P, C, b, Cv, bv, max_steps, record_every,
                            tie_tol):
    """:func:`simulate_greedy` with V~ the Kriging predictor (gamma, P) of
    :meth:`dcoc.approximators.Kriging.compiled_form` in place of a grid interpolant; the same returns."""
    *arrays, ym, ys, corr = P
    P = (*(np.ascontiguousarray(a, np.float64) for a in arrays), float(ym), float(ys), int(corr))
    kriging = (np.ascontiguousarray(gamma, np.float64), P)
    args = _loop_arguments(step, x0, t0, U, order, gconst, kriging, C, b, Cv, bv, max_steps, record_every, tie_tol)
    first_class, loop = _kriging_loops(P[0].shape[1])
    try:
        return first_class(*args)
    except TypeError:  # a step that does not fit the first-class signature
        return loop(*args)
