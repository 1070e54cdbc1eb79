"""The NumPy/SciPy reference backend (``backend="numpy"``): every kernel of :mod:`dcoc.kernels` written again in
plain NumPy, from the definitions and not from the compiled code.

The Bellman operator is formed explicitly: the 2^d multilinear corner weights of each (state, control) successor
are built as arrays (for the deterministic sweeps as one SciPy CSR matrix per control), and the expectation of
(4.18) / (4.60) as a sum over corners, branches and the rows of the transition table. Jacobi sweeps are
vectorized; in-place (Gauss-Seidel) sweeps visit the states one by one in lexicographic order, as their
definition requires, so this backend is meant for checking the compiled one and for small problems, not for speed.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .common import (GAIN_ADAPTIVE, GAIN_DAMPED, METHOD_CUBIC, METHOD_LINEAR, METHOD_NEAREST, GainState,
                     GridArrays)

__all__ = ["ReferenceBackend", "BACKEND", "lockstep_level", "stencil_csr", "corner_weights"]


def corner_weights(frac: np.ndarray, n_corners: int) -> np.ndarray:
    """Multilinear weights (..., 2^d) from cell fractions (..., d): prod_i (f_i if bit i else 1 - f_i)."""
    f = np.asarray(frac, dtype=np.float64)
    w = np.ones(f.shape[:-1] + (n_corners,))
    for c in range(n_corners):
        for i in range(f.shape[-1]):
            w[..., c] *= f[..., i] if (c >> i) & 1 else 1.0 - f[..., i]
    return w


def stencil_csr(block, size: int) -> list[sp.csr_matrix]:
    """The block's successor operator as one CSR matrix (rows: the block's states, columns: all ``size`` grid
    states) per control; row s of matrix j holds the weights of f(x_s, u_j), none where it leaves G."""
    b = np.asarray(block.base, dtype=np.int64)
    S, M = b.shape
    off = np.asarray(block.offsets, dtype=np.int64)
    w = corner_weights(block.frac, off.size)
    mats = []
    for j in range(M):  # entries corner by corner (the summation order of duplicate entries is part of the result)
        rows = np.nonzero(b[:, j] >= 0)[0]
        cols = (b[rows, j][None, :] + off[:, None]).reshape(-1)
        vals = w[rows, j].T.reshape(-1)
        mats.append(sp.csr_matrix((vals, (np.tile(rows, off.size), cols)), shape=(S, size)))
    return mats


def _apply_gain(V_read, V_write, idx, best, gain: GainState):
    """The gain rule at the states ``idx`` (vectorized); returns (e, k e)."""
    v = V_read[idx]
    e = best - v
    k = gain.K[idx] if gain.K.size > 1 else np.full(len(idx), gain.K[0])
    if gain.mode == GAIN_DAMPED:
        k = np.where(gain.e_prev[idx] * e >= 0.0, k + gain.delta * e, gain.zeta * k)
        k = np.clip(k, gain.kmin, gain.kmax)
        gain.K[idx] = k
        gain.e_prev[idx] = e
    dv = k * e
    V_write[idx] = v + dv
    if gain.mode == GAIN_ADAPTIVE:
        gain.K[idx] = np.clip(k + gain.delta * e, gain.kmin, gain.kmax)
    return e, dv


def _summary(e, dv):
    """(max |e|, NaN if any is NaN; the signed k e of largest magnitude, the first one on ties)."""
    if e.size == 0:
        return 0.0, 0.0
    if np.isnan(e).any():
        return float("nan"), float("nan")
    i = int(np.argmax(np.abs(dv)))
    return float(np.max(np.abs(e))), float(dv[i])


def _finish(V_read, V_write, active, s0, S, e, dv):
    rows = s0 + np.arange(S)
    idle = rows[~active[rows]]
    if V_write is not V_read:
        V_write[idle] = V_read[idle]
    return _summary(e, dv)


def lockstep_level(problem, pts, U_switch, base_control, V, grid, beyond_grid, max_steps, interpolate):
    """One level of the exact per-level base-trajectory pass, all trajectories advanced together: for each start,
    the max over its base trajectory's states x_k (k = 0, 1, ..) and the switching controls of k + 1 + F(f(x_k, u_j)),
    and the base exit time; F the linear interpolant of V (by ``interpolate``) in G (and the grid box for
    ``beyond_grid='zero'``), 0 elsewhere. Returns (best, the longest base trajectory)."""
    ga = GridArrays.from_grid(grid)

    def F(Y):
        inside = problem.in_G(Y)
        if beyond_grid == "zero":
            inside &= np.all((Y >= grid.lower) & (Y <= grid.upper), axis=-1)
        out = np.zeros(Y.shape[0])
        if inside.any():
            out[inside] = interpolate(V, ga, Y[inside], METHOD_LINEAR)
        return out

    x = np.array(pts, dtype=float)
    alive = np.arange(x.shape[0])
    best = np.zeros(x.shape[0])
    for k in range(max_steps + 1):
        if alive.size == 0:
            return best, k
        if k == max_steps:
            raise ValueError(f"{alive.size} base trajectories are still in G after max_steps = {max_steps} "
                             "(Assumption 2.4 needs a finite exit time)")
        for u in U_switch:
            Y = np.asarray(problem.step(x, np.broadcast_to(u, (x.shape[0], problem.p))), dtype=float)
            best[alive] = np.maximum(best[alive], k + 1.0 + F(Y))
        x = np.asarray(problem.step(x, np.broadcast_to(base_control, (x.shape[0], problem.p))), dtype=float)
        stay = problem.in_G(x)
        best[alive[~stay]] = np.maximum(best[alive[~stay]], k + 1.0)
        alive, x = alive[stay], x[stay]
    return best, max_steps


class ReferenceBackend:
    """NumPy implementations of the kernel interface documented in :mod:`dcoc.kernels`."""

    name = "numpy"

    # -- deterministic sweeps ---------------------------------------------------------------------------------
    @staticmethod
    def _q_max(mats, gy, gconst, V, rows):
        """max over controls of g + P_j V at the block rows ``rows``."""
        q = np.stack([(m[rows] @ V) for m in mats], axis=1)
        q += gy[rows] if gy is not None else gconst
        return q.max(axis=1)

    def sweep(self, V_read, V_write, s0, block, active, gain: GainState, nchunks: int = 8):
        gain.require(V_read.size)
        S = len(block)
        mats = stencil_csr(block, V_read.size)
        rows = np.nonzero(active[s0:s0 + S])[0]
        if V_write is not V_read:  # Jacobi: every state from the previous iterate
            e, dv = _apply_gain(V_read, V_write, s0 + rows, self._q_max(mats, block.gy, block.gconst, V_read, rows),
                                gain)
        else:  # Gauss-Seidel in lexicographic order; each state's rows read straight from the CSR arrays (slicing
            # a scipy matrix per state and control cost 30x more)
            A = sp.vstack(mats, format="csr")
            ptr, idx, dat, J = A.indptr, A.indices, A.data, len(mats)
            e, dv = np.empty(rows.size), np.empty(rows.size)
            q = np.empty(J)
            for i, r in enumerate(rows):
                for j in range(J):
                    a, b = ptr[j * S + r], ptr[j * S + r + 1]
                    q[j] = dat[a:b] @ V_read[idx[a:b]]
                best = (q + (block.gy[r] if block.gy is not None else block.gconst)).max()
                ei, di = _apply_gain(V_read, V_write, np.array([s0 + r]), np.array([best]), gain)
                e[i], dv[i] = ei[0], di[0]
        return _finish(V_read, V_write, active, s0, S, e, dv)

    def backup(self, V_next, V_out, s0, block, active):
        S = len(block)
        mats = stencil_csr(block, V_next.size)
        rows = np.arange(S)
        out = self._q_max(mats, block.gy, block.gconst, V_next, rows)
        V_out[s0:s0 + S] = np.where(active[s0:s0 + S], out, 0.0)

    # -- stochastic / hybrid sweeps ---------------------------------------------------------------------------
    @staticmethod
    def _expected_q_max(V, op, s, w):
        """max_u g + sum_p P_theta sum_c weight sum_w' P_W(w' | w, x, p) V(corner, w') at the pairs (s, w)."""
        nW = op.table.shape[1]
        V2 = V.reshape(-1, nW)
        base = op.base[s, w].astype(np.int64)  # (N, M, B)
        wgt = corner_weights(op.frac[s, w], op.offsets.size)  # (N, M, B, 2^d)
        T = op.table[op.rows[s, w]]  # (N, B, nW)
        acc = np.zeros(base.shape)
        for c, off in enumerate(op.offsets):
            idx = np.where(base >= 0, base + off, 0)
            ev = np.einsum("nmbw,nbw->nmb", V2[idx], T)
            acc += wgt[..., c] * ev
        live = (base >= 0) & (op.prob[s, w] != 0.0)
        q = np.where(live, op.prob[s, w] * acc, 0.0).sum(axis=2)
        q += op.gy[s] if op.gy is not None else op.gconst
        return q.max(axis=1)

    def stochastic_sweep(self, V_read, V_write, op, active, gain: GainState):
        gain.require(V_read.size)
        nW = op.table.shape[1]
        flat = np.nonzero(active)[0]
        if V_write is not V_read:
            best = self._expected_q_max(V_read, op, flat // nW, flat % nW)
            e, dv = _apply_gain(V_read, V_write, flat, best, gain)
        else:
            e, dv = np.empty(flat.size), np.empty(flat.size)
            for i, sv in enumerate(flat):
                best = self._expected_q_max(V_read, op, np.array([sv // nW]), np.array([sv % nW]))
                ei, di = _apply_gain(V_read, V_write, np.array([sv]), best, gain)
                e[i], dv[i] = ei[0], di[0]
        return _finish(V_read, V_write, active, 0, V_read.size, e, dv)

    # -- interpolation ----------------------------------------------------------------------------------------
    @staticmethod
    def _axis_cells(x, ax):
        """Cell index and fraction of the points x on one axis (clamped to the axis)."""
        q = ax.size
        if q == 1:
            return np.zeros(x.size, dtype=np.int64), np.zeros(x.size)
        y = np.clip(x, ax[0], ax[-1])
        c = np.clip(np.searchsorted(ax, y, side="right") - 1, 0, q - 2)
        f = np.clip((y - ax[c]) / (ax[c + 1] - ax[c]), 0.0, 1.0)
        return c, f

    @staticmethod
    def _keys(f):
        """Keys cubic convolution weights (a = -1/2) of the nodes c - 1 .. c + 2 at fraction f."""
        f2, f3 = f * f, f * f * f
        return np.stack([0.5 * (-f3 + 2 * f2 - f), 0.5 * (3 * f3 - 5 * f2 + 2), 0.5 * (-3 * f3 + 4 * f2 + f),
                         0.5 * (f3 - f2)], axis=1)

    def _axis_nodes(self, x, ax, method):
        """Per-axis nodes (N, k) and weights (N, k) of the interpolation method."""
        c, f = self._axis_cells(x, ax)
        q = ax.size
        if method == METHOD_NEAREST:
            return (c + (f >= 0.5)).reshape(-1, 1), np.ones((x.size, 1))
        if method != METHOD_CUBIC or q < 3:
            hi = np.minimum(c + 1, q - 1)
            return np.stack([c, hi], axis=1), np.stack([1.0 - f, f if q > 1 else np.zeros_like(f)], axis=1)
        w = self._keys(f)
        lo = c == 0  # ghost node -1: f(-1) = 3 f(0) - 3 f(1) + f(2)
        w[lo, 1] += 3 * w[lo, 0]
        w[lo, 2] -= 3 * w[lo, 0]
        w[lo, 3] += w[lo, 0]
        w[lo, 0] = 0.0
        hi = c + 2 > q - 1  # ghost node q: f(q) = 3 f(q-1) - 3 f(q-2) + f(q-3)
        w[hi, 2] += 3 * w[hi, 3]
        w[hi, 1] -= 3 * w[hi, 3]
        w[hi, 0] += w[hi, 3]
        w[hi, 3] = 0.0
        nodes = np.clip(c[:, None] - 1 + np.arange(4)[None, :], 0, q - 1)
        return nodes, w

    @staticmethod
    def interpolate_rows(values, base, frac, offsets) -> np.ndarray:
        """Every column of ``values`` (S, k) interpolated at located points: (N, k) (see
        :func:`dcoc.kernels.cpu.interpolate_rows`)."""
        acc = np.zeros((len(base), values.shape[1]))
        for c, off in enumerate(offsets):
            wgt = np.ones(len(base))
            for i in range(frac.shape[1]):
                wgt *= frac[:, i] if (c >> i) & 1 else 1.0 - frac[:, i]
            nz = wgt != 0
            if nz.any():
                acc[nz] += wgt[nz, None] * values[base[nz] + off]
        return acc

    def interpolate(self, values, ga, points, method: int) -> np.ndarray:
        X = np.asarray(points, dtype=np.float64).reshape(-1, ga.ndim)
        out = np.zeros(X.shape[0])
        idx = np.zeros(X.shape[0], dtype=np.int64)
        wgt = np.ones(X.shape[0])
        terms = [(idx, wgt)]
        for i in range(ga.ndim):
            ax = ga.axes[ga.starts[i]:ga.starts[i] + ga.lens[i]]
            nodes, w = self._axis_nodes(X[:, i], ax, method)
            terms = [(b + nodes[:, k] * ga.strides[i], v * w[:, k]) for b, v in terms for k in range(nodes.shape[1])]
        for b, v in terms:
            out += v * values[b]
        return out

    # -- closed loop ------------------------------------------------------------------------------------------
    def simulate_greedy(self, step, x0, t0, U, order, gconst, values, ga, method, C, b, Cv, bv, max_steps,
                        record_every, tie_tol):
        """The loop of :func:`dcoc.kernels.cpu.simulate_greedy`, in Python (``step`` called from Python)."""
        x = np.array(x0, dtype=np.float64)
        y = np.empty_like(x)
        X, T, J = [], [], []
        t, exited = 0, False
        while t < max_steps:
            if not np.all(C @ x <= b):
                exited = True
                break
            best, jbest, ybest = -np.inf, -1, None
            for j in order:
                step(x, U[j], t0 + t, y)
                q = gconst
                if np.all(Cv @ y <= bv):
                    q += self.interpolate(values, ga, y[None], method)[0]
                if q > best + tie_tol:
                    best, jbest, ybest = q, j, y.copy()
            if t % record_every == 0:
                X.append(x.copy())
                T.append(t)
                J.append(jbest)
            x = ybest
            t += 1
        if not exited and not np.all(C @ x <= b):
            exited = True
        X.append(x.copy())
        T.append(t)
        J.append(-1)
        return t, exited, np.array(X), np.array(T, dtype=np.int64), np.array(J, dtype=np.int64)

    # -- base-trajectory VI -----------------------------------------------------------------------------------
    def base_trajectory_sweep(self, V_read, V_write, ptr, tsteps, base, frac, offsets, active, best, frozen,
                              order=None):
        """(2.57): V_new(s) = max over the states k of s's base trajectory and the switching controls j of
        t_k + 1 + F(f(x_k, u_j)); where ``frozen[s]`` only the stored maximizer best[s] = k M + j. Jacobi when
        V_write is not V_read; in place when it is, over the states in ``order`` (default grid order), each from
        the values so far. Returns max |V_new - V_old| over the active states."""
        S = ptr.size - 1
        w = corner_weights(frac, offsets.size)
        if V_write is not V_read:
            idle = np.nonzero(~active[:S])[0]
            V_write[idle] = V_read[idle]
        states = np.arange(S) if order is None or V_write is not V_read else order
        err = 0.0
        for s in states:
            if not active[s]:
                continue
            v = self._base_trajectory_value(V_read, s, ptr, tsteps, base, w, offsets, best, frozen[s])
            e = abs(v - V_read[s])
            if not e <= err:  # NaN propagates
                err = e
            V_write[s] = v
        return float(err)

    @staticmethod
    def _base_trajectory_value(V, s, ptr, tsteps, base, w, offsets, best, frozen_s):
        """(2.57) at state s from V (``w`` the corner weights of every stored successor): the stored maximizer's
        where ``frozen_s``, else the maximum over the base trajectory's states and switches (written to best[s])."""
        M = base.shape[1]
        rows = np.array([best[s] // M]) if frozen_s else np.arange(ptr[s], ptr[s + 1])
        b = base[rows].astype(np.int64)
        F = np.where(b >= 0, np.einsum("kmc,kmc->km", w[rows], V[np.where(b >= 0, b, 0)[..., None] + offsets]), 0.0)
        q = (tsteps[rows][:, None] + 1.0 + F).reshape(-1)
        if frozen_s:
            return q[best[s] % M]
        i = int(np.argmax(q))
        best[s] = ptr[s] * M + i
        return q[i]

    def staged_level(self, problem, pts, U_switch, base_control, V, grid, beyond_grid, max_steps, bound=None,
                     stage=None, block=1):
        """One level of the exact per-level base-trajectory pass (see :func:`lockstep_level`). ``bound``, ``stage``
        and ``block`` (with which a compiled backend skips successors that cannot raise a start's maximum) change
        nothing here: every successor is evaluated."""
        return lockstep_level(problem, pts, U_switch, base_control, V, grid, beyond_grid, max_steps,
                              self.interpolate)

    @staticmethod
    def shared_level(W, ptr, base, q0, frac, L, offsets, bound=None, lead=None):
        """One level over successors shared by every resource level (:mod:`dcoc.kernels.shared_source`): per start
        s, max(L[s], max over e = ptr[s] .. ptr[s + 1] - 1 of q0[e] + F(e)), F(e) the multilinear interpolant of
        W at the cell with lower corner base[e] and fractions frac[e] (corner c at base[e] + offsets[c]). ``bound``
        and ``lead`` (the cells' largest corner values and the successors evaluated first, with which a compiled
        backend skips successors that cannot raise the maximum) change nothing here: every successor is
        evaluated."""
        best = np.asarray(L, dtype=np.float64).copy()
        E, d = frac.shape
        if E == 0:
            return best
        bits = (np.arange(offsets.size)[:, None] >> np.arange(d)) & 1  # (2^d, d): corner c takes the upper node
        for lo in range(0, E, 1 << 18):
            fr = frac[lo:lo + (1 << 18)].astype(np.float64)
            w = np.prod(np.where(bits[None], fr[:, None, :], 1.0 - fr[:, None, :]), axis=2)
            F = np.einsum("ec,ec->e", w, W[base[lo:lo + (1 << 18), None].astype(np.int64) + offsets])
            q = q0[lo:lo + (1 << 18)] + F
            owner = np.searchsorted(ptr, np.arange(lo, lo + q.size), side="right") - 1
            np.maximum.at(best, owner, q)
        return best

    # -- threads and compilation ------------------------------------------------------------------------------
    def set_threads(self, n: int) -> None:
        """NumPy runs on one thread here (BLAS threads are not the algorithms' business)."""

    def threads(self) -> int:
        return 1


BACKEND = ReferenceBackend()
