import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcoc import Box, Grid, ValueFunction, gd, lhs
from dcoc.interpolation import locate


def test_gd_and_GD():
    np.testing.assert_allclose(gd(270, 330, 90)[:2], [270, 270 + 60 / 89])
    g = Grid.GD([1, 1, 0], [3, 3, 1], [3, 4, 5])
    assert g.shape == (3, 4, 5) and g.size == 60
    pts = g.points()
    assert pts.shape == (60, 3)
    # first axis slowest
    np.testing.assert_allclose(pts[1], [1, 1, 0.25])
    flat = np.ravel_multi_index((2, 1, 3), g.shape)
    np.testing.assert_allclose(pts[flat], [3, 1 + 2 / 3, 0.75])
    chunks = np.concatenate([p for _, p in g.point_chunks(7)])
    np.testing.assert_array_equal(chunks, pts)


def test_lhs_one_point_per_stratum():
    x = lhs(20, [0, -1], [1, 1], seed=3)
    assert x.shape == (20, 2)
    for i, (lo, hi) in enumerate([(0, 1), (-1, 1)]):
        strata = np.floor((x[:, i] - lo) / (hi - lo) * 20).astype(int)
        assert sorted(strata) == list(range(20))


def _grid(draw_axes):
    return Grid(draw_axes)


axes_st = st.lists(st.integers(2, 6), min_size=1, max_size=4)


@settings(max_examples=40, deadline=None)
@given(shape=axes_st, seed=st.integers(0, 10_000), nonuniform=st.booleans())
def test_linear_and_cubic_exact_on_affine(shape, seed, nonuniform):
    rng = np.random.default_rng(seed)
    if nonuniform:
        axes = [np.sort(np.r_[0.0, rng.random(q - 2), 1.0]) * 2 - 1 for q in shape]
        axes = [np.unique(a) if np.unique(a).size >= 2 else np.array([-1.0, 1.0]) for a in axes]
    else:
        axes = [np.linspace(-1, 1, q) for q in shape]
    g = Grid(axes)
    c = rng.normal(size=g.ndim)
    vals = g.points() @ c + 0.5
    vf = ValueFunction(g, vals, Box(-np.ones(g.ndim) * 10, np.ones(g.ndim) * 10))
    X = rng.uniform(-1, 1, size=(50, g.ndim))
    np.testing.assert_allclose(vf(X), X @ c + 0.5, atol=1e-9)
    if g.uniform.all():
        np.testing.assert_allclose(vf(X, "cubic"), X @ c + 0.5, atol=1e-9)


def test_cubic_exact_on_quadratics_interior():
    g = Grid([np.linspace(0, 4, 9)])
    vf = ValueFunction(g, g.points()[:, 0] ** 2, Box([-10], [10]))
    x = np.linspace(0.6, 3.4, 13)[:, None]
    np.testing.assert_allclose(vf(x, "cubic"), x[:, 0] ** 2, atol=1e-12)


def test_zero_outside_G_and_clamped_on_open_axes():
    g = Grid([np.linspace(0, 1, 3), np.linspace(0, 1, 3)])
    vals = np.ones(g.size)
    vf = ValueFunction(g, vals, Box([0, -np.inf], [1, np.inf]))
    out = vf(np.array([[0.5, 0.5], [1.2, 0.5], [0.5, 7.0]]))
    np.testing.assert_allclose(out, [1.0, 0.0, 1.0])
    vz = ValueFunction(g, vals, Box([0, -np.inf], [1, np.inf]), beyond_grid="zero")
    np.testing.assert_allclose(vz(np.array([[0.5, 0.5], [1.2, 0.5], [0.5, 7.0]])), [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="beyond_grid"):
        ValueFunction(g, vals, Box([0, 0], [1, 1]), beyond_grid="wrap")


def test_nearest_returns_grid_values():
    g = Grid([np.linspace(0, 1, 5)])
    vals = np.arange(5.0)
    vf = ValueFunction(g, vals, Box([0], [1]))
    np.testing.assert_allclose(vf(np.array([[0.0], [0.26], [0.6], [1.0]]), "nearest"), [0, 1, 2, 4])
    with pytest.raises(ValueError, match="method must be one of"):
        vf(np.array([[0.5]]), "spline")


def test_locate_fractions_in_unit_interval():
    g = Grid([np.array([0.0, 0.1, 0.5, 2.0]), np.linspace(-1, 1, 4)])
    b, f = locate(g, np.array([[0.3, 0.0], [5.0, -3.0], [2.0, 1.0]]))
    assert np.all((f >= 0) & (f <= 1))
    np.testing.assert_allclose(f[0], [0.5, 0.5])
    assert b[1] == np.ravel_multi_index((2, 0), g.shape)


def test_value_function_shape_errors():
    g = Grid([np.linspace(0, 1, 3)])
    with pytest.raises(ValueError, match="grid's shape"):
        ValueFunction(g, np.zeros(4), Box([0], [1]))
    vf = ValueFunction(g, np.zeros(3), Box([0], [1]))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 1\)"):
        vf(np.zeros((2, 2)))


def test_cubic_refuses_nonuniform_axes():
    g = Grid([np.array([0.0, 0.1, 0.5, 2.0])])
    with pytest.raises(ValueError, match="uniform"):
        ValueFunction(g, np.zeros(4), Box([0], [2]), method="cubic")
    with pytest.raises(ValueError, match="uniform"):
        ValueFunction(g, np.zeros(4), Box([0], [2]))(np.array([[0.3]]), "cubic")
