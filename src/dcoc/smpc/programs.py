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

from ..mathprog.linear_model import LinearDCOC
from ..mathprog.programs import Program, RowBuilder
from .tree import ScenarioTree

__all__ = ["build_tree_program", "TreeProgram"]


class TreeProgram(Program):
    """A :class:`Program` with the tree's control layout: ``root_control(sol)`` is u_eta0."""

    def root_control(self, sol) -> np.ndarray:
        s = self.N * self.n
        return sol[s:s + self.p]

    def node_controls(self, sol) -> np.ndarray:
        s = self.N * self.n
        return sol[s:s + self.n_inner * self.p].reshape(-1, self.p)


def _tree_columns(tree: ScenarioTree, n: int, p: int, kind: str, beta: float, integer_controls: bool = False):
    """The variables [x_eta (eta = 1..N), u_eta of the inner nodes, delta_eta (eta = 1..N), g >= |u| (beta > 0)]:
    the inner nodes and their slots, the offsets, costs (5.27a) / (5.41a), bounds and integrality."""
    N = tree.N
    inner = np.nonzero(~tree.is_leaf)[0]  # nodes with controls; the root is inner (N >= 1)
    slot = np.full(N + 1, -1, dtype=np.int64)
    slot[inner] = np.arange(inner.size)
    ni = inner.size
    xo, uo = 0, N * n
    do = uo + ni * p
    go = do + N
    has_g = beta > 0
    nv = go + (ni * p if has_g else 0)
    c = np.zeros(nv)
    c[do:do + N] = tree.leaf_mass[1:]
    if has_g:
        c[go:] = beta
    col_lo, col_hi = np.full(nv, -np.inf), np.full(nv, np.inf)
    integ = np.zeros(nv, dtype=bool)
    col_lo[do:do + N] = 0.0
    if kind == "milp":
        col_hi[do:do + N] = 1.0
        integ[do:do + N] = True
        integ[uo:do] = integer_controls  # a finite U stays integral in the MILP (the LP relaxes it)
    if has_g:
        col_lo[go:] = 0.0
    return inner, slot, (xo, uo, do, go), has_g, nv, c, col_lo, col_hi, integ


def _tree_dynamics_rows(rb: RowBuilder, model: LinearDCOC, tree: ScenarioTree, t0: int, x0h, Wv, E, slot, offsets):
    """x_eta - A x_pre(eta) - B u_pre(eta) = d + E w_pre(eta) (normalized; + A x0 where the parent is the root),
    one block of n rows per node eta = 1..N. Returns the row indices (N, n)."""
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
        rhs[sel[~nonroot]] += s.A @ x0h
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


def _tree_state_rows(rb: RowBuilder, model: LinearDCOC, tree: ScenarioTree, t0: int, offsets, big_m) -> None:
    """C x_eta - M delta_eta <= b for every node eta = 1..N (``big_m``: None for the LP, where M = 1, or the
    per-node M of :func:`tree_big_m` for the MILP)."""
    n = model.n
    xo, _, do, _ = offsets
    eta = np.arange(1, tree.N + 1)
    t_node = t0 + tree.depth[eta]
    for t in np.unique(t_node):
        s = model.step_data(int(t))
        sel = eta[t_node == t]
        m = s.Cs.shape[0]
        ii, jj = np.nonzero(s.Cs)
        rr = rb.r + np.arange(sel.size)[:, None] * m
        rb.add(rr + ii[None, :], xo + (sel[:, None] - 1) * n + jj[None, :],
               np.broadcast_to(s.Cs[ii, jj], (sel.size, ii.size)))
        coef = -np.ones((sel.size, m)) if big_m is None else -np.stack([big_m[int(e)] for e in sel])
        rb.add(rr + np.arange(m)[None, :], np.broadcast_to(do + sel[:, None] - 1, (sel.size, m)), coef)
        rb.bounds(-np.inf, np.tile(s.bs, sel.size))


def build_tree_program(model: LinearDCOC, tree: ScenarioTree, x0, w_values, *, t0: int = 0, kind: str = "milp",
                       E=None, big_m: float = 100.0, beta: float = 0.0) -> TreeProgram:
    if kind not in ("milp", "lp"):
        raise ValueError(f"kind must be 'milp' or 'lp', got {kind!r}")
    if tree.N < 1:
        raise ValueError("the tree needs at least one node besides the root")
    if beta < 0:
        raise ValueError(f"beta must be >= 0, got {beta}")
    n, p, N = model.n, model.p, tree.N
    Wv = np.asarray(w_values, dtype=float).reshape(-1, 1) if np.ndim(w_values) == 1 else np.asarray(w_values, float)
    E = np.eye(n) if E is None else np.asarray(E, dtype=float).reshape(n, -1)
    if E.shape[1] != Wv.shape[1]:
        raise ValueError(f"E must have shape (n, q) = ({n}, {Wv.shape[1]}), got {E.shape}")
    inner, slot, offsets, has_g, nv, c, col_lo, col_hi, integ = _tree_columns(tree, n, p, kind, beta,
                                                                              model.integer_controls)
    _, uo, do, go = offsets
    ni = inner.size
    rb = RowBuilder()
    x0h = model.normalize(np.asarray(x0, dtype=float))
    dyn = _tree_dynamics_rows(rb, model, tree, t0, x0h, Wv, E, slot, offsets)
    for k in range(ni):  # controls of the inner nodes
        s = model.step_data(int(t0 + tree.depth[inner[k]]))
        rb.controls(s.Cc, s.bc, uo + k * p, col_lo, col_hi)
    if has_g:
        rb.absolute(uo, go, ni * p)
    _tree_state_rows(rb, model, tree, t0, offsets,
                     tree_big_m(model, tree, t0, x0h, Wv, E, big_m) if kind == "milp" else None)
    eta = np.arange(1, N + 1)
    pre = tree.parent[1:]
    nr = np.nonzero(pre > 0)[0]  # delta_pre - delta_eta <= 0
    if nr.size:
        k = np.arange(nr.size)
        rb.add(rb.r + k, do + pre[nr] - 1, np.ones(nr.size))
        rb.add(rb.r + k, do + eta[nr] - 1, -np.ones(nr.size))
        rb.bounds(-np.inf, np.zeros(nr.size))
    A = rb.matrix(nv)
    prog = TreeProgram(kind, N, 1, c, A, np.concatenate(rb.lo), np.concatenate(rb.hi), col_lo, col_hi, integ, n, p,
                       has_g, dyn.astype(np.int64), np.zeros(1, dtype=np.int64), -1)
    prog.n_inner = ni
    return prog
