"""The linear operator of approximate VI (dcoc.dp.analysis): Kriging's weights reproduce its predictions, P_pi
reproduces the greedy Q-values, and policy iteration on P_pi (a second algorithm) finds the fixed point that
Algorithm 2.1 approaches, to within the eps / (1 - rho) that its stopping rule leaves."""

import numpy as np
import pytest

from dcoc.approximators import Approximator, Kriging, NeuralNetwork
from dcoc.dp import (adp_fixed_point, adp_gain_limit, adp_greedy_operator, adp_value_iteration,
                     stochastic_training_set, training_set)
from dcoc.models.pendulum import pendulum_problem
from dcoc.models.vdp import vdp_problem
from dcoc.result import Status

EPS = 1e-5


@pytest.fixture(scope="module")
def vdp_adp():
    p = vdp_problem(1.0)
    X = training_set([1, 1, 0], [3, 3, 1], [3, 3, 3], 25, seed=4)
    return adp_value_iteration(p, X, Kriging(optimize="first"), gain=1.8, eps=EPS, max_iter=5000)


@pytest.mark.parametrize("correlation, rtol", [("abs_exp", 1e-9), ("matern32", 1e-4), ("squar_exp", 1e-4)])
@pytest.mark.parametrize("regression", ["constant", "linear"])
def test_kriging_weights_reproduce_its_predictions(regression, correlation, rtol):
    """predict(Z) = W(Z) y; the smooth correlations' weights are ill-conditioned (R near singular), hence rtol."""
    rng = np.random.default_rng(5)
    X = rng.random((50, 3)) * [2.0, 5.0, 0.01]
    y = X @ [1.0, 2.0, 3.0] + np.sin(5 * X[:, 0])
    k = Kriging(regression=regression, correlation=correlation)
    k.fit(X, y)
    Z = rng.random((300, 3)) * [2.0, 5.0, 0.01]
    W = k.weights(Z)
    assert W.shape == (300, 50)
    assert np.allclose(W @ y, k.predict(Z), rtol=rtol, atol=rtol * np.abs(y).max())
    if correlation == "abs_exp":  # an interpolator: its weights at its points are e_i (the smooth correlations'
        # R is so near singular here that SMT's nugget smooths: they do not interpolate, in predict either)
        assert np.allclose(k.weights(X), np.eye(50), atol=1e-6)


def test_the_greedy_operator_reproduces_the_q_values(vdp_adp):
    r = vdp_adp
    P, best = adp_greedy_operator(r)
    Q = r.policy().q_values(r.X)
    assert np.array_equal(best, r.policy().control_index(r.X))
    assert np.allclose(Q[np.arange(len(r.X)), best], 1.0 + P @ r.values, rtol=1e-10, atol=1e-9)


def test_policy_iteration_finds_the_fixed_point_that_the_iteration_approaches(vdp_adp):
    r = vdp_adp
    assert r.success
    k_max, rho, lam = adp_gain_limit(r)
    assert rho < 1.0 and k_max >= 1.8 and lam.shape == (4,)
    f = adp_fixed_point(r)
    assert f.status == Status.CONVERGED and f.info["radius"] == pytest.approx(rho, rel=1e-6)
    # Algorithm 2.1 stops with max |e_n| < eps, so it is within about eps / (1 - rho) of the fixed point
    gap = np.abs(f.values - r.values).max()
    assert gap <= 1.5 * EPS / (1.0 - rho)
    assert np.array_equal(f.policy().control_index(r.X), r.policy().control_index(r.X))
    # the fixed point is a fixed point: its own greedy operator maps it to itself
    P, _ = adp_greedy_operator(f)
    assert np.allclose(f.values, 1.0 + P @ f.values, rtol=1e-9, atol=1e-8)
    assert r.approximator.theta is not f.approximator.theta  # the result itself is left as it was
    assert np.array_equal(r.approximator.y, r.values)


class _Amplifier(Approximator):
    """The nearest training value times 1.05: a linear approximator whose operator has rho > 1."""

    def fit(self, X, y):
        self.X, self.y = np.asarray(X, float), np.asarray(y, float)

    def _nearest(self, Z):
        return np.argmin(((np.asarray(Z)[:, None, :] - self.X[None]) ** 2).sum(-1), axis=1)

    def predict(self, Z):
        return 1.05 * self.y[self._nearest(Z)]

    def weights(self, Z):
        W = np.zeros((len(Z), len(self.X)))
        W[np.arange(len(Z)), self._nearest(Z)] = 1.05
        return W

    def state(self):
        return {"X": self.X, "y": self.y}

    def restore(self, state):
        self.fit(state["X"], state["y"])


def test_no_fixed_point_where_the_operator_expands():
    p = vdp_problem(1.0)
    X = training_set([1, 1, 0], [3, 3, 1], [3, 3, 3], 5, seed=1)
    r = adp_value_iteration(p, X, _Amplifier(), gain=1.0, eps=0.1, max_iter=3, beyond_training="extrapolate")
    f = adp_fixed_point(r)
    assert f.status == Status.DIVERGED and f.info["radius"] >= 1.0 and "rho(P_pi)" in f.message


def test_the_operator_is_refused_where_it_is_not_defined():
    p = vdp_problem(1.0)
    X = training_set([1, 1, 0], [3, 3, 1], [3, 3, 3], 5, seed=1)
    r = adp_value_iteration(p, X, NeuralNetwork(hidden=(4,), seed=0), gain=1.0, eps=0.1, max_iter=2)
    with pytest.raises(NotImplementedError, match="not linear in its training values"):
        adp_greedy_operator(r)
    sp = pendulum_problem()
    Xs, w = stochastic_training_set(20, [-0.4, -1.2], [0.4, 1.2], len(sp.disturbance), seed=0)
    rs = adp_value_iteration(sp, Xs, Kriging(optimize="never"), w=w, gain=1.0, eps=0.1, max_iter=2)
    with pytest.raises(ValueError, match="deterministic"):
        adp_fixed_point(rs)
    with pytest.raises(RuntimeError, match="not fitted"):
        Kriging().weights(X)
