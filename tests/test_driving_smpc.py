"""The driving SMPC of Section 5.5.3: the lane-change MILP (5.51) and the lane-choice MILP (5.60) against brute-force
enumeration of node controls on tiny trees, (5.51) with l = 0 against the one-lane tree MILP, the MIP start, the
cruise controller (5.62), the hybrid controller's lane choice and the time-limit fallbacks of Algorithms 5.3 and
5.4."""

import itertools

import numpy as np
import pytest

from dcoc import MarkovChain
from dcoc.mathprog import HighsSolver, LinearDCOC
from dcoc.mathprog.solver import SolveOutcome
from dcoc.models import driving
from dcoc.models.driving_smpc import (gap_bound, lane_change_model, lane_choice_model, lane_following_model,
                                      smpc_chain)
from dcoc.result import Status
from dcoc.sets import Box
from dcoc.smpc import build_tree, build_tree_program
from dcoc.smpc.driving import (LANE_CHANGE_FORMS, HybridLaneSMPC, LaneChangeSMPC, cruise_acceleration,
                               cruise_tree_accelerations)

V_MIN, V_MAX = driving.V_MIN, driving.V_MAX


def _chain(seed):
    """Three speed pairs [v_1, v_2] with a random transition matrix."""
    rng = np.random.default_rng(seed)
    P = rng.random((3, 3)) + 0.2
    values = driving.SPEEDS[rng.choice(5, size=(3, 2))]
    return MarkovChain(values, P / P.sum(axis=1, keepdims=True))


def _brute_exit(tree, chain, x0, node_a, node_l, beta):
    """sum_eta leaf_mass_eta delta_eta + beta sum |a| by simulating (5.46)-(5.47) with s_m = s of the lane chosen at
    the parent; node_a / node_l map the inner nodes to their controls (a in m/s^2 / 2.5 units as given)."""
    s1, s2, sm, vm = (np.zeros(tree.N + 1) for _ in range(4))
    s1[0], s2[0], sm[0], vm[0] = x0
    out = np.zeros(tree.N + 1, dtype=bool)
    total = 0.0
    for k in range(1, tree.N + 1):
        p = tree.parent[k]
        v1, v2 = chain.values[tree.w[p]]
        s1[k], s2[k] = s1[p] + v1 - vm[p], s2[p] + v2 - vm[p]
        sm[k] = s2[k] if node_l[p] else s1[k]
        vm[k] = vm[p] + node_a[p]
        bad = sm[k] < 0.5 * vm[k] or not V_MIN <= vm[k] <= V_MAX
        out[k] = out[p] or bad
        total += tree.leaf_mass[k] * out[k]
    return total + beta * sum(abs(a) for a in node_a.values())


def _lane_change_program(form, tree, chain, sc, so, vm, fixed_lane=None, **model_kw):
    """MILP (5.51) in ``form`` ("printed" or "lane-state") from the root (s_c, s_o, v_m), beta_a = 0.01; with
    ``fixed_lane`` the l of every inner node fixed to it."""
    factory, root, _ = LANE_CHANGE_FORMS[form]
    m = factory(big=gap_bound((sc, so), vm, int(tree.depth.max())), **model_kw)
    fixed = None
    if fixed_lane is not None:
        fixed = np.full((int((~tree.is_leaf).sum()), m.model.p), np.nan)
        fixed[:, 1] = fixed_lane
    return build_tree_program(m.model, tree, root(sc, so, vm), chain.values, kind="milp", E=m.E,
                              beta=m.weights(0.01), links=m.links, fixed_controls=fixed)


@pytest.mark.parametrize("form", sorted(LANE_CHANGE_FORMS))
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_lane_change_milp_equals_brute_force(seed, form):
    rng = np.random.default_rng(seed)
    chain = _chain(seed)
    tree = build_tree(chain, int(rng.integers(3)), 4)
    inner = np.nonzero(~tree.is_leaf)[0]
    vm = rng.uniform(V_MIN + 1, V_MAX - 1)
    x0 = np.array([rng.uniform(0.55, 1.5) * vm, rng.uniform(-6, 60), 0.0, vm])
    x0[2] = x0[0]
    prog = _lane_change_program(form, tree, chain, x0[0], x0[1], vm, margin=0.0, finite_accelerations=True)
    out = HighsSolver().solve(prog)
    beta = 0.01
    best = min(_brute_exit(tree, chain, x0, dict(zip(inner, 2.5 * np.array(a))), dict(zip(inner, l)), 0.0)
               + beta * np.abs(a).sum()
               for a in itertools.product((-1, 0, 1), repeat=inner.size)
               for l in itertools.product((0, 1), repeat=inner.size))
    assert out.objective == pytest.approx(best, abs=1e-7)
    # the solution's own controls give that value by simulation
    U = prog.node_controls(out.x)
    val = _brute_exit(tree, chain, x0, dict(zip(inner, 2.5 * U[:, 0])), dict(zip(inner, np.round(U[:, 1]))), 0.0)
    assert val + beta * np.abs(U[:, 0]).sum() == pytest.approx(best, abs=1e-6)


@pytest.mark.parametrize("seed", range(6))
def test_lane_change_milp_forms_have_the_same_optimum(seed):
    """(5.51) as printed (z_1, z_2, s_m) and with the lane as a state, on the calibrated chain (5.44), N = 30, from
    roots where some node leaves G under zero controls (so that the program is not trivial)."""
    rng = np.random.default_rng(seed)
    chain = smpc_chain()
    while True:
        w = int(rng.integers(len(chain)))
        tree = build_tree(chain, w, 30)
        vm = rng.uniform(V_MIN + 0.5, V_MAX - 0.5)
        sc, so = rng.uniform(0.52, 0.9) * vm, rng.uniform(-10, 80)
        progs = [_lane_change_program(f, tree, chain, sc, so, vm) for f in ("printed", "lane-state")]
        if all(p.c @ p.point(np.zeros((p.n_inner, p.p))) > 0 for p in progs):
            break
    a, b = (HighsSolver().solve(p) for p in progs)
    assert a.status == b.status == "optimal"
    assert a.objective == pytest.approx(b.objective, abs=1e-7)


@pytest.mark.parametrize("form", sorted(LANE_CHANGE_FORMS))
@pytest.mark.parametrize("seed", [4, 5, 6])
def test_lane_change_milp_with_l_fixed_to_0_is_the_one_lane_milp(seed, form):
    rng = np.random.default_rng(seed)
    chain = _chain(seed)
    tree = build_tree(chain, 0, 12)
    vm = rng.uniform(V_MIN, V_MAX)
    sc, so = rng.uniform(0.6, 1.2) * vm, rng.uniform(0, 50)
    prog = _lane_change_program(form, tree, chain, sc, so, vm, fixed_lane=0.0)
    one = lane_following_model(1)
    ref = build_tree_program(one.model, tree, [sc, vm], chain.values, kind="milp", E=one.E, beta=one.weights(0.01))
    a, b = HighsSolver().solve(prog), HighsSolver().solve(ref)
    assert a.objective == pytest.approx(b.objective, abs=1e-7)
    if form == "printed":
        np.testing.assert_allclose(prog.node_controls(a.x)[:, 2:], 0.0, atol=1e-7)  # z = 0 without a lane change


@pytest.mark.parametrize("seed", [7, 8, 9])
def test_lane_choice_milp_equals_brute_force(seed):
    """(5.60) with fixed per-lane accelerations: min over l of the exit mass plus beta_l times the lane changes."""
    rng = np.random.default_rng(seed)
    P = rng.random((3, 3)) + 0.2
    chain = MarkovChain(np.array([[17.2, 27.2], [19.7, 24.7], [17.2, 24.7]]), P / P.sum(axis=1, keepdims=True))
    tree = build_tree(chain, 1, 6)
    inner = np.nonzero(~tree.is_leaf)[0]
    vm = rng.uniform(V_MIN + 2, V_MAX - 2)
    sc, so = rng.uniform(0.6, 0.9) * vm, rng.uniform(0.6, 0.9) * vm  # a slow car close ahead, a fast one beside
    a1, a2 = rng.uniform(-2.5, 2.5, inner.size), rng.uniform(-2.5, 2.5, inner.size)
    m = lane_choice_model(big=gap_bound((sc, so), vm, int(tree.depth.max())), margin=0.0)
    fixed = np.full((inner.size, 7), np.nan)
    fixed[:, 0], fixed[:, 1] = a1, a2
    beta_l = 0.05
    prog = build_tree_program(m.model, tree, [sc, so, sc, vm, 0.0], chain.values, kind="milp", E=m.E, links=m.links,
                              penalty=m.penalty(beta_l), fixed_controls=fixed)
    out = HighsSolver().solve(prog)
    slot = {int(e): k for k, e in enumerate(inner)}
    best = np.inf
    for ls in itertools.product((0, 1), repeat=inner.size):
        node_l = dict(zip(inner, ls))
        node_a = {e: (a2 if node_l[e] else a1)[slot[e]] for e in inner}
        s1, s2, sm, v = (np.zeros(tree.N + 1) for _ in range(4))
        s1[0], s2[0], sm[0], v[0] = sc, so, sc, vm
        out_ = np.zeros(tree.N + 1, dtype=bool)
        total = 0.0
        for k in range(1, tree.N + 1):  # (5.61): only the time gap
            p = tree.parent[k]
            s1[k], s2[k] = s1[p] + chain.values[tree.w[p], 0] - v[p], s2[p] + chain.values[tree.w[p], 1] - v[p]
            sm[k] = s2[k] if node_l[p] else s1[k]
            v[k] = v[p] + node_a[p]
            out_[k] = out_[p] or sm[k] < 0.5 * v[k]
            total += tree.leaf_mass[k] * out_[k]
        changes = sum(abs(node_l[e] - (node_l[tree.parent[e]] if e else 0)) for e in inner)
        if total + beta_l * changes < best:
            best, best_l = total + beta_l * changes, ls
    assert out.objective == pytest.approx(best, abs=1e-7)
    assert sum(best_l) >= 2  # the ego stays in the other lane after changing: |l - l_pre| differs from |l| there


@pytest.mark.parametrize("form", sorted(LANE_CHANGE_FORMS))
def test_mip_start_is_feasible_and_costs_what_it_says(form):
    chain = smpc_chain()
    tree = build_tree(chain, driving.driving_w0(), 20)
    prog = _lane_change_program(form, tree, chain, 15.0, 40.0, 24.0)
    ni, p = prog.n_inner, prog.p
    rng = np.random.default_rng(0)
    braking = np.zeros((ni, p))
    braking[:, 0] = rng.uniform(-2.5, 2.5, ni)
    for U in (np.zeros((ni, p)), braking):
        v = prog.point(U)
        Ax = prog.A @ v
        assert np.all(Ax <= prog.row_upper + 1e-9) and np.all(Ax >= prog.row_lower - 1e-9)
        assert np.all(v <= prog.col_upper + 1e-12) and np.all(v >= prog.col_lower - 1e-12)
    out = HighsSolver().solve(prog, start=prog.point(np.zeros((ni, p))))
    assert out.objective <= prog.c @ prog.point(np.zeros((ni, p))) + 1e-12


def test_cruise_controller_saturates_and_propagates():
    assert cruise_acceleration(20.0, 21.0) == pytest.approx(0.25)
    assert cruise_acceleration(20.0, 40.0) == 2.5 and cruise_acceleration(30.0, 10.0) == -2.5
    np.testing.assert_allclose(cruise_acceleration([19.0, 23.0], 21.0, K_p=0.5), [1.0, -1.0])
    chain = MarkovChain([[17.0, 20.0]], [[1.0]])  # one scenario: a chain of nodes
    tree = build_tree(chain, 0, 4)
    a = cruise_tree_accelerations(tree, 10.0, 21.0)
    v, expect = 10.0, []
    for _ in range(4):
        expect.append(min(2.5, 0.25 * (21.0 - v)))
        v += expect[-1]
    np.testing.assert_allclose(a, expect)
    assert a[0] == 2.5 and a[-1] < 2.5  # saturated far from v_cruise, proportional near it


def _w(vc_kmh, vo_kmh):
    return int(driving.speed_pair_index(vc_kmh / 3.6, vo_kmh / 3.6))


@pytest.mark.parametrize("controller", [LaneChangeSMPC(N=20), HybridLaneSMPC(N=20)], ids=["5.3", "5.4"])
def test_lane_choice_on_hand_built_states(controller):
    # closing fast on a slow car: T_g,c falls below 0.5 s next step whatever the braking; the other lane is free
    u = controller(np.array([[13.0, 80.0, 22.2]]), np.array([0]), np.array([_w(62, 98)]))[0]
    assert u[1] == 1.0
    # the current lane is free, a slow car is just ahead in the other lane: stay
    u = controller(np.array([[85.0, 5.0, 22.2]]), np.array([0]), np.array([_w(98, 62)]))[0]
    assert u[1] == 0.0
    assert -2.5 - 1e-9 <= u[0] <= 2.5 + 1e-9


class _TimeLimit:
    def solve(self, prog, start=None):
        return SolveOutcome(status=Status.TIME_LIMIT, has_solution=False, message="stub: time limit")


def test_time_limit_fallbacks():
    x, w = np.array([[13.0, 80.0, 22.2]]), np.array([_w(62, 98)])
    hy = HybridLaneSMPC(N=20)
    hy.milp = _TimeLimit()
    u = hy(x, np.array([0]), w)[0]
    a1 = hy.lane_accelerations(hy.trees(int(w[0])), 13.0, 22.2, 1)
    assert u[1] == 0.0 and u[0] == pytest.approx(a1[0])  # Steps 19-21: lane 1's acceleration, no lane change
    assert hy.records[-1].program == "lane-1" and hy.timing()["fallbacks"] == 1
    lc = LaneChangeSMPC(N=20)
    lc.milp = _TimeLimit()
    u = lc(x, np.array([0]), w)[0]
    one = lane_following_model(1)
    prog = build_tree_program(one.model, lc.trees(int(w[0])), [13.0, 22.2], lc.chain.values, kind="lp", E=one.E,
                              beta=one.weights(0.01))
    ref = HighsSolver().solve(prog)
    assert u[1] == 0.0 and u[0] == pytest.approx(prog.root_control(ref.x)[0], abs=1e-7)  # LP (5.52)
    assert lc.timing()["lp_fallbacks"] == 1


def test_controllers_run_in_the_monte_carlo_of_the_hybrid_model():
    from dcoc.montecarlo import monte_carlo

    pr = driving.driving_problem(lane_limit=False)
    for ctl in (LaneChangeSMPC(N=10), HybridLaneSMPC(N=10)):
        mc = monte_carlo(pr, ctl, driving.driving_x0(lane_limit=False), driving.driving_w0(), runs=2, seed=3,
                         max_steps=15, record=2)
        for tr in mc.trajectories:
            u = tr.controls[:-1]
            assert np.all(np.abs(u[:, 0]) <= 2.5 + 1e-9) and set(np.unique(u[:, 1])) <= {0.0, 1.0}
        assert ctl.timing()["steps"] == sum(tr.exit_time for tr in mc.trajectories)


def test_bad_arguments():
    with pytest.raises(ValueError, match="lane"):
        lane_following_model(3)
    with pytest.raises(ValueError, match="t_max"):
        LaneChangeSMPC(t_max=0)
    with pytest.raises(ValueError, match="form must be one of"):
        LaneChangeSMPC(form="z")
    with pytest.raises(ValueError, match="beta_l"):
        HybridLaneSMPC(beta_l=-1)
    with pytest.raises(TypeError, match="disturbance index"):
        LaneChangeSMPC(N=5)(np.array([[50.0, 50.0, 22.0]]))
    with pytest.raises(ValueError, match="integer_controls"):
        LinearDCOC([[1.0]], [[1.0, 0.0]], Box([-1.0], [1.0]), Box([-1.0, 0.0], [1.0, 1.0]),
                   integer_controls=np.array([True]))
    chain = _chain(0)
    tree = build_tree(chain, 0, 3)
    m = lane_change_model()
    with pytest.raises(ValueError, match="fixed_controls"):
        build_tree_program(m.model, tree, [20.0, 20.0, 20.0, 22.0], chain.values, E=m.E, fixed_controls=np.zeros(3))
    with pytest.raises(ValueError, match="links"):
        build_tree_program(m.model, tree, [20.0, 20.0, 20.0, 22.0], chain.values, E=m.E,
                           links=(np.zeros((1, 3)), np.zeros((1, 4)), np.zeros(1)))
    with pytest.raises(ValueError, match="beta"):
        build_tree_program(m.model, tree, [20.0, 20.0, 20.0, 22.0], chain.values, E=m.E, beta=[0.1, 0.2])
