"""Approximate DP (Algorithms 2.1 and 4.1) against independent computations: with an exact interpolator on a
grid's points it is grid value iteration (deterministic and stochastic), Kriging with a linear regression term
reproduces affine data, seeded sets and fits repeat bit for bit, checkpoints resume to the uninterrupted answer,
saved policies load for their problem only, and bad input is refused."""

import numpy as np
import pytest

import dcoc
from dcoc.dp import (ADPSettings, adp_value_iteration, stochastic_training_set, stochastic_value_iteration,
                     training_set, value_iteration)
from dcoc.approximators import DaceKriging, GridInterpolant, Kriging, NeuralNetwork, from_record
from dcoc.dp.engine import ModifiedTolerance, Tolerance
from dcoc.grid import Grid, gd
from dcoc.io import SolutionFileError
from dcoc.policy import ApproximatePolicy
from dcoc.models.pendulum import pendulum_grid, pendulum_problem
from dcoc.models.vdp import X0, vdp_grid, vdp_problem
from dcoc.result import Status


def test_adp_with_an_exact_interpolator_is_grid_value_iteration():
    """On the grid's own points with multilinear interpolation, Algorithm 2.1 is (2.25) on the grid: after N
    updates both hold V_N, and ADP's max_error[i] (of V_{i+1}) is VI's max_error[i + 1] (the error of sweep i + 2).
    The grid operator stores its interpolation fractions in float32, ADP interpolates in float64: hence rtol 1e-6."""
    p, g = vdp_problem(1.0), vdp_grid(7)
    r = adp_value_iteration(p, g.points(), GridInterpolant(g), gain=1.3, eps=0.1, initial=1.0, max_iter=3000)
    assert r.success and r.nit > 20
    pr = adp_value_iteration(p, g.points(), GridInterpolant(g), gain=1.3, eps=0.1, initial=1.0, max_iter=3000,
                             residual="prediction")  # an interpolant predicts V_train: the two readings agree
    assert pr.nit == r.nit and np.allclose(pr.values, r.values, rtol=1e-12, atol=1e-12)
    vi = value_iteration(p, g, initial=1.0, eps=0.1, gain=1.3, hold_k0=False, sweep="jacobi")
    assert vi.nit == r.nit + 1  # VI also counts the sweep that measured the passing error
    v = value_iteration(p, g, initial=1.0, eps=1e-12, max_iter=r.nit, gain=1.3, hold_k0=False, sweep="jacobi")
    assert np.allclose(r.approximator.predict(g.points()), v.values, rtol=1e-6, atol=1e-9)
    assert np.allclose(r.max_error[:-1], v.max_error[1:], rtol=1e-6, atol=1e-9)
    one = adp_value_iteration(p, g.points(), GridInterpolant(g), gain=1.3, eps=1e-9, initial=1.0, max_iter=1)
    v1 = value_iteration(p, g, initial=1.0, eps=1e-12, max_iter=1, gain=1.3, hold_k0=False, sweep="jacobi")
    assert np.allclose(one.approximator.predict(g.points()), v1.values, rtol=0, atol=1e-12)


def test_stochastic_adp_with_an_exact_interpolator_is_stochastic_value_iteration():
    p, g = pendulum_problem(), Grid([gd(-0.4, 0.4, 5), gd(-1.2, 1.2, 7)])
    W = p.disturbance.values.reshape(-1)
    gw = Grid([*g.axes, W])
    pts = gw.points()
    w_index = np.tile(np.arange(W.size), g.size)
    r = adp_value_iteration(p, pts[:, :2], GridInterpolant(gw), w=w_index, gain=1.0, eps=0.01, initial=1.0,
                            max_iter=5000)
    assert r.success
    v = stochastic_value_iteration(p, g, eps=1e-12, initial=1.0, max_iter=r.nit, sweep="jacobi")
    assert np.allclose(r.approximator.predict(pts), v.values, rtol=1e-6, atol=1e-9)  # float32 fractions there


def test_kriging_reproduces_affine_data_exactly():
    rng = np.random.default_rng(3)
    X = rng.random((30, 3)) * 4 - 2
    f = lambda Z: Z @ np.array([1.5, -2.0, 0.25]) + 3.0  # noqa: E731
    for opt in ("every", "never"):
        k = Kriging(regression="linear", optimize=opt)
        k.fit(X, f(X))
        Z = rng.random((50, 3)) * 6 - 3
        assert np.allclose(k.predict(Z), f(Z), rtol=1e-8, atol=1e-8)
    k.fit(X, np.sin(X[:, 0]))
    assert np.allclose(k.predict(X), np.sin(X[:, 0]), atol=1e-6)  # and it interpolates


@pytest.mark.parametrize("correlation", ["abs_exp", "squar_exp", "matern32", "matern52"])
@pytest.mark.parametrize("regression", ["constant", "linear"])
def test_kriging_fast_prediction_equals_smt(regression, correlation):
    rng = np.random.default_rng(4)
    X = rng.random((60, 3)) * [2.0, 5.0, 0.01]
    k = Kriging(regression=regression, correlation=correlation)
    k.fit(X, X @ [1.0, 2.0, 3.0] + np.sin(5 * X[:, 0]))
    Z = rng.random((5000, 3)) * [2.0, 5.0, 0.01]  # more than one block
    assert k._fast is not None  # the fast form is the one tested
    ref = k._model.predict_values(Z).ravel()
    # the two sum r(x)' gamma in other orders; the smooth correlations give large, cancelling weights gamma, so the
    # rounding bound scales with y_std * sum |gamma|
    ys, gamma = k._fast[4], k._fast[6]
    assert np.abs(k.predict(Z) - ref).max() <= 1e-12 + 1e-14 * ys * np.abs(gamma).sum()


@pytest.mark.parametrize("correlation, regression", [("abs_exp", "linear"), ("squar_exp", "linear"),
                                                     ("matern32", "constant"), ("matern52", "linear")])
def test_compiled_kriging_closed_loop_is_the_numpy_loop(correlation, regression, tmp_path):
    from dcoc.models.leo import M2_0, circular_orbit, leo2_box, leo2_problem

    problem = leo2_problem()
    a, b = leo2_box()
    k = Kriging(regression=regression, correlation=correlation, optimize="first")
    res = adp_value_iteration(problem, training_set(a, b, [2, 2, 2, 2], 40, seed=1), k, gain=1.0, eps=0.5,
                              initial=1.0, max_iter=30, beyond_training="zero")
    policy = res.policy()
    assert policy.compiled
    x0 = circular_orbit(300e3, M2_0)
    fast = dcoc.simulate(problem, policy, x0, 3000)
    slow = dcoc.simulate(problem, policy, x0, 3000, compiled=False)
    assert fast.exit_time == slow.exit_time and fast.status == slow.status
    np.testing.assert_array_equal(fast.controls[:-1], slow.controls[:-1])
    np.testing.assert_allclose(fast.states, slow.states, rtol=1e-12, atol=1e-12)
    assert len(np.unique(fast.controls[:-1, 0])) == 2  # the policy burns and coasts: the argmax is exercised
    res.save(tmp_path / "leo2-adp.npz")  # a loaded policy (its Kriging refitted with theta kept) runs the same loop
    loaded = dcoc.load_solution(tmp_path / "leo2-adp.npz", problem)
    assert loaded.compiled
    np.testing.assert_array_equal(dcoc.simulate(problem, loaded, x0, 3000).states, fast.states)
    # pow_exp, which the compiled predictor does not cover, runs the NumPy loop
    other = Kriging(correlation="pow_exp", optimize="never")
    other.fit(res.X, res.values)
    assert not ApproximatePolicy(problem, other).compiled


def test_seeded_training_sets_and_fits_repeat_bit_for_bit():
    a = training_set([1, 1, 0], [3, 3, 1], [3, 3, 3], 25, seed=4)
    b = training_set([1, 1, 0], [3, 3, 1], [3, 3, 3], 25, seed=4)
    assert a.shape == (52, 3) and np.array_equal(a, b)
    assert not np.array_equal(a, training_set([1, 1, 0], [3, 3, 1], [3, 3, 3], 25, seed=5))
    p = vdp_problem(1.0)
    r1 = adp_value_iteration(p, a, Kriging(), gain=1.8, eps=0.1, max_iter=8)
    r2 = adp_value_iteration(p, b, Kriging(), gain=1.8, eps=0.1, max_iter=8)
    assert np.array_equal(r1.values, r2.values) and np.array_equal(r1.max_error, r2.max_error)
    X, w = stochastic_training_set(100, [-0.4, -1.2], [0.4, 1.2], 5, seed=1)
    X2, w2 = stochastic_training_set(100, [-0.4, -1.2], [0.4, 1.2], 5, seed=1)
    assert np.array_equal(X, X2) and np.array_equal(w, w2) and set(w) <= set(range(5))
    pp = pendulum_problem()
    n1 = adp_value_iteration(pp, X, NeuralNetwork(hidden=(6,), learning_rate=1e-2), w=w, initial=0.0, gain=1.0,
                             batch_size=50, max_iter=3, eps=1e-6)
    n2 = adp_value_iteration(pp, X, NeuralNetwork(hidden=(6,), learning_rate=1e-2), w=w, initial=0.0, gain=1.0,
                             batch_size=50, max_iter=3, eps=1e-6)
    assert np.array_equal(n1.values, n2.values)


def test_resume_from_a_checkpoint_gives_the_uninterrupted_answer(tmp_path):
    p = vdp_problem(1.0)
    X = training_set([1, 1, 0], [3, 3, 1], [3, 3, 3], 15, seed=0)
    for opt, n_full in (("never", 40), ("every", 8)):  # "every": theta continues from the checkpoint's theta
        full = adp_value_iteration(p, X, Kriging(optimize=opt), gain=1.8, eps=0.1, max_iter=n_full)
        ck = tmp_path / f"adp-{opt}.npz"
        part = adp_value_iteration(p, X, Kriging(optimize=opt), gain=1.8, eps=0.1, max_iter=n_full // 2,
                                   checkpoint=ck)
        assert part.status == Status.MAX_ITER and ck.exists()
        rest = adp_value_iteration(p, X, Kriging(optimize=opt), gain=1.8, eps=0.1, max_iter=n_full, checkpoint=ck,
                                   resume=True)
        assert rest.nit == full.nit and rest.status == full.status
        assert np.allclose(rest.values, full.values, rtol=0, atol=1e-9)
        assert np.allclose(rest.max_error, full.max_error, rtol=0, atol=1e-9)
    with pytest.raises(SolutionFileError, match="other settings"):
        adp_value_iteration(p, X, Kriging(optimize="every"), gain=1.5, eps=0.1, max_iter=30, checkpoint=ck,
                            resume=True)


def test_a_saved_policy_loads_for_its_problem_only(tmp_path):
    p = vdp_problem(1.0)
    X = training_set([1, 1, 0], [3, 3, 1], [3, 3, 3], 15, seed=0)
    r = adp_value_iteration(p, X, Kriging(optimize="never"), gain=1.8, eps=0.1, max_iter=10)
    path = tmp_path / "vdp-adp.npz"
    r.save(path)
    pol = dcoc.load_solution(path, p)
    Z = training_set([1, 1, 0], [3, 3, 1], [5, 5, 5])
    assert np.array_equal(pol.q_values(Z), r.policy().q_values(Z))
    assert dcoc.simulate(p, pol, X0, 500).exit_time == dcoc.simulate(p, r.policy(), X0, 500).exit_time
    with pytest.raises(SolutionFileError, match="different problem"):
        dcoc.load_solution(path, vdp_problem(2.0))
    z = adp_value_iteration(p, X, Kriging(optimize="never"), gain=1.8, eps=0.1, max_iter=3, beyond_training="zero")
    beyond = np.array([[2.0, 2.0, 1.5], [2.0, 2.0, 0.5]])  # in G (r3 is free), the first beyond the training box
    assert z.policy().value(beyond)[0] == 0.0 and z.policy().value(beyond)[1] != 0.0
    assert r.policy().value(beyond)[0] != 0.0  # extrapolated by default
    z.save(tmp_path / "zero.npz")
    assert np.array_equal(dcoc.load_solution(tmp_path / "zero.npz", p).value(beyond), z.policy().value(beyond))
    pp = pendulum_problem()
    Xs, w = stochastic_training_set(100, [-0.4, -1.2], [0.4, 1.2], 5, seed=2)
    s = adp_value_iteration(pp, Xs, NeuralNetwork(hidden=(8, 4), learning_rate=1e-2), w=w, initial=0.0,
                            batch_size=50, max_iter=4, eps=1e-6)
    s.save(tmp_path / "pend.npz")
    sp = dcoc.load_solution(tmp_path / "pend.npz", pp)
    xs = np.array([[0.0, 0.1], [0.2, -0.3]])
    assert np.array_equal(sp.q_values(xs, [0, 3]), s.policy().q_values(xs, [0, 3]))
    mc = dcoc.monte_carlo(pp, sp, [0.0, 0.0], 2, runs=20, seed=0, max_steps=300)
    assert mc.exit_times.shape == (20,)


def test_modified_stop_rule_of_algorithm_4_1():
    stop = ModifiedTolerance(Tolerance(0.01, 1e12), near=0.05, blowup=1.0, after=3)
    assert stop(1, 0.3) is None and stop(2, 0.04) is None
    status, message = stop(3, 0.045)  # below 0.05, then larger: converged at the previous iterate
    assert status == Status.CONVERGED and stop.rollback and "iteration 2" in message
    stop = ModifiedTolerance(Tolerance(0.01, 1e12), after=3)
    for n, e in enumerate([0.5, 0.4, 0.3, 0.35], start=1):
        assert stop(n, e) is None
    assert stop(5, 1.5)[0] == Status.DIVERGED
    # "max |e_100+n| > 1 for some n >= 0" (Section 4.5.3): iteration 100 itself counts, iteration 99 does not
    assert ModifiedTolerance(Tolerance(0.01, 1e12), after=3)(2, 1.5) is None
    assert ModifiedTolerance(Tolerance(0.01, 1e12), after=3)(3, 1.5)[0] == Status.DIVERGED
    assert ModifiedTolerance(Tolerance(0.01, 1e12))(1, 0.005)[0] == Status.CONVERGED


def test_bad_adp_input_is_refused():
    p = vdp_problem(1.0)
    X = training_set([1, 1, 0], [3, 3, 1], [3, 3, 3])
    with pytest.raises(ValueError, match="training set is empty"):
        adp_value_iteration(p, np.zeros((0, 3)), Kriging())
    with pytest.raises(ValueError, match="outside G"):
        adp_value_iteration(p, np.vstack([X, [[0.5, 2.0, 0.0]]]), Kriging())
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        adp_value_iteration(p, X[:, :2], Kriging())
    with pytest.raises(ValueError, match="multiple of batch_size"):
        adp_value_iteration(p, X, Kriging(), batch_size=10)
    with pytest.raises(ValueError, match="w is only for a stochastic problem"):
        adp_value_iteration(p, X, Kriging(), w=np.zeros(len(X), dtype=int))
    with pytest.raises(ValueError, match="needs the disturbance indices"):
        adp_value_iteration(pendulum_problem(), np.zeros((4, 2)), Kriging())
    with pytest.raises(TypeError, match="unknown setting"):
        adp_value_iteration(p, X, Kriging(), learning_rate=0.1)
    with pytest.raises(ValueError, match="stop must be one of"):
        ADPSettings(stop="early")
    with pytest.raises(ValueError, match="passes must be an integer >= 1"):
        ADPSettings(passes=0)
    with pytest.raises(ValueError, match="beyond_training must be one of"):
        ADPSettings(beyond_training="clamp")
    with pytest.raises(ValueError, match="residual must be one of"):
        ADPSettings(residual="bellman")
    with pytest.raises(ValueError, match="batch_size must be an integer >= 1"):
        ADPSettings(batch_size=0)
    with pytest.raises(ValueError, match="regression must be one of"):
        Kriging(regression="cubic")
    with pytest.raises(ValueError, match="correlation must be one of"):
        Kriging(correlation="corrlin")
    with pytest.raises(ValueError, match="theta0 must be a positive number"):
        Kriging(theta0=-1.0)
    with pytest.raises(ValueError, match="momentum must be in"):
        NeuralNetwork(momentum=1.0)
    with pytest.raises(ValueError, match="hidden must be an integer >= 1"):
        NeuralNetwork(hidden=(4, 0))
    with pytest.raises(ValueError, match="y must be 3 finite values"):
        Kriging().fit(np.zeros((3, 2)), [1.0, np.nan, 2.0])
    with pytest.raises(ValueError, match="exactly the grid's points"):
        GridInterpolant(pendulum_grid()).fit(np.zeros((4, 2)), np.zeros(4))
    with pytest.raises(ValueError, match="q must be an integer >= 0"):
        training_set([0, 0], [1, 1], [3, -1])


def _smooth_data(n=60, d=4, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n, d)) * np.arange(1, d + 1)
    return X, np.sin(X).sum(axis=1) + 3.0 * X[:, 0], rng.uniform(-1, 1, (200, d)) * np.arange(1, d + 1)


def test_the_dace_form_with_the_exponential_correlation_is_smt_kriging():
    """An independent implementation: DACE's fit and predictor with correxp equal SMT's KRG (abs_exp, linear
    regression) at the same theta, to round-off."""
    X, y, Xt = _smooth_data()
    theta = np.array([0.3, 0.5, 0.2, 0.7])
    smt = Kriging(optimize="never", theta0=theta)
    dace = DaceKriging(correlation="abs_exp", optimize="never", theta0=theta)
    smt.fit(X, y)
    dace.fit(X, y)
    assert np.max(np.abs(smt.predict(Xt) - dace.predict(Xt))) < 1e-8 * np.max(np.abs(y))


def test_dace_corrlin_interpolates_reproduces_affine_data_and_reloads_bit_for_bit():
    X, y, Xt = _smooth_data(seed=1)
    k = DaceKriging()  # corrlin, regpoly1, theta by DACE's likelihood at the first fit
    k.fit(X, y)
    assert k.theta is not None and np.all((k.theta >= k.lower) & (k.theta <= k.upper))
    assert np.max(np.abs(k.predict(X) - y)) < 1e-8 * np.max(np.abs(y))  # an interpolator (tiny nugget)
    Z = (X - X.mean(axis=0)) / X.std(axis=0, ddof=1)
    Y = (y - y.mean()) / y.std(ddof=1)
    found = k._gls(Z, Y, k.theta)[0]
    assert found <= k._gls(Z, Y, np.ones(4))[0] and found <= k._gls(Z, Y, np.full(4, 0.2))[0]
    again = from_record(k.record())
    again.restore(k.state())
    assert np.array_equal(again.predict(Xt), k.predict(Xt))
    affine = lambda Z: Z @ np.array([1.5, -2.0, 0.25, 4.0]) + 3.0  # noqa: E731
    a = DaceKriging(optimize="every")
    a.fit(X, affine(X))
    assert np.max(np.abs(a.predict(Xt) - affine(Xt))) < 1e-8
    # far beyond corrlin's support every correlation is 0: the prediction is the regression term alone
    far = X.max(axis=0) + 100.0 * X.std(axis=0, ddof=1)
    mS, sS, mY, sY, _, beta, _ = k._fitted
    assert np.isclose(k.predict(far[None])[0], mY + sY * (beta[0] + ((far - mS) / sS) @ beta[1:]), rtol=1e-12)


def test_bad_dace_kriging_settings_are_refused():
    with pytest.raises(ValueError, match="regression must be one of"):
        DaceKriging(regression="quadratic")
    with pytest.raises(ValueError, match="correlation must be one of"):
        DaceKriging(correlation="gauss")
    with pytest.raises(ValueError, match=r"theta0 must lie in \[lower, upper\]"):
        DaceKriging(theta0=50.0)
    with pytest.raises(ValueError, match="lower must be"):
        DaceKriging(lower=0.0)
    with pytest.raises(RuntimeError, match="not fitted"):
        DaceKriging().predict(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="do not determine the regression term"):
        DaceKriging().fit(np.ones((5, 2)), np.arange(5.0))
