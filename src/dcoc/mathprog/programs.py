"""The programs of Chapter 3 for a :class:`LinearDCOC`, built sparse in normalized coordinates:

- ``"milp"``: MILP (3.14) (MILP (3.8) is tau_lb = 1): min sum_{t >= tau_lb} delta_t with binary delta,
  delta_{t-1} <= delta_t, C x_t <= b (t < tau_lb) and C x_t <= b + 1 M delta_t (t >= tau_lb);
- ``"lp"``: LP (3.15) / (3.19): the same with epsilon_t >= 0 in place of M delta_t and weights q_t;
- ``"recovery"``: LP (3.20): min sum_{t=1}^{N} epsilon_t, C x_t <= b + 1 epsilon_t, no ordering of epsilon.

Variables, in this order: x_1..x_N (n each), u_0..u_{N-1} (p each), e_{tau_lb}..e_N, and zeta_0..zeta_{N-1} (p
each, zeta_t >= |u_t|, (3.32)-(3.34)) when the model has B_abs or the penalty weight w of (3.35)/(3.50) is > 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .linear_model import LinearDCOC

__all__ = ["Program", "build_program", "KINDS"]

KINDS = ("milp", "lp", "recovery")


@dataclass
class Program:
    """min c x s.t. row_lower <= A x <= row_upper, col_lower <= x <= col_upper, x_j integer where integrality."""

    kind: str
    N: int
    tau_lb: int
    c: np.ndarray
    A: sp.csr_matrix
    row_lower: np.ndarray
    row_upper: np.ndarray
    col_lower: np.ndarray
    col_upper: np.ndarray
    integrality: np.ndarray
    n: int
    p: int
    has_zeta: bool
    dyn_rows: np.ndarray  # (N, n) row of each dynamics equation (bounds d_t, + A_0 x0 at t = 0)
    state_rows: np.ndarray  # (N + 1,) start of the G rows of t = 1..N (state_rows[t - 1] .. state_rows[t])
    mono_start: int  # first row of e_{t-1} - e_t <= 0 (K - 1 rows), or -1

    @property
    def n_vars(self) -> int:
        return self.c.size

    def u_slice(self) -> slice:
        s = self.N * self.n
        return slice(s, s + self.N * self.p)

    def e_slice(self) -> slice:
        s = self.N * (self.n + self.p)
        return slice(s, s + self.N - self.tau_lb + 1)

    def controls(self, sol: np.ndarray) -> np.ndarray:
        return sol[self.u_slice()].reshape(self.N, self.p)

    def states_hat(self, sol: np.ndarray) -> np.ndarray:
        return sol[:self.N * self.n].reshape(self.N, self.n)

    def exit_indicator(self, sol: np.ndarray) -> np.ndarray:
        """delta_t / epsilon_t for t = 1..N (zeros before tau_lb)."""
        e = np.zeros(self.N)
        e[self.tau_lb - 1:] = sol[self.e_slice()]
        return e


def _bound_rows(C, b):
    """Split {C u <= b} into variable bounds (single-nonzero rows) and the remaining rows."""
    p = C.shape[1]
    lo, hi = np.full(p, -np.inf), np.full(p, np.inf)
    rest = []
    for r in range(C.shape[0]):
        nz = np.nonzero(C[r])[0]
        if nz.size == 1:
            j, a = nz[0], C[r, nz[0]]
            if a > 0:
                hi[j] = min(hi[j], b[r] / a)
            else:
                lo[j] = max(lo[j], b[r] / a)
        elif nz.size > 1:
            rest.append(r)
    return lo, hi, np.array(rest, dtype=int)


class RowBuilder:
    """Triplets and row bounds of a sparse constraint matrix, assembled block by block; ``r`` is the next row."""

    def __init__(self):
        self.rows, self.cols, self.vals, self.lo, self.hi = [], [], [], [], []
        self.r = 0
        self.nnz = 0  # triplets so far: where the next :meth:`add` puts its values

    def add(self, rr, cc, vv) -> None:
        self.rows.append(np.asarray(rr, dtype=np.int64).ravel())
        self.cols.append(np.asarray(cc, dtype=np.int64).ravel())
        self.vals.append(np.asarray(vv, dtype=float).ravel())
        self.nnz += self.vals[-1].size

    def bounds(self, lo, hi) -> None:
        """Bounds of the next rows (advances ``r`` by their number)."""
        hi = np.asarray(hi, dtype=float).ravel()
        lo = np.asarray(lo, dtype=float)
        self.lo.append(np.broadcast_to(lo.ravel() if lo.size == hi.size else lo, hi.shape).copy())
        self.hi.append(hi)
        self.r += hi.size

    def controls(self, steps, first_cols, col_lo, col_hi) -> None:
        """u in {C_c u <= b_c} for blocks of p columns, block k from ``first_cols[k]`` with the U of ``steps[k]`` (a
        :class:`NormalizedStep`): single-variable rows become bounds, the other rows follow block by block. Blocks
        that share a step object are assembled together (a time-invariant U is split into bounds once)."""
        first_cols = np.asarray(first_cols, dtype=np.int64)
        groups = {}
        for k, s in enumerate(steps):
            groups.setdefault(id(s), (s, []))[1].append(k)
        split = {g: _bound_rows(s.Cc, s.bc) for g, (s, _) in groups.items()}
        m = np.empty(len(steps), dtype=np.int64)
        for g, (_, ks) in groups.items():
            m[ks] = split[g][2].size
        start = np.concatenate([[0], np.cumsum(m)])  # the first row of each block
        hi = np.empty(int(start[-1]))
        for g, (s, ks) in groups.items():
            blo, bhi, rest = split[g]
            ks = np.asarray(ks)
            cols = first_cols[ks][:, None] + np.arange(s.Cc.shape[1])[None, :]
            col_lo[cols], col_hi[cols] = blo, bhi
            if rest.size:
                C = s.Cc[rest]
                i, j = np.nonzero(C)
                self.add(self.r + start[ks][:, None] + i[None, :], first_cols[ks][:, None] + j[None, :],
                         np.broadcast_to(C[i, j], (ks.size, i.size)))
                hi[start[ks][:, None] + np.arange(rest.size)[None, :]] = s.bc[rest]
        if hi.size:
            self.bounds(-np.inf, hi)

    def absolute(self, u_first: int, z_first: int, count: int) -> None:
        """u - zeta <= 0 and -u - zeta <= 0 for ``count`` consecutive pairs of columns, (3.34)."""
        k = np.arange(count)
        for sign in (1.0, -1.0):
            self.add(self.r + k, u_first + k, np.full(count, sign))
            self.add(self.r + k, z_first + k, np.full(count, -1.0))
            self.bounds(-np.inf, np.zeros(count))

    def matrix(self, n_vars: int) -> sp.csr_matrix:
        return sp.csr_matrix((np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))),
                             shape=(self.r, n_vars))


def _check_program_args(N, tau_lb, kind, big_m, weight) -> int:
    """The argument errors of :func:`build_program`; returns tau_lb (1 for the recovery LP)."""
    from ..validation import check_int, check_number

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    N = check_int(N, "N (the horizon)", 1)
    if kind == "recovery":
        tau_lb = 1
    tau_lb = check_int(tau_lb, f"tau_lb (with N = {N})", 1, N)
    check_number(big_m, "big_m", low=0.0, low_inclusive=False)
    check_number(weight, "weight", low=0.0)
    return tau_lb


def _columns(model: LinearDCOC, N: int, tau_lb: int, kind: str, q, weight: float):
    """The variables [x_1..x_N, u_0..u_{N-1}, e_{tau_lb}..e_N, zeta_0..zeta_{N-1}]: their offsets, costs (3.14a) /
    (3.35a), bounds and integrality. Returns (offsets (xo, uo, eo, zo), sizes (nu, ne, nv), has_zeta, c, col_lo,
    col_hi, integ)."""
    n, p = model.n, model.p
    has_zeta = model._Babs is not None or weight > 0
    K = N - tau_lb + 1
    nx, nu = N * n, N * p
    ne = K
    nz = nu if has_zeta else 0
    xo, uo, eo, zo = 0, nx, nx + nu, nx + nu + ne
    nv = nx + nu + ne + nz
    if q is None:
        qv = np.ones(K)
    else:
        qv = np.broadcast_to(np.asarray(q, dtype=float), (N,))[tau_lb - 1:]
        if np.any(qv <= 0):
            raise ValueError("the weights q_t must be > 0")
    c = np.zeros(nv)
    c[eo:eo + ne] = qv
    if has_zeta and weight > 0:
        c[zo:] = weight
    col_lo, col_hi = np.full(nv, -np.inf), np.full(nv, np.inf)
    integ = np.zeros(nv, dtype=bool)
    if kind == "milp":
        col_lo[eo:eo + ne], col_hi[eo:eo + ne] = 0.0, 1.0
        integ[eo:eo + ne] = True
        integ[uo:uo + nu] = np.tile(model.integer_mask, N)
    else:
        col_lo[eo:eo + ne] = 0.0
    if has_zeta:
        col_lo[zo:] = 0.0
    return (xo, uo, eo, zo), (nu, ne, nv), has_zeta, c, col_lo, col_hi, integ


def _dynamics_rows(rb: RowBuilder, steps, N: int, n: int, p: int, offsets, x0h) -> np.ndarray:
    """x_{t+1} - A_t x_t - B_t u_t - B_abs,t zeta_t = d_t (+ A_0 x0 at t = 0), t-major: row t n + i. Returns the
    row indices (N, n)."""
    xo, uo, _, zo = offsets
    add = rb.add
    T = np.arange(N)
    As = np.stack([steps[t].A for t in range(N)])
    Bs = np.stack([steps[t].B for t in range(N)])
    dyn_rows = (T[:, None] * n + np.arange(n)[None, :]).astype(np.int64)
    add(dyn_rows, xo + dyn_rows, np.ones((N, n)))
    t, i, j = np.nonzero(As[1:])
    add((t + 1) * n + i, xo + t * n + j, -As[1:][t, i, j])
    t, i, j = np.nonzero(Bs)
    add(t * n + i, uo + t * p + j, -Bs[t, i, j])
    if steps[0].B_abs is not None:
        Bz = np.stack([steps[t].B_abs for t in range(N)])
        t, i, j = np.nonzero(Bz)
        add(t * n + i, zo + t * p + j, -Bz[t, i, j])
    rhs = np.stack([steps[t].d for t in range(N)])
    rhs[0] += steps[0].A @ x0h
    rb.bounds(rhs, rhs)
    return dyn_rows


def exit_big_m(model: LinearDCOC, x0h, t0: int, N: int, big_m: float) -> list[np.ndarray]:
    """The big-M of each row of G_t, t = 1..N, in the MILP's C_t x_t - M e_t <= b_t: at least ``big_m``, and above
    every value C_t x_t - b_t takes on a trajectory of admissible controls from x0 (interval arithmetic,
    :meth:`LinearDCOC.reach_step`), so that no admissible control sequence is cut off (Assumptions 3.1-3.2; with
    unstable dynamics the states after an exit grow geometrically and a constant M makes feasible problems
    infeasible). Where U is unbounded no bound exists and ``big_m`` is used."""
    c, r = np.asarray(x0h, dtype=float), np.zeros(model.n)
    out = []
    for t in range(N):
        c, r = model.reach_step(c, r, t0 + t)
        out.append(model.big_m(c, r, t0 + t + 1, big_m))
    return out


def _state_rows(rb: RowBuilder, steps, N: int, n: int, tau_lb: int, offsets, e_coef) -> np.ndarray:
    """C_t x_t - M e_t <= b_t for t = 1..N (the e_t term from tau_lb on; ``e_coef`` is -1 for the LPs or, for the
    MILP, the rows' -M of :func:`exit_big_m`, one array per t). Returns the first row of each t (N + 1 entries, the
    last one past the block)."""
    xo, _, eo, _ = offsets
    add = rb.add
    ms = np.array([steps[t].Cs.shape[0] for t in range(1, N + 1)])
    state_rows = np.concatenate([[rb.r], rb.r + np.cumsum(ms)]).astype(np.int64)
    if np.all(ms == ms[0]):
        Cst = np.stack([steps[t].Cs for t in range(1, N + 1)])
        t, i, j = np.nonzero(Cst)
        add(state_rows[t] + i, xo + t * n + j, Cst[t, i, j])
    else:
        for t in range(1, N + 1):
            i, j = np.nonzero(steps[t].Cs)
            add(state_rows[t - 1] + i, xo + (t - 1) * n + j, steps[t].Cs[i, j])
    for k, t in enumerate(range(tau_lb, N + 1)):
        m = ms[t - 1]
        coef = np.full(m, e_coef) if np.ndim(e_coef) == 0 else -e_coef[t - 1]
        add(state_rows[t - 1] + np.arange(m), np.full(m, eo + k), coef)
    rb.bounds(-np.inf, np.concatenate([steps[t].bs for t in range(1, N + 1)]))
    return state_rows


def build_program(model: LinearDCOC, x0, N: int, tau_lb: int = 1, kind: str = "milp", *, t0: int = 0,
                  big_m: float = 100.0, q=None, weight: float = 0.0) -> Program:
    """The program ``kind`` for horizon N from x0 at time t0 (x0 in the caller's units)."""
    tau_lb = _check_program_args(N, tau_lb, kind, big_m, weight)
    N = int(N)
    n, p = model.n, model.p
    offsets, (nu, ne, nv), has_zeta, c, col_lo, col_hi, integ = _columns(model, N, tau_lb, kind, q, weight)
    _, uo, eo, zo = offsets
    K = ne
    steps = [model.step_data(t0 + t) for t in range(N + 1)]
    x0h = model.normalize(np.asarray(x0, dtype=float))
    rb = RowBuilder()
    dyn_rows = _dynamics_rows(rb, steps, N, n, p, offsets, x0h)
    rb.controls(steps[:N], uo + np.arange(N) * p, col_lo, col_hi)
    if has_zeta:
        rb.absolute(uo, zo, nu)
    e_coef = exit_big_m(model, x0h, t0, N, big_m) if kind == "milp" else -1.0
    state_rows = _state_rows(rb, steps, N, n, tau_lb, offsets, e_coef)
    mono_start = -1
    if kind != "recovery" and K > 1:  # e_{t-1} - e_t <= 0
        mono_start = rb.r
        k = np.arange(K - 1)
        rb.add(rb.r + k, eo + k, np.ones(K - 1))
        rb.add(rb.r + k, eo + k + 1, -np.ones(K - 1))
        rb.bounds(-np.inf, np.zeros(K - 1))
    A = rb.matrix(nv)
    rlo, rhi = np.concatenate(rb.lo), np.concatenate(rb.hi)
    return Program(kind, int(N), int(tau_lb), c, A, rlo, rhi, col_lo, col_hi, integ, n, p, has_zeta, dyn_rows,
                   state_rows, mono_start)
