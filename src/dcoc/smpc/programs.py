"""The tree MILP (5.27) and its LP relaxation (5.41) for x_{t+1} = A_t x_t + B_t u_t + E w_t on a scenario tree,
built sparse in the normalized coordinates of a :class:`dcoc.mathprog.LinearDCOC` (which holds A_t, B_t, G_t,
U_t; E maps the disturbance values into the state, the identity of (5.1) by default).

Variables: x_eta for the N non-root nodes (n each), u_eta for the non-leaf nodes (p each), delta_eta (binary in
the MILP, epsilon_eta >= 0 in the LP) for the non-root nodes (x0 is in G, so delta_root = 0), and gamma_eta >= |u_eta|
for the non-leaf nodes when the control penalty beta > 0 (Section 5.5.2). Objective (5.27a):
sum_eta leaf_mass_eta delta_eta + beta sum_eta 1' gamma_eta.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..mathprog.linear_model import LinearDCOC
from ..mathprog.programs import Program, RowBuilder
from ..mathprog.solver import SolveOutcome
from ..result import Status
from .tree import ScenarioTree

__all__ = ["build_tree_program", "TreeProgram", "TreeProgramTemplate", "TemplateCache", "solve_from_zero"]


class TreeProgram(Program):
    """A :class:`Program` with the tree's control layout: ``root_control(sol)`` is u_eta0; ``point(U)`` the
    feasible point that the controls U of the inner nodes give (a MIP start)."""

    point = None

    def root_control(self, sol) -> np.ndarray:
        s = self.N * self.n
        return sol[s:s + self.p]

    def node_controls(self, sol) -> np.ndarray:
        s = self.N * self.n
        return sol[s:s + self.n_inner * self.p].reshape(-1, self.p)


def _tree_columns(tree: ScenarioTree, n: int, p: int, kind: str, weights: np.ndarray, integer_mask):
    """The variables [x_eta (eta = 1..N), u_eta of the inner nodes, delta_eta (eta = 1..N), gamma (one per inner node
    and penalty term)]: the inner nodes and their slots, the offsets, costs (5.27a) / (5.41a), bounds and
    integrality."""
    N = tree.N
    inner = np.nonzero(~tree.is_leaf)[0]  # nodes with controls; the root is inner (N >= 1)
    slot = np.full(N + 1, -1, dtype=np.int64)
    slot[inner] = np.arange(inner.size)
    ni = inner.size
    xo, uo = 0, N * n
    do = uo + ni * p
    go = do + N
    has_g = weights.size > 0
    nv = go + ni * weights.size
    c = np.zeros(nv)
    c[do:do + N] = tree.leaf_mass[1:]
    if has_g:
        c[go:] = np.tile(weights, ni)
    col_lo, col_hi = np.full(nv, -np.inf), np.full(nv, np.inf)
    integ = np.zeros(nv, dtype=bool)
    col_lo[do:do + N] = 0.0
    if kind == "milp":
        col_hi[do:do + N] = 1.0
        integ[do:do + N] = True
        integ[uo:do] = np.tile(integer_mask, ni)  # integral controls stay integral in the MILP (the LP relaxes them)
    if has_g:
        col_lo[go:] = 0.0
    return inner, slot, (xo, uo, do, go), has_g, nv, c, col_lo, col_hi, integ


def _tree_dynamics_rows(rb: RowBuilder, model: LinearDCOC, tree: ScenarioTree, t0: int, Wv, E, slot, offsets):
    """x_eta - A x_pre(eta) - B u_pre(eta) = d + E w_pre(eta) (normalized; the term A x0 of the root's children is
    added by :meth:`TreeProgramTemplate.program`), one block of n rows per node eta = 1..N (the first rows). Returns
    the row indices (N, n)."""
    n, p, N = model.n, model.p, tree.N
    xo, uo, _, _ = offsets
    add = rb.add
    eta = np.arange(1, N + 1)
    pre = tree.parent[1:]
    t_pre = t0 + tree.depth[pre]
    rhs = np.zeros((N, n))
    dyn = (eta - 1)[:, None] * n + np.arange(n)[None, :]
    add(dyn, xo + dyn, np.ones((N, n)))
    for t in np.unique(t_pre):
        sel = np.nonzero(t_pre == t)[0]
        s = model.step_data(int(t))
        pr = pre[sel]
        nonroot = pr > 0
        if nonroot.any():
            ii, jj = np.nonzero(s.A)
            e_ = sel[nonroot]
            add(dyn[e_][:, ii], xo + (pr[nonroot][:, None] - 1) * n + jj[None, :],
                np.broadcast_to(-s.A[ii, jj], (e_.size, ii.size)))
        ii, jj = np.nonzero(s.B)
        add(dyn[sel][:, ii], uo + slot[pr][:, None] * p + jj[None, :],
            np.broadcast_to(-s.B[ii, jj], (sel.size, ii.size)))
        rhs[sel] = s.d + (Wv[tree.w[pr]] @ E.T) * model.O
    rb.bounds(rhs, rhs)
    return dyn


def tree_big_m(model: LinearDCOC, tree: ScenarioTree, t0: int, x0h, Wv, E, big_m: float) -> dict:
    """The big-M of the rows of every node (eta -> array over the rows of G at its time): at least ``big_m`` and above
    every value C x_eta - b takes along the node's path with admissible controls (interval arithmetic through
    :meth:`LinearDCOC.reach_step`, the path's disturbances added), as :func:`dcoc.mathprog.programs.exit_big_m` does
    for the open-loop MILP."""
    n = model.n
    c = np.zeros((tree.N + 1, n))
    r = np.zeros((tree.N + 1, n))
    c[0] = x0h
    out = {}
    depth = tree.depth
    for k in range(1, int(depth.max()) + 1 if tree.N else 1):
        sel = np.nonzero(depth == k)[0]
        pre = tree.parent[sel]
        t = int(t0 + k - 1)
        cs, rs = model.reach_step(c[pre], r[pre], t)
        c[sel] = cs + (Wv[tree.w[pre]] @ E.T) * model.O
        r[sel] = rs
        out.update(zip(sel.tolist(), model.big_m(c[sel], r[sel], t + 1, big_m)))
    return out


def _tree_state_rows(rb: RowBuilder, model: LinearDCOC, tree: ScenarioTree, t0: int, offsets, milp: bool) -> list:
    """C x_eta - M delta_eta <= b for every node eta = 1..N (M = 1 for the LP; for the MILP the per-node M of
    :func:`tree_big_m`, filled in per root by :meth:`TreeProgramTemplate.program`). Returns, for the MILP, the
    blocks of M coefficients as (first triplet, nodes, rows per node)."""
    n = model.n
    xo, _, do, _ = offsets
    eta = np.arange(1, tree.N + 1)
    t_node = t0 + tree.depth[eta]
    blocks = []
    for t in np.unique(t_node):
        s = model.step_data(int(t))
        sel = eta[t_node == t]
        m = s.Cs.shape[0]
        ii, jj = np.nonzero(s.Cs)
        rr = rb.r + np.arange(sel.size)[:, None] * m
        rb.add(rr + ii[None, :], xo + (sel[:, None] - 1) * n + jj[None, :],
               np.broadcast_to(s.Cs[ii, jj], (sel.size, ii.size)))
        if milp:
            blocks.append((rb.nnz, sel, m))
        rb.add(rr + np.arange(m)[None, :], np.broadcast_to(do + sel[:, None] - 1, (sel.size, m)),
               -np.ones((sel.size, m)))
        rb.bounds(-np.inf, np.tile(s.bs, sel.size))
    return blocks


def _physical_rows(model: LinearDCOC, D: np.ndarray):
    """Rows D x in the caller's units as D_hat x_hat - offset (x = (x_hat - o) / O)."""
    return D / model.O[None, :], D @ (model.o / model.O)


def _penalty_terms(model: LinearDCOC, beta, penalty):
    """The penalized terms |P_x x_eta + P_u u_eta| of the inner nodes with their weights: one per control with
    beta_j > 0 (gamma_eta >= |u_eta| of (5.27a) / (5.51m)), then the rows of ``penalty``."""
    n, p = model.n, model.p
    b = np.asarray(beta, dtype=float) if np.ndim(beta) else np.full(p, float(beta))
    if b.shape != (p,) or not np.all(np.isfinite(b)) or (b < 0).any():
        raise ValueError(f"beta must be >= 0, a number or one weight per control ({p}), got {beta!r}")
    sel = np.nonzero(b > 0)[0]
    Px, Pu, wts = [np.zeros((sel.size, n))], [np.eye(p)[sel]], [b[sel]]
    if penalty is not None:
        px, pu = (np.atleast_2d(np.asarray(v, dtype=float)) for v in penalty[:2])
        pw = np.ravel(np.asarray(penalty[2], dtype=float))
        k = pw.size
        if px.shape != (k, n) or pu.shape != (k, p) or (pw < 0).any():
            raise ValueError(f"penalty must be (P_x (k, {n}), P_u (k, {p}), weights (k,) >= 0), got shapes "
                             f"{px.shape}, {pu.shape}, {pw.shape}")
        Px.append(px)
        Pu.append(pu)
        wts.append(pw)
    return np.concatenate(Px), np.concatenate(Pu), np.concatenate(wts)


def _penalty_rows(rb: RowBuilder, model: LinearDCOC, inner, offsets, Px, Pu) -> list:
    """gamma >= P_x x_eta + P_u u_eta and gamma >= -(P_x x_eta + P_u u_eta) for every inner node and term
    (x_eta0 = x0 is a constant: its rows' bounds are set per root by :meth:`TreeProgramTemplate.program`);
    node-major, term-minor, as the columns. Returns (sign, rows) of the root's rows."""
    n, p = model.n, model.p
    xo, uo, _, go = offsets
    K = Px.shape[0]
    Pxh, off = _physical_rows(model, Px)
    ni = inner.size
    const = np.zeros((ni, K))  # the part of P_x x_eta that is not a variable
    const[inner != 0] = -off
    g = go + np.arange(ni * K).reshape(ni, K)
    root = []
    for sign in (1.0, -1.0):
        rows = rb.r + np.arange(ni * K).reshape(ni, K)
        root.append((sign, rows[inner == 0].ravel()))
        ii, jj = np.nonzero(Pu)
        rb.add(rows[:, ii], uo + np.arange(ni)[:, None] * p + jj[None, :], np.broadcast_to(sign * Pu[ii, jj],
                                                                                            (ni, ii.size)))
        nr = np.nonzero(inner != 0)[0]
        ii, jj = np.nonzero(Pxh)
        if nr.size and ii.size:
            rb.add(rows[nr][:, ii], xo + (inner[nr][:, None] - 1) * n + jj[None, :],
                   np.broadcast_to(sign * Pxh[ii, jj], (nr.size, ii.size)))
        rb.add(rows, g, -np.ones((ni, K)))
        rb.bounds(-np.inf, -sign * const)
    return root


def _link_rows(rb: RowBuilder, model: LinearDCOC, tree: ScenarioTree, offsets, slot, links) -> None:
    """D_x x_eta + D_u u_pre(eta) <= h for every node eta = 1..N (the child's state with its parent's control, as
    (5.51h)-(5.51i))."""
    n, p, N = model.n, model.p, tree.N
    Dx, Du = (np.atleast_2d(np.asarray(v, dtype=float)) for v in links[:2])
    h = np.ravel(np.asarray(links[2], dtype=float))
    if Dx.shape != (h.size, n) or Du.shape != (h.size, p):
        raise ValueError(f"links must be (D_x (r, {n}), D_u (r, {p}), h (r,)), got shapes {Dx.shape}, {Du.shape}, "
                         f"{h.shape}")
    xo, uo, _, _ = offsets
    Dxh, off = _physical_rows(model, Dx)
    r = h.size
    eta = np.arange(1, N + 1)
    rows = rb.r + (eta - 1)[:, None] * r + np.arange(r)[None, :]
    ii, jj = np.nonzero(Dxh)
    rb.add(rows[:, ii], xo + (eta[:, None] - 1) * n + jj[None, :], np.broadcast_to(Dxh[ii, jj], (N, ii.size)))
    ii, jj = np.nonzero(Du)
    rb.add(rows[:, ii], uo + slot[tree.parent[1:]][:, None] * p + jj[None, :], np.broadcast_to(Du[ii, jj],
                                                                                              (N, ii.size)))
    rb.bounds(-np.inf, np.tile(h + off, N))


class TreeProgramTemplate:
    """MILP (5.27) (``kind="milp"``) or LP (5.41) (``"lp"``) on ``tree`` with everything that does not depend on
    the root state x0 assembled once: :meth:`program` completes it for an x0 (the term A x0 of the root's children,
    the big-M of every node from x0's reachable boxes, the root's penalty rows, fixed controls). A closed loop that
    meets the same tree again (the trees depend on w only) builds each program in a fraction of the time.
    Arguments as :func:`build_tree_program`."""

    def __init__(self, model: LinearDCOC, tree: ScenarioTree, w_values, *, t0: int = 0, kind: str = "milp", E=None,
                 big_m: float = 100.0, beta=0.0, penalty=None, links=None):
        if kind not in ("milp", "lp"):
            raise ValueError(f"kind must be 'milp' or 'lp', got {kind!r}")
        if tree.N < 1:
            raise ValueError("the tree needs at least one node besides the root")
        n, p, N = model.n, model.p, tree.N
        Wv = np.asarray(w_values, dtype=float).reshape(-1, 1) if np.ndim(w_values) == 1 else np.asarray(w_values,
                                                                                                          float)
        E = np.eye(n) if E is None else np.asarray(E, dtype=float).reshape(n, -1)
        if E.shape[1] != Wv.shape[1]:
            raise ValueError(f"E must have shape (n, q) = ({n}, {Wv.shape[1]}), got {E.shape}")
        Px, Pu, weights = _penalty_terms(model, beta, penalty)
        inner, slot, offsets, has_g, nv, c, col_lo, col_hi, integ = _tree_columns(tree, n, p, kind, weights,
                                                                                  model.integer_mask)
        _, uo, do, go = offsets
        ni = inner.size
        rb = RowBuilder()
        dyn = _tree_dynamics_rows(rb, model, tree, t0, Wv, E, slot, offsets)
        rb.controls([model.step_data(int(t)) for t in t0 + tree.depth[inner]], uo + np.arange(ni) * p, col_lo,
                    col_hi)  # controls of the inner nodes
        root_penalty = _penalty_rows(rb, model, inner, offsets, Px, Pu) if has_g else []
        if links is not None:
            _link_rows(rb, model, tree, offsets, slot, links)
        m_blocks = _tree_state_rows(rb, model, tree, t0, offsets, kind == "milp")
        eta = np.arange(1, N + 1)
        pre = tree.parent[1:]
        nr = np.nonzero(pre > 0)[0]  # delta_pre - delta_eta <= 0
        if nr.size:
            k = np.arange(nr.size)
            rb.add(rb.r + k, do + pre[nr] - 1, np.ones(nr.size))
            rb.add(rb.r + k, do + eta[nr] - 1, -np.ones(nr.size))
            rb.bounds(-np.inf, np.zeros(nr.size))
        rows, cols, vals = (np.concatenate(v) for v in (rb.rows, rb.cols, rb.vals))
        # the matrix's structure once, and where each triplet's value sits in it (no triplet repeats a position)
        order = sp.csr_matrix((np.arange(1.0, vals.size + 1.0), (rows, cols)), shape=(rb.r, nv))
        if order.nnz != vals.size:
            raise AssertionError("tree program: two coefficients at one position")
        taken = order.data.astype(np.int64) - 1
        self.slot_of = np.empty(vals.size, dtype=np.int64)
        self.slot_of[taken] = np.arange(vals.size)
        self.A = sp.csr_matrix((vals[taken], order.indices, order.indptr), shape=(rb.r, nv))
        self.row_lo, self.row_hi = np.concatenate(rb.lo), np.concatenate(rb.hi)
        self.model, self.tree, self.t0, self.kind, self.Wv, self.E, self.big_m = model, tree, t0, kind, Wv, E, big_m
        self.c, self.col_lo, self.col_hi, self.integ = c, col_lo, col_hi, integ
        self.inner, self.slot, self.offsets, self.nv, self.Px, self.Pu, self.has_g = (inner, slot, offsets, nv,
                                                                                      Px, Pu, has_g)
        self.dyn, self.m_blocks, self.root_penalty = dyn, m_blocks, root_penalty
        self.root_children = np.nonzero(pre == 0)[0]

    def program(self, x0, fixed_controls=None) -> TreeProgram:
        """The program from the root state ``x0`` (the caller's units); ``fixed_controls`` as in
        :func:`build_tree_program`."""
        model, tree, t0 = self.model, self.tree, self.t0
        ni, p = self.inner.size, model.p
        x0 = np.asarray(x0, dtype=float)
        x0h = model.normalize(x0)
        lo, hi = self.row_lo.copy(), self.row_hi.copy()
        r = self.dyn[self.root_children].ravel()
        lo[r] += np.tile(model.step_data(int(t0)).A @ x0h, self.root_children.size)
        hi[r] = lo[r]
        for sign, rows in self.root_penalty:
            hi[rows] = -sign * np.tile(self.Px @ x0, rows.size // self.Px.shape[0])
        A = self.A
        if self.m_blocks:
            data = A.data.copy()
            M = tree_big_m(model, tree, t0, x0h, self.Wv, self.E, self.big_m)
            for first, sel, m in self.m_blocks:
                data[self.slot_of[first:first + sel.size * m]] = -np.stack([M[int(e)] for e in sel]).ravel()
            A = sp.csr_matrix((data, A.indices, A.indptr), shape=A.shape)
        col_lo, col_hi = self.col_lo, self.col_hi
        if fixed_controls is not None:
            fx = np.asarray(fixed_controls, dtype=float)
            if fx.shape != (ni, p):
                raise ValueError(f"fixed_controls must have shape (inner nodes, p) = ({ni}, {p}), got {fx.shape}")
            k, j = np.nonzero(~np.isnan(fx))
            uo = self.offsets[1]
            col_lo, col_hi = col_lo.copy(), col_hi.copy()
            col_lo[uo + k * p + j] = col_hi[uo + k * p + j] = fx[k, j]
        prog = TreeProgram(self.kind, tree.N, 1, self.c, A, lo, hi, col_lo, col_hi, self.integ, model.n, p,
                           self.has_g, self.dyn.astype(np.int64), np.zeros(1, dtype=np.int64), -1)
        prog.n_inner = ni
        prog.inner = self.inner
        prog.point = _point_function(model, tree, t0, x0, x0h, self.Wv, self.E, self.slot, self.offsets, self.nv,
                                     self.Px, self.Pu, fixed_controls)
        return prog


def build_tree_program(model: LinearDCOC, tree: ScenarioTree, x0, w_values, *, t0: int = 0, kind: str = "milp",
                       E=None, big_m: float = 100.0, beta=0.0, penalty=None, links=None,
                       fixed_controls=None) -> TreeProgram:
    """MILP (5.27) (``kind="milp"``) or LP (5.41) (``"lp"``) on ``tree`` from x0 (the caller's units).

    beta : weight of gamma_eta >= |u_eta| in the objective, one number for every control or one per control
        (0: not penalized), as (5.27a) with the penalty of Section 5.5.2 or (5.51m).
    penalty : optional (P_x (k, n), P_u (k, p), weights (k,)): more terms weight * |P_x x_eta + P_u u_eta| for every
        inner node (x_eta0 = x0 is a constant), e.g. the lane-change penalty |l_eta - l_pre(eta)| of (5.60q)-(5.60r)
        with the previous lane held in the state.
    links : optional (D_x (r, n), D_u (r, p), h (r,)): D_x x_eta + D_u u_pre(eta) <= h for every node eta != eta0,
        e.g. (5.51h)-(5.51i) (caller's units).
    fixed_controls : optional (inner nodes, p) with NaN where free: controls fixed per node by their bounds, e.g.
        the per-lane accelerations of (5.60e) (node order: ``TreeProgram.inner``).

    One call of :class:`TreeProgramTemplate` and its :meth:`~TreeProgramTemplate.program`; a controller that
    solves on the same trees again keeps the templates (:class:`TemplateCache`)."""
    return TreeProgramTemplate(model, tree, w_values, t0=t0, kind=kind, E=E, big_m=big_m, beta=beta,
                               penalty=penalty, links=links).program(x0, fixed_controls)


def _frozen(v):
    """A hashable stand-in for a setting (arrays by shape and bytes)."""
    if isinstance(v, (tuple, list)):
        return tuple(_frozen(x) for x in v)
    if isinstance(v, np.ndarray):
        return (v.shape, v.dtype.str, v.tobytes())
    return v


class TemplateCache:
    """:class:`TreeProgramTemplate` s by (model, tree, settings), for controllers that meet the same trees again.
    The model and the tree are held with their template, so that their ids stay theirs; a copy (a controller sent
    to a Dask worker) starts empty. A time-varying model's template (it depends on t0) is built and not kept."""

    def __init__(self):
        self._templates = {}

    def __getstate__(self):
        return {"_templates": {}}

    def __len__(self) -> int:
        return len(self._templates)

    def __call__(self, model: LinearDCOC, tree: ScenarioTree, w_values, *, t0: int = 0,
                 **settings) -> TreeProgramTemplate:
        if not getattr(model, "time_invariant", False):
            return TreeProgramTemplate(model, tree, w_values, t0=t0, **settings)
        key = (id(model), id(tree), _frozen(np.asarray(w_values, dtype=float)),
               tuple(sorted((k, _frozen(np.asarray(v, dtype=float) if isinstance(v, (list, float, int)) else v))
                            for k, v in settings.items())))
        hit = self._templates.get(key)
        if hit is None or hit.model is not model or hit.tree is not tree:
            hit = TreeProgramTemplate(model, tree, w_values, **settings)  # t0 = 0: every step alike
            self._templates[key] = hit
        return hit


def _point_function(model, tree, t0, x0, x0h, Wv, E, slot, offsets, nv, Px, Pu, fixed):
    """U (inner nodes, p) -> the program's variables with those controls (fixed ones where ``fixed_controls``
    says): the states along the tree, delta_eta = 1 from the first node outside G on, gamma = |P_x x + P_u u|. A
    feasible point of the MILP whenever U is admissible (HiGHS takes it as a start)."""
    xo, uo, do, go = offsets
    n, N = model.n, tree.N

    def point(U) -> np.ndarray:
        U = np.array(U, dtype=float).reshape(-1, model.p)
        if fixed is not None:
            U = np.where(np.isnan(fixed), U, fixed)
        X = np.zeros((N + 1, n))
        X[0] = x0h
        delta = np.zeros(N + 1)
        for k in range(1, N + 1):  # parents come first
            pr = tree.parent[k]
            s = model.step_data(int(t0 + tree.depth[pr]))
            X[k] = s.A @ X[pr] + s.B @ U[slot[pr]] + s.d + (Wv[tree.w[pr]] @ E.T) * model.O
            g = model.step_data(int(t0 + tree.depth[k]))
            delta[k] = max(delta[pr], float(np.any(g.Cs @ X[k] > g.bs)))
        v = np.zeros(nv)
        v[xo:xo + N * n] = X[1:].ravel()
        v[uo:do] = U.ravel()
        v[do:do + N] = delta[1:]
        if Px.shape[0]:
            inner = np.nonzero(~tree.is_leaf)[0]
            Xp = model.denormalize(X[inner])
            Xp[inner == 0] = x0
            v[go:] = np.abs(Xp @ Px.T + U @ Pu.T).ravel()
        return v

    return point


def solve_from_zero(prog: TreeProgram, solver) -> SolveOutcome:
    """Solve the tree program ``prog`` with ``solver`` (a :class:`dcoc.mathprog.HighsSolver`) from the point of zero
    controls at every inner node, a MIP start. Where the objective is bounded below by 0 (no negative cost, every
    costed variable >= 0: (5.27a) and (5.41)) and that point costs 0 (no node leaves G), it is optimal and no solver
    is called. The optimum is the cold solve's; among equal optima the solver may return another one."""
    if not isinstance(prog, TreeProgram):
        raise TypeError(f"prog must be a TreeProgram (from build_tree_program or a template), got "
                        f"{type(prog).__name__}")
    start = prog.point(np.zeros((prog.n_inner, prog.p)))
    c = np.asarray(prog.c)
    bounded = np.all(c >= 0) and np.all(np.asarray(prog.col_lower)[c > 0] >= 0)
    if bounded and c @ start == 0.0:
        return SolveOutcome(status=Status.OPTIMAL, has_solution=True, x=start, objective=0.0, wall_time=0.0,
                            message="zero controls cost 0: optimal without a solve")
    return solver.solve(prog, start=start if prog.kind == "milp" else None)
