"""Bad input raises ValueError or TypeError naming the argument."""

import numpy as np
import pytest

from dcoc import Box, BoxControls, FiniteControls, Grid, Polytope, Predicate, Problem, control_product, gd, lhs
from dcoc import value_iteration


def f2(x, u):
    return x + u


def test_box_errors():
    with pytest.raises(ValueError, match="lower bound above upper bound on axis 1"):
        Box([0, 2], [1, 1])
    with pytest.raises(ValueError, match="same shape"):
        Box([0, 0], [1])
    with pytest.raises(ValueError, match="NaN"):
        Box([np.nan], [1])
    with pytest.raises(TypeError, match="lower"):
        Box("abc", [1])
    with pytest.raises(ValueError, match="empty"):
        Box([np.inf], [np.inf])


def test_polytope_errors():
    with pytest.raises(ValueError, match="b must have shape"):
        Polytope(np.eye(2), [1.0])
    with pytest.raises(ValueError, match="empty"):
        Polytope([[1.0], [-1.0]], [0.0, -1.0])  # x <= 0 and x >= 1
    P = Polytope([[1.0, 1.0]], [1.0])
    assert P.contains(np.array([[0.2, 0.3], [1.0, 1.0]])).tolist() == [True, False]


def test_predicate_shape_checked():
    with pytest.raises(ValueError, match="one boolean per point"):
        Predicate(lambda x: np.ones(3, bool), 2)
    with pytest.raises(TypeError, match="callable"):
        Predicate(3, 2)


def test_controls_errors():
    with pytest.raises(ValueError, match="at least one control"):
        FiniteControls(np.zeros((0, 1)))
    with pytest.raises(ValueError, match="finite"):
        FiniteControls([[np.inf]])
    with pytest.raises(ValueError, match="num must be positive"):
        BoxControls([0], [1], 0)
    U = control_product([0, 1], [-1, 0, 1])
    assert U.points.shape == (6, 2)
    assert U.points[:3].tolist() == [[0, -1], [0, 0], [0, 1]]
    assert BoxControls([0, 0], [1, 2], [2, 3]).points.shape == (6, 2)


def test_problem_dynamics_wrong_shape():
    with pytest.raises(ValueError, match=r"dynamics must return an array of shape \(\.\.\., 2\)"):
        Problem(lambda x, u: x[..., :1], Box([0, 0], [1, 1]), FiniteControls([[0.0, 0.0]]))


def test_problem_dynamics_raises_is_reported():
    def bad(x, u):
        raise RuntimeError("boom")

    with pytest.raises(TypeError, match="dynamics failed"):
        Problem(bad, Box([0], [1]), FiniteControls([[0.0]]))


def test_problem_type_errors():
    with pytest.raises(TypeError, match="dynamics must be a callable"):
        Problem(3, Box([0], [1]), [[0.0]])
    with pytest.raises(TypeError, match="G must be"):
        Problem(f2, [0, 1], [[0.0]])
    with pytest.raises(TypeError, match="BoxControls"):
        Problem(f2, Box([0], [1]), Box([0], [1]))
    with pytest.raises(ValueError, match="yield_fn must be >= 0"):
        Problem(f2, Box([0], [1]), [[0.0]], yield_fn=-1.0)
    with pytest.raises(ValueError, match="yield_fn must be finite and >= 0"):
        Problem(f2, Box([0], [1]), [[0.0]], yield_fn=lambda x, u: -np.ones(x.shape[:-1]))
    with pytest.raises(ValueError, match="yield_fn must return shape"):
        Problem(f2, Box([0], [1]), [[0.0]], yield_fn=lambda x, u: np.ones(5))


def test_grid_errors():
    with pytest.raises(ValueError, match="a <= b"):
        gd(1, 0, 3)
    with pytest.raises(ValueError, match="q .the number of points of gd. must be an integer"):
        gd(0, 1, 2.5)
    with pytest.raises(ValueError, match="strictly increasing"):
        Grid([[0, 1, 1]])
    with pytest.raises(ValueError, match="NaN or inf"):
        Grid([[0, np.nan]])
    with pytest.raises(ValueError, match="one length"):
        Grid.GD([0, 0], [1, 1], [3])
    with pytest.raises(ValueError, match="lower <= upper"):
        lhs(5, [1], [0])


def test_value_iteration_argument_errors(drift, drift_grid):
    with pytest.raises(ValueError, match="sweep must be"):
        value_iteration(drift, drift_grid, sweep="diagonal")
    with pytest.raises(ValueError, match="eps must be > 0"):
        value_iteration(drift, drift_grid, eps=0)
    with pytest.raises(ValueError, match="gain must be finite"):
        value_iteration(drift, drift_grid, gain=np.nan)
    with pytest.raises(ValueError, match="learning_rate must be >= 0"):
        value_iteration(drift, drift_grid, learning_rate=-1)
    with pytest.raises(ValueError, match="k_min <= k_max"):
        value_iteration(drift, drift_grid, gain_bounds=(2, 1))
    with pytest.raises(ValueError, match="grid's shape"):
        value_iteration(drift, drift_grid, initial=np.zeros(3))
    with pytest.raises(ValueError, match="initial must be"):
        value_iteration(drift, drift_grid, initial="zeros")
    with pytest.raises(ValueError, match="grid has 2 axes"):
        value_iteration(drift, Grid([[0, 1], [0, 1]]))
    with pytest.raises(TypeError, match="grid must be a dcoc.Grid"):
        value_iteration(drift, [[0, 1]])
    with pytest.raises(ValueError, match="max_iter"):
        value_iteration(drift, drift_grid, max_iter=0)
    with pytest.raises(ValueError, match="resume=True needs a checkpoint"):
        value_iteration(drift, drift_grid, resume=True)


def test_nonfinite_successor_named():
    P = Problem(lambda x, u: np.where(x > 0.5, np.nan, x) + u, Box([0], [1]), [[0.0]], name="nan-dyn")
    with pytest.raises(ValueError, match="NaN or inf at grid state"):
        value_iteration(P, Grid([[0.0, 1.0]]))
