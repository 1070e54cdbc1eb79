"""Scenario trees and the tree MILP/LP (Chapter 5) against brute force and the algorithm's definitions."""

import itertools
import time

import numpy as np
import pytest

from dcoc import Box, MarkovChain
from dcoc.mathprog import HighsSolver, LinearDCOC
from dcoc.smpc import SMPCController, build_tree, build_tree_program, solve_from_zero

P3 = np.array([[0.0, 0.8, 0.2], [0.3, 0.5, 0.2], [0.35, 0.4, 0.25]])


def test_tree_invariants():
    chain = MarkovChain([-1.0, 0.0, 1.0], P3)
    tree = build_tree(chain, 0, 60)
    assert tree.N == 60 and tree.parent[0] == -1
    k = np.arange(1, 61)
    assert np.all(tree.parent[1:] < k)  # parents come first
    np.testing.assert_array_equal(tree.depth[1:], tree.depth[tree.parent[1:]] + 1)
    np.testing.assert_allclose(tree.rho[1:], tree.rho[tree.parent[1:]] * P3[tree.w[tree.parent[1:]], tree.w[1:]])
    # most likely first: the added probabilities never increase, and no left-out candidate beats the last one
    assert np.all(np.diff(tree.rho[1:]) <= 1e-15)
    cands = [tree.rho[i] * P3[tree.w[i], j] for i in range(61) for j in range(3)
             if not np.any((tree.parent == i) & (tree.w == j))]
    assert max(cands) <= tree.rho[-1] + 1e-15
    # leaves: no children; leaf_mass = sum of the leaves below; at the root it is the total leaf probability
    has_child = np.isin(np.arange(61), tree.parent[1:])
    np.testing.assert_array_equal(tree.is_leaf, ~has_child)
    for xi in (0, 1, 5, 17):
        below = [eta for eta in tree.leaves if xi in tree.path(eta)]
        assert tree.leaf_mass[xi] == pytest.approx(tree.rho[below].sum())
    assert tree.normalized().leaf_mass[0] == pytest.approx(1.0)
    t = time.perf_counter()
    build_tree(chain, 1, 1000)
    assert time.perf_counter() - t < 0.5


def _tiny():
    """A 1-D walk x' = x + u + w on G = [-1.5, 1.5], u in {-1, 0, 1} (integer), w in {-1, 0, 1}."""
    chain = MarkovChain([-1.0, 0.0, 1.0], [[0.5, 0.3, 0.2], [0.2, 0.6, 0.2], [0.1, 0.3, 0.6]])
    model = LinearDCOC([[1.0]], [[1.0]], Box([-1.5], [1.5]), Box([-1.0], [1.0]), integer_controls=True)
    return chain, model


def _tree_value(tree, model, chain, x0, controls):
    """sum over nodes of delta_eta leaf_mass_eta for node controls (dict inner node -> u), by simulation."""
    n = tree.N + 1
    x = np.zeros(n)
    out = np.zeros(n, dtype=bool)
    x[0] = x0
    total = 0.0
    for k in range(1, n):
        pre = tree.parent[k]
        x[k] = x[pre] + controls[pre] + chain.values[tree.w[pre], 0]
        out[k] = out[pre] or not model.in_G([x[k]])
        total += tree.leaf_mass[k] * out[k]
    return total


@pytest.mark.parametrize("N,w0,x0", [(4, 0, 0.5), (6, 1, -1.0), (7, 2, 1.2)])
def test_tree_milp_equals_brute_force(N, w0, x0):
    chain, model = _tiny()
    tree = build_tree(chain, w0, N)
    inner = np.nonzero(~tree.is_leaf)[0]
    best = min(_tree_value(tree, model, chain, x0, dict(zip(inner, us)))
               for us in itertools.product([-1.0, 0.0, 1.0], repeat=inner.size))
    out = HighsSolver().solve(build_tree_program(model, tree, [x0], chain.values, kind="milp"))
    assert out.success and out.objective == pytest.approx(best, abs=1e-9)
    lp = HighsSolver().solve(build_tree_program(model, tree, [x0], chain.values, kind="lp"))
    assert lp.success and lp.objective <= out.objective + 1e-9  # the relaxation never costs more


@pytest.mark.parametrize("N,w0,x0", [(4, 0, 0.5), (6, 1, -1.0), (7, 2, 1.2), (3, 1, 0.0)])
def test_solve_from_zero_reaches_the_brute_force_optimum(N, w0, x0):
    """The SMPC controllers solve from the zero controls (a MIP start, or no solve where that point costs 0): the
    optimum is the enumerated one, and the plan returned costs what the solve says."""
    import copy

    chain, model = _tiny()
    tree = build_tree(chain, w0, N)
    inner = np.nonzero(~tree.is_leaf)[0]
    best = min(_tree_value(tree, model, chain, x0, dict(zip(inner, us)))
               for us in itertools.product([-1.0, 0.0, 1.0], repeat=inner.size))
    prog = build_tree_program(model, tree, [x0], chain.values, kind="milp")
    out = solve_from_zero(prog, HighsSolver())
    assert out.success and out.objective == pytest.approx(best, abs=1e-9)
    assert prog.c @ out.x == pytest.approx(out.objective, abs=1e-9)
    zero_cost = prog.c @ prog.point(np.zeros((prog.n_inner, prog.p))) == 0.0
    assert (out.wall_time == 0.0) == zero_cost and (best == 0.0 or not zero_cost)   # no solve only at a 0 cost
    # a negative cost: 0 is no longer a lower bound, so the solver must be asked
    neg = copy.copy(prog)
    neg.c = prog.c.copy()
    neg.c[np.flatnonzero(prog.integrality)[-1]] = -1.0
    assert solve_from_zero(neg, HighsSolver()).wall_time > 0.0
    with pytest.raises(TypeError, match="prog must be a TreeProgram"):
        solve_from_zero(object(), HighsSolver())


def test_time_limit_falls_back_to_the_lp():
    from dcoc.models import smpc_example as S

    ctl = SMPCController(S.linear_model(), S.chain(), 500, t_max=1e-4, E=S.E)
    u = ctl.control(S.X0, S.W0, 0)
    assert ctl.records[-1].program == "lp" and ctl.records[-1].milp_status == "time_limit"
    assert -1 - 1e-9 <= u[0] <= 1 + 1e-9


def test_bad_inputs():
    chain = MarkovChain([-1.0, 1.0], [[0.5, 0.5], [0.5, 0.5]])
    with pytest.raises(ValueError, match=r"w0 \(a disturbance index\) must be an integer in 0 .. 1"):
        build_tree(chain, 2, 5)
    with pytest.raises(ValueError, match="N must be an integer"):
        build_tree(chain, 0, -1)
    with pytest.raises(TypeError, match="MarkovChain"):
        build_tree(np.eye(2), 0, 3)
    with pytest.raises(ValueError, match="t_max"):
        SMPCController(_tiny()[1], chain, 5, t_max=0)
    with pytest.raises(TypeError, match="zero_start must be True or False"):
        SMPCController(_tiny()[1], chain, 5, zero_start="yes")


@pytest.mark.parametrize("N,w0,x0", [(2, 0, 0.0), (4, 1, 0.1), (6, 0, -0.1)])
def test_tree_milp_keeps_integer_controls_where_integrality_binds(N, w0, x0):
    """Disturbances of +-0.7 in G = [-0.25, 0.25]: a continuous u = -0.7 would cancel them, no integer u can. The
    MILP must reach the integer optimum found by enumeration (issue: it used to return objective 0 with u = -0.7)."""
    chain = MarkovChain([0.7, -0.7], [[0.6, 0.4], [0.3, 0.7]])
    model = LinearDCOC([[1.0]], [[1.0]], Box([-0.25], [0.25]), Box([-1.0], [1.0]), integer_controls=True)
    tree = build_tree(chain, w0, N)
    inner = np.nonzero(~tree.is_leaf)[0]
    best = min(_tree_value(tree, model, chain, x0, dict(zip(inner, us)))
               for us in itertools.product([-1.0, 0.0, 1.0], repeat=inner.size))
    prog = build_tree_program(model, tree, [x0], chain.values, kind="milp")
    out = HighsSolver().solve(prog)
    assert best > 0  # integrality binds: the relaxation reaches 0
    assert out.success and out.objective == pytest.approx(best, abs=1e-9)
    u0 = prog.root_control(out.x)
    assert np.allclose(u0, np.round(u0))
    lp = HighsSolver().solve(build_tree_program(model, tree, [x0], chain.values, kind="lp"))
    assert lp.objective == pytest.approx(0.0, abs=1e-9)


def test_tree_big_m_follows_unstable_dynamics():
    """x' = 1.5 x + u + 2 + w on G = U = [-1, 1]: after an exit the node states grow like 1.5^depth. The per-node M
    keeps the MILP feasible and equal to one with an M far above every reachable state (M = 100 made it infeasible)."""
    chain = MarkovChain([-0.05, 0.05], [[0.97, 0.03], [0.03, 0.97]])
    model = LinearDCOC([[1.5]], [[1.0]], Box([-1.0], [1.0]), Box([-1.0], [1.0]), [2.0])
    tree = build_tree(chain, 0, 24)
    assert tree.depth.max() >= 15
    derived = HighsSolver().solve(build_tree_program(model, tree, [0.0], chain.values, kind="milp"))
    huge = HighsSolver().solve(build_tree_program(model, tree, [0.0], chain.values, kind="milp", big_m=1e7))
    assert derived.status == "optimal" and huge.status == "optimal"
    assert derived.objective == pytest.approx(huge.objective, abs=1e-7)


def _program_arrays(prog):
    return [prog.A.toarray(), prog.row_lower, prog.row_upper, prog.col_lower, prog.col_upper, prog.c,
            prog.integrality, prog.point(np.zeros((prog.n_inner, prog.p)))]


def test_a_template_gives_every_root_the_program_built_from_scratch():
    """One TreeProgramTemplate completed for several roots (MILP with its big-M, LP, penalty and fixed controls)
    equals a fresh build for each, array for array: nothing of one root stays in the next."""
    import pickle

    from dcoc.models.driving_smpc import lane_choice_model, smpc_chain
    from dcoc.smpc import TemplateCache, TreeProgramTemplate

    chain = smpc_chain()
    tree = build_tree(chain, 7, 25)
    m = lane_choice_model(big=400.0)
    ni = int((~tree.is_leaf).sum())
    rng = np.random.default_rng(0)
    settings = dict(E=m.E, links=m.links, penalty=m.penalty(1.0), big_m=0.5)  # a low floor: M from the boxes
    pairs = []
    for kind in ("milp", "lp"):
        tpl = TreeProgramTemplate(m.model, tree, chain.values, kind=kind, **settings)
        for _ in range(4):
            sc, so, vm = rng.uniform(8, 80), rng.uniform(-10, 80), rng.uniform(20, 27)
            fixed = np.full((ni, 7), np.nan)
            fixed[:, 0], fixed[:, 1] = rng.uniform(-2.5, 2.5, ni), rng.uniform(-2.5, 2.5, ni)
            x0 = [sc, so, sc, vm, 0.0]
            pairs.append((tpl.program(x0, fixed), build_tree_program(m.model, tree, x0, chain.values, kind=kind,
                                                                     fixed_controls=fixed, **settings)))
    for got, ref in pairs:  # compared after all were made: a later root must not change an earlier program
        for a, b in zip(_program_arrays(got), _program_arrays(ref)):
            np.testing.assert_array_equal(a, b)
    cache = TemplateCache()
    a = cache(m.model, tree, chain.values, kind="milp", **settings)
    assert cache(m.model, tree, chain.values, kind="milp", **settings) is a and len(cache) == 1
    assert cache(m.model, tree, chain.values, kind="lp", **settings) is not a and len(cache) == 2
    assert cache(m.model, tree, chain.values, kind="milp", **{**settings, "big_m": 100.0}) is not a
    assert len(pickle.loads(pickle.dumps(cache))) == 0  # a copy sent elsewhere starts empty
    tv = LinearDCOC(lambda t: np.array([[1.0 + 0.01 * t]]), [[1.0]], Box([-5.0], [5.0]), Box([-1.0], [1.0]))
    walk = MarkovChain(np.array([-0.5, 0.5]), np.array([[0.5, 0.5], [0.5, 0.5]]))
    n_before = len(cache)
    cache(tv, build_tree(walk, 0, 4), walk.values, t0=3, kind="milp")
    assert len(cache) == n_before  # a time-varying model's template depends on t0: not kept
