"""State-dependent chains, hybrid modes, stochastic policies and Monte Carlo, each against an independent
computation: the exact linear system of a grid-aligned chain, closed forms, brute-force nearest neighbours."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcoc import (Box, FiniteControls, Grid, MarkovChain, ModeModel, StateDependentChain, StochasticGreedyPolicy,
                  StochasticProblem, load_solution, monte_carlo, nearest_neighbor, stochastic_value_iteration)

N = 8
STEPS = np.array([-1.0, 1.0])


def _walk(modes=False, state_dependent=False):
    """x' = x + w (+ an extra jump of -2 in mode 1), G = {0..N}; P_W depends on x < 4 when state_dependent;
    mode 1 has probability 0.3 where x >= 5 and its own transition matrix."""
    P_lo = np.array([[0.6, 0.4], [0.3, 0.7]])
    P_hi = np.array([[0.2, 0.8], [0.5, 0.5]])
    chain = (StateDependentChain(STEPS, [P_lo, P_hi], lambda x: (x[..., 0] >= 4).astype(int)) if state_dependent
             else MarkovChain(STEPS, P_lo))
    mm = None
    if modes:
        mm = ModeModel(2, lambda x, u, w: np.stack([np.where(x[:, 0] >= 5, 0.7, 1.0),
                                                    np.where(x[:, 0] >= 5, 0.3, 0.0)], axis=1),
                       None if state_dependent else np.stack([P_lo, [[0.9, 0.1], [0.9, 0.1]]]))

    def f(x, u, w, theta=None):
        y = x + w
        return y if theta is None else y - 2.0 * (theta == 1)[..., None]

    dyn = f if modes else (lambda x, u, w: f(x, u, w))
    return StochasticProblem(dyn, Box([0.0], [float(N)]), FiniteControls([[0.0]]), chain, modes=mm)


def _exact(modes, state_dependent):
    """Expected exit times from the linear system (I - T) V = 1, T built here by enumeration."""
    P_lo = np.array([[0.6, 0.4], [0.3, 0.7]])
    P_hi = np.array([[0.2, 0.8], [0.5, 0.5]])
    P_cut = np.array([[0.9, 0.1], [0.9, 0.1]])
    S = N + 1
    T = np.zeros((2 * S, 2 * S))
    for x in range(S):
        for w in range(2):
            Pw = P_hi if (state_dependent and x >= 4) else P_lo
            branches = [(1.0, 0, Pw)]
            if modes and x >= 5:
                branches = [(0.7, 0, Pw), (0.3, 1, Pw if state_dependent else P_cut)]
            for pb, th, Pm in branches:
                y = x + int(STEPS[w]) - 2 * th
                if 0 <= y <= N:
                    for w2 in range(2):
                        T[x * 2 + w, y * 2 + w2] += pb * Pm[w, w2]
    return np.linalg.solve(np.eye(2 * S) - T, np.ones(2 * S))


@pytest.mark.parametrize("modes,state_dependent", [(False, True), (True, False), (True, True)])
@pytest.mark.parametrize("sweep", ["jacobi", "inplace"])
def test_expectation_matches_the_exact_linear_system(modes, state_dependent, sweep):
    res = stochastic_value_iteration(_walk(modes, state_dependent), Grid([np.arange(N + 1.0)]), initial=0.0,
                                     eps=1e-11, sweep=sweep, max_iter=200_000)
    assert res.success
    np.testing.assert_allclose(res.values, _exact(modes, state_dependent), rtol=1e-8)


def _expectation_matrix():
    """T of the hybrid walk (one control): V = 1 + T V, enumerated as in _exact."""
    S = N + 1
    A = np.zeros((2 * S, 2 * S))
    V = _exact(True, False)
    P_lo, P_cut = np.array([[0.6, 0.4], [0.3, 0.7]]), np.array([[0.9, 0.1], [0.9, 0.1]])
    for x in range(S):
        for w in range(2):
            br = [(0.7, 0, P_lo), (0.3, 1, P_cut)] if x >= 5 else [(1.0, 0, P_lo)]
            for pb, th, Pm in br:
                y = x + int(STEPS[w]) - 2 * th
                if 0 <= y <= N:
                    A[x * 2 + w, y * 2:y * 2 + 2] += pb * Pm[w]
    np.testing.assert_allclose(V, 1 + A @ V, rtol=1e-10)
    return A


@pytest.mark.parametrize("gain", [0.5, 0.9, 1.0, 1.1, 1.2, 1.5, 1.9])
@pytest.mark.parametrize("sweep", ["jacobi", "inplace"])
def test_convergence_in_gain_follows_the_spectral_radius(gain, sweep):
    """(4.35) with one control is linear: V_{n+1} = (1 - k) V_n + k (1 + T V_n) (Jacobi) or its Gauss-Seidel
    splitting (I - k L) V_{n+1} = ((1 - k) I + k U) V_n + k 1 (in place, T = L + U). It converges iff the
    spectral radius of the iteration matrix is < 1. Theorem 4.7 states convergence for every k in (0, 2); that
    fails for Jacobi sweeps here: T has the eigenvalue -0.949 (a walk of +-1 steps is nearly periodic), so
    Jacobi needs k < 2 / (1 + 0.949) = 1.026."""
    T = _expectation_matrix()
    I = np.eye(len(T))
    if sweep == "jacobi":
        M = (1 - gain) * I + gain * T
    else:
        L = np.tril(T, -1)
        M = np.linalg.solve(I - gain * L, (1 - gain) * I + gain * (T - L))
    rho = max(abs(np.linalg.eigvals(M)))
    res = stochastic_value_iteration(_walk(True, False), Grid([np.arange(N + 1.0)]), gain=gain, initial=0.0,
                                     eps=1e-9, sweep=sweep, max_iter=50_000)
    assert res.success == (rho < 1), rho
    if res.success:
        np.testing.assert_allclose(res.values, _exact(True, False), rtol=1e-6)


def test_policy_values_reproduce_dp_and_round_trip(tmp_path):
    from dcoc.models.pendulum import pendulum_grid, pendulum_problem

    p, g = pendulum_problem(), pendulum_grid()
    res = stochastic_value_iteration(p, g, eps=1e-6, max_iter=100_000)
    pol = res.policy()
    nW = len(p.disturbance)
    X, W = np.repeat(g.points(), nW, axis=0), np.tile(np.arange(nW), g.size)
    # on the grid, max_u of (4.21)'s maximand + g = V (up to float32 fractions and eps)
    np.testing.assert_allclose(pol.q_values(X, W).max(axis=1), res.values, atol=1e-3)
    path = tmp_path / "pend.npz"
    res.save(path)
    back = load_solution(path, p)
    assert isinstance(back, StochasticGreedyPolicy)
    np.testing.assert_array_equal(back.control_index(X, W), pol.control_index(X, W))
    with pytest.raises(ValueError, match="stochastic value function"):
        load_solution(path, _walk().with_disturbance(0))
    with pytest.raises(ValueError, match="different problem"):
        load_solution(path, _walk())


def test_monte_carlo_matches_the_gamblers_ruin_and_is_reproducible():
    chain = MarkovChain(STEPS, [[0.5, 0.5], [0.5, 0.5]])
    prob = StochasticProblem(lambda x, u, w: x + w, Box([0.0], [float(N)]), FiniteControls([[0.0]]), chain)
    ctrl = (lambda x, t, w: np.zeros((len(x), 1)))
    mc = monte_carlo(prob, ctrl, [3.0], 0, runs=4000, seed=11)
    # the first step uses w_0 = -1 (to x = 2), then i.i.d. +-1 steps: 1 + (2 + 1)(N + 1 - 2)
    exact = 1 + 3 * (N - 1)
    lo, hi = mc.ci95
    assert mc.n_censored == 0 and lo <= exact <= hi
    again = monte_carlo(prob, ctrl, [3.0], 0, runs=50, seed=11)
    np.testing.assert_array_equal(again.exit_times, mc.exit_times[:50])  # run i depends on (seed, i) only
    capped = monte_carlo(prob, ctrl, [3.0], 0, runs=200, seed=11, max_steps=10)
    assert capped.n_censored == np.sum(mc.exit_times[:200] > 10)
    assert capped.summary()["mean_is_lower_bound"] and capped.mean <= mc.exit_times[:200].mean()
    assert np.all(capped.exit_times[capped.censored] == 10)


def test_monte_carlo_hybrid_mode_frequencies():
    prob = _walk(True, False)
    mc = monte_carlo(prob, lambda x, t, w: np.zeros((len(x), 1)), [6.0], 1, runs=1, seed=0, record=1)
    tr = mc.trajectories[0]
    assert tr.states.shape[0] == tr.exit_time + 1 and tr.modes.size == tr.exit_time
    # every recorded step follows the model: y = x + w - 2 theta, theta = 1 only where x >= 5
    x, y = tr.states[:-1, 0], tr.states[1:, 0]
    np.testing.assert_allclose(y, x + STEPS[tr.disturbances[:-1]] - 2 * tr.modes)
    assert np.all(tr.modes[x < 5] == 0)


def test_bad_inputs_name_the_argument():
    with pytest.raises(ValueError, match=r"row 1 of matrices\[1\] sums to"):
        StateDependentChain([0, 1], [np.eye(2), [[0.5, 0.5], [0.5, 0.4]]], lambda x: x[..., 0] * 0)
    with pytest.raises(ValueError, match="region"):
        StochasticProblem(lambda x, u, w: x, Box([0.0], [1.0]), FiniteControls([[0.0]]),
                          StateDependentChain([0, 1], [np.eye(2)], lambda x: x[..., 0] * 0 + 3))
    with pytest.raises(ValueError, match="transitions must have shape"):
        StochasticProblem(lambda x, u, w, t: x, Box([0.0], [1.0]), FiniteControls([[0.0]]),
                          MarkovChain([0, 1], np.eye(2)),
                          modes=ModeModel(2, lambda x, u, w: np.full((len(x), 2), 0.5), np.ones((2, 3, 3)) / 3))
    with pytest.raises(ValueError, match="mode probabilities"):
        StochasticProblem(lambda x, u, w, t: x, Box([0.0], [1.0]), FiniteControls([[0.0]]),
                          MarkovChain([0, 1], np.eye(2)), modes=ModeModel(2, lambda x, u, w: np.ones((len(x), 2))))
    prob = _walk()
    with pytest.raises(ValueError, match="x0 must lie in G"):
        monte_carlo(prob, lambda x, t, w: np.zeros((len(x), 1)), [20.0], 0)
    with pytest.raises(ValueError, match="w0 must be disturbance indices"):
        monte_carlo(prob, lambda x, t, w: np.zeros((len(x), 1)), [2.0], 5)
    with pytest.raises(ValueError, match="runs must be"):
        monte_carlo(prob, lambda x, t, w: np.zeros((len(x), 1)), [2.0], 0, runs=0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-3, 3, allow_nan=False), min_size=2, max_size=2),
       st.lists(st.floats(-3, 3, allow_nan=False), min_size=2, max_size=2))
def test_nearest_neighbor_on_a_grid_is_the_brute_force_nearest(p, q):
    g = Grid([np.array([-2.0, -0.5, 0.0, 1.5]), np.array([-1.0, 2.0, 2.5])])
    pts = np.array([p, q])
    mine = nearest_neighbor(pts, g)
    brute = nearest_neighbor(pts, g.points())
    d_mine = np.linalg.norm(mine - pts, axis=1)
    d_brute = np.linalg.norm(brute - pts, axis=1)
    np.testing.assert_allclose(d_mine, d_brute, atol=1e-12)


def test_glider_printed_reading_violates_assumption_4_1():
    """Printed (4.68): the policy 'climb (tau = 1) while h <= 2800, else turn' keeps every state of G in G for
    every disturbance, so the exit time can be infinite. With the reading (no climb without a thermal), the
    disturbance w = (0, -6.67) lowers h under every control, and it repeats with positive probability."""
    from dcoc.models.glider import DH_TURN, glider_grid, glider_problem

    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(1000, 3000, 4000), rng.uniform(0, 5, 4000), rng.choice([-1.0, 1.0], 4000)])
    printed = glider_problem(printed=True)
    U = np.where((X[:, 0] <= 2800)[:, None], [1.0, 0.0, 40.0], [0.0, 1.0, 40.0])
    for w in range(len(printed.disturbance)):
        assert printed.in_G(printed.successors(X, U, np.full(len(X), w))).all()
    ours = glider_problem()
    for u in ours.U.points:
        Y = ours.successors(X, np.broadcast_to(u, (len(X), 3)), np.zeros(len(X), dtype=int))
        assert np.all(Y[:, 0] <= X[:, 0] - DH_TURN)
    T = ours.transition_table
    assert all(T[r * 12, 0] > 0 for r in range(3))
    res = stochastic_value_iteration(printed, glider_grid(), sweep="jacobi", max_iter=300)
    assert res.status == "max_iter" and res.values.max() > 300


def test_acc_chain_data_and_cut_in():
    from dcoc.models import acc

    P = acc.lead_speed_matrix()
    np.testing.assert_allclose(P, acc.lead_speed_chain_construction(), rtol=0, atol=1e-15)
    assert P.shape == (21, 21)
    np.testing.assert_allclose(acc.LEAD_SPEEDS[[0, 1, -1]], [26.4, 26.645, 31.3])
    prob = acc.acc_problem()
    x = np.array([[60.0, 25.9], [40.0, 28.0]])  # T_g 2.32 (nearest grid point 2.2 < 2.4) and 1.43
    pr = prob.mode_probabilities(x, np.zeros((2, 1)), np.array([3, 3]))
    np.testing.assert_allclose(pr, [[0.9, 0.1], [1.0, 0.0]])
    y = prob.successors(x, np.full((2, 1), 0.25), np.array([3, 3]), 1)
    np.testing.assert_allclose(y, [[30.0, 26.15], [20.0, 28.25]])
    assert np.all(prob.transition_table[21 + 3] == np.eye(21)[10])


@settings(max_examples=60, deadline=None)
@given(s=st.floats(10.0, 80.0), vf=st.floats(25.4, 30.0), a=st.floats(-0.25, 0.25), w=st.integers(0, 20))
def test_acc_linear_model_is_the_nonlinear_model_without_cut_in(s, vf, a, w):
    """The two forms of the ACC physics (models/acc.py): the hybrid model in mode 0 (and the no-cut-in problem) and the
    SMPC's linear model x' = A x + B a + E v_l agree at random states, controls and lead speeds, and so do their G."""
    from dcoc.models import acc

    x, u = np.array([[s, vf]]), np.array([[a]])
    vl = acc.lead_speed_chain().values[w]
    lin = acc.acc_linear_model()
    y_lin = lin.step(x[0], u[0], 0) + acc.ACC_E @ vl
    y_hyb = acc.acc_problem().successors(x, u, np.array([w]), 0)[0]
    y_plain = acc.acc_problem(cut_in=False).successors(x, u, np.array([w]), 0)[0]
    np.testing.assert_allclose(y_hyb, y_lin, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(y_plain, y_lin, rtol=1e-12, atol=1e-9)
    assert lin.in_G(x[0]) == bool(acc.acc_G().contains(x)[0]) or abs(s / vf - 0.5) < 1e-6 or abs(s / vf - 2.5) < 1e-6


def test_dp_value_is_the_monte_carlo_mean_of_its_own_greedy_policy():
    """On a grid that holds every successor (x' = x + w + u + a mode jump, all on the integers), the hybrid VI's
    value V(x0, w0) is the expected exit time of its greedy policy; the Monte Carlo of that policy on the same
    hybrid plant must find it within its 95 % interval (a control choice, state-dependent modes, a per-mode chain)."""
    base = _walk(modes=True)

    def f(x, u, w, theta):
        return x + w + u - 2.0 * (theta == 1)[..., None]

    prob = StochasticProblem(f, base.G, FiniteControls([[-1.0], [0.0]]), base.disturbance, modes=base.modes)
    grid = Grid([np.arange(N + 1.0)])
    res = stochastic_value_iteration(prob, grid, initial=0.0, eps=1e-10, max_iter=100_000)
    assert res.success
    pol = res.policy()
    for x0, w0 in ((4.0, 0), (7.0, 1)):
        v = float(pol.value(np.array([[x0]]))[0, w0])
        mc = monte_carlo(prob, pol, [x0], w0, runs=6000, seed=3)
        lo, hi = mc.ci95
        assert mc.n_censored == 0 and lo <= v <= hi, (x0, w0, v, mc)
    # the choice matters: holding u = 0 gives a different (smaller) expected exit time from the same state
    hold = monte_carlo(prob, lambda x, t, w: np.zeros((len(x), 1)), [4.0], 0, runs=6000, seed=3)
    assert hold.ci95[1] < float(pol.value(np.array([[4.0]]))[0, 0])
