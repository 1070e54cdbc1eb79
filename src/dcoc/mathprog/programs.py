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


def build_program(model: LinearDCOC, x0, N: int, tau_lb: int = 1, kind: str = "milp", *, t0: int = 0,
                  big_m: float = 100.0, q=None, weight: float = 0.0) -> Program:
    """The program ``kind`` for horizon N from x0 at time t0 (x0 in the caller's units)."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if int(N) != N or N < 1:
        raise ValueError(f"N must be a positive integer, got {N}")
    if kind == "recovery":
        tau_lb = 1
    if int(tau_lb) != tau_lb or not 1 <= tau_lb <= N:
        raise ValueError(f"tau_lb must be an integer in 1 .. N = {N}, got {tau_lb}")
    if not big_m > 0:
        raise ValueError(f"big_m must be > 0, got {big_m}")
    if weight < 0:
        raise ValueError(f"weight must be >= 0, got {weight}")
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
    else:
        col_lo[eo:eo + ne] = 0.0
    if has_zeta:
        col_lo[zo:] = 0.0
    rows, cols, vals = [], [], []
    rlo, rhi = [], []
    r = 0
    x0h = model.normalize(np.asarray(x0, dtype=float))
    ident = np.arange(n)
    dyn_rows = np.zeros((N, n), dtype=np.int64)
    for t in range(N):
        s = model.step_data(t0 + t)
        # x_{t+1} - A x_t - B u_t - B_abs zeta_t = d_t (+ A x0 at t = 0)
        rr = r + ident
        dyn_rows[t] = rr
        rows.append(rr)
        cols.append(xo + t * n + ident)
        vals.append(np.ones(n))
        if t > 0:
            ii, jj = np.nonzero(s.A)
            rows.append(r + ii)
            cols.append(xo + (t - 1) * n + jj)
            vals.append(-s.A[ii, jj])
        ii, jj = np.nonzero(s.B)
        rows.append(r + ii)
        cols.append(uo + t * p + jj)
        vals.append(-s.B[ii, jj])
        if s.B_abs is not None:
            ii, jj = np.nonzero(s.B_abs)
            rows.append(r + ii)
            cols.append(zo + t * p + jj)
            vals.append(-s.B_abs[ii, jj])
        rhs = s.d + (s.A @ x0h if t == 0 else 0.0)
        rlo.append(rhs)
        rhi.append(rhs)
        r += n
        # control bounds and rows
        blo, bhi, rest = _bound_rows(s.Cc, s.bc)
        col_lo[uo + t * p:uo + (t + 1) * p] = blo
        col_hi[uo + t * p:uo + (t + 1) * p] = bhi
        if rest.size:
            Cr = s.Cc[rest]
            ii, jj = np.nonzero(Cr)
            rows.append(r + ii)
            cols.append(uo + t * p + jj)
            vals.append(Cr[ii, jj])
            rlo.append(np.full(rest.size, -np.inf))
            rhi.append(s.bc[rest])
            r += rest.size
        if has_zeta:  # u - zeta <= 0, -u - zeta <= 0
            for sign in (1.0, -1.0):
                rows += [r + np.arange(p), r + np.arange(p)]
                cols += [uo + t * p + np.arange(p), zo + t * p + np.arange(p)]
                vals += [np.full(p, sign), np.full(p, -1.0)]
                rlo.append(np.full(p, -np.inf))
                rhi.append(np.zeros(p))
                r += p
    state_rows = np.zeros(N + 1, dtype=np.int64)
    for t in range(1, N + 1):
        state_rows[t - 1] = r
        s = model.step_data(t0 + t)
        m = s.Cs.shape[0]
        ii, jj = np.nonzero(s.Cs)
        rows.append(r + ii)
        cols.append(xo + (t - 1) * n + jj)
        vals.append(s.Cs[ii, jj])
        if t >= tau_lb:
            rows.append(r + np.arange(m))
            cols.append(np.full(m, eo + t - tau_lb))
            vals.append(np.full(m, -(big_m if kind == "milp" else 1.0)))
        rlo.append(np.full(m, -np.inf))
        rhi.append(s.bs)
        r += m
    state_rows[N] = r
    mono_start = -1
    if kind != "recovery" and K > 1:  # e_{t-1} - e_t <= 0
        mono_start = r
        k = np.arange(K - 1)
        rows += [r + k, r + k]
        cols += [eo + k, eo + k + 1]
        vals += [np.ones(K - 1), -np.ones(K - 1)]
        rlo.append(np.full(K - 1, -np.inf))
        rhi.append(np.zeros(K - 1))
        r += K - 1
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(r, nv))
    return Program(kind, int(N), int(tau_lb), c, A, np.concatenate(rlo), np.concatenate(rhi), col_lo, col_hi, integ,
                   n, p, has_zeta, dyn_rows, state_rows, mono_start)
