"""Stochastic DCOC by DP (Chapter 4): chains, and stochastic VI against a closed form and the calibration."""

import numpy as np
import pytest

from dcoc import Box, FiniteControls, Grid
from dcoc.disturbances import MarkovChain
from dcoc.dp.stochastic import stochastic_value_iteration
from dcoc.problem import StochasticProblem


def test_chain_validation_names_the_row():
    with pytest.raises(ValueError, match="row 1 of P sums to 0.9"):
        MarkovChain([0, 1], [[0.5, 0.5], [0.4, 0.5]])
    with pytest.raises(ValueError, match="negative entry in row 0"):
        MarkovChain([0, 1], [[1.2, -0.2], [0.5, 0.5]])
    with pytest.raises(ValueError, match="square of size"):
        MarkovChain([0, 1, 2], [[0.5, 0.5], [0.5, 0.5]])
    c = MarkovChain([0, 1], [[0.5, 0.5], [0.0, 1.0]])
    path = c.sample_path(0, 50, np.random.default_rng(1))
    assert path[0] == 0 and set(path) <= {0, 1}
    assert np.all(np.diff(path[np.argmax(path):]) == 0)  # state 1 is absorbing


@pytest.mark.parametrize("sweep", ["jacobi", "inplace"])
def test_random_walk_expected_exit_time(sweep):
    """x' = x + w, w = +-1 with probability 1/2 (i.i.d.: equal rows), G = {0, ..., N}: the mean exit time from x,
    averaged over w_0, is (x + 1)(N + 1 - x), the gambler's-ruin duration."""
    N = 8
    chain = MarkovChain([-1.0, 1.0], [[0.5, 0.5], [0.5, 0.5]])
    P = StochasticProblem(lambda x, u, w: x + w, Box([0.0], [float(N)]), FiniteControls([[0.0]]), chain)
    res = stochastic_value_iteration(P, Grid([np.arange(N + 1.0)]), initial=0.0, eps=1e-10, max_iter=100000,
                                     sweep=sweep)
    assert res.success
    x = np.arange(N + 1.0)
    np.testing.assert_allclose(res.value.mean(axis=1), (x + 1) * (N + 1 - x), rtol=1e-8)


def test_pendulum_matches_calibration_in_place():
    """Section 4.6.1 calibration (in place, w fastest): conventional VI 1690 and delta = 0.00375, zeta = 0.95 488
    iterations; our counts include the sweep that passes the test, hence + 1. Undamped delta = 0.001 fails."""
    from dcoc.models.pendulum import pendulum_grid, pendulum_problem

    p, g = pendulum_problem(), pendulum_grid()
    assert stochastic_value_iteration(p, g, sweep="inplace").iterations == 1690 + 1
    assert stochastic_value_iteration(p, g, sweep="jacobi").iterations == 2706 + 1
    damped = stochastic_value_iteration(p, g, sweep="inplace", learning_rate=0.00375, damping=0.95)
    assert damped.success and damped.iterations == 488 + 1
    assert stochastic_value_iteration(p, g, sweep="inplace", learning_rate=0.001).status == "diverged"


def test_stochastic_argument_errors():
    chain = MarkovChain([0.0], [[1.0]])
    P = StochasticProblem(lambda x, u, w: x + w + 1, Box([0.0], [3.0]), FiniteControls([[0.0]]), chain)
    g = Grid([np.arange(4.0)])
    with pytest.raises(ValueError, match="damping"):
        stochastic_value_iteration(P, g, damping=1.5)
    with pytest.raises(TypeError, match="StochasticProblem"):
        stochastic_value_iteration(P.with_disturbance(0), g)
    with pytest.raises(TypeError, match="MarkovChain"):
        StochasticProblem(lambda x, u, w: x, Box([0.0], [1.0]), FiniteControls([[0.0]]), np.eye(2))
    np.testing.assert_allclose(stochastic_value_iteration(P, g, initial=0.0, eps=1e-12).value[:, 0], [4, 3, 2, 1])


def test_monte_carlo_repr_names_its_unit_and_interval():
    import dcoc

    chain = dcoc.MarkovChain([-1.0, 1.0], [[0.5, 0.5], [0.5, 0.5]])
    pr = dcoc.StochasticProblem(lambda x, u, w: x + w, dcoc.Box([0.0], [4.0]), dcoc.FiniteControls([[0.0]]), chain)
    text = repr(dcoc.monte_carlo(pr, lambda x, t, w: np.zeros((len(x), 1)), [2.0], 0, runs=50, seed=1, max_steps=3))
    assert "steps [" in text and "(95 %)" in text and "censored at 3 steps" in text
