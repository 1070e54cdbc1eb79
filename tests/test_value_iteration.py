"""Value iteration against closed forms, brute force and a second algorithm."""

from fractions import Fraction
from functools import lru_cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import drift_problem
from dcoc import Box, FiniteControls, Grid, Problem, simulate, value_iteration
from dcoc.models.intro import X0 as INTRO_X0
from dcoc.models.intro import intro_grid, intro_problem
from dcoc.operator import StencilOperator


def test_drift_closed_form(drift, drift_grid):
    res = value_iteration(drift, drift_grid, initial=0.0, eps=1e-12, max_iter=100)
    assert res.success
    x = drift_grid.axes[0]
    np.testing.assert_allclose(res.value, 11.0 - x, atol=1e-9)
    # exit times of the closed loop equal the closed form from every grid point
    for xi in x:
        assert simulate(drift, res.policy(), [xi], 100).exit_time == 11 - int(xi)


@pytest.mark.parametrize("gain", [0.3, 0.7, 1.0, 1.5])
@pytest.mark.parametrize("sweep", ["jacobi", "inplace"])
def test_convergence_for_gains_in_0_2(drift, drift_grid, gain, sweep):
    """Theorem 2.8: k in (0, 2) converges to V from any V0 (here exact, the dynamics map grid onto grid).

    For k > 1 the errors first grow (the iteration matrix (1 - k) I + k S is non-normal) before they decay.
    (At k = 1.9 the transient reaches 3e10, beyond what double precision resolves at eps = 1e-6: the rounding
    left behind keeps max |e| near 3e-3 in plain NumPy as well, and the solver rightly calls it diverged.)"""
    res = value_iteration(drift, drift_grid, gain=gain, initial=5.0, eps=1e-6, max_iter=20000, sweep=sweep)
    assert res.success, res.message
    np.testing.assert_allclose(res.value, 11.0 - drift_grid.axes[0], atol=1e-6)


def test_divergence_reported(drift, drift_grid):
    """k = 2.5 violates |1 - k| < 1 on K0 (2.30): the solver must say 'diverged', not run on."""
    res = value_iteration(drift, drift_grid, gain=2.5, initial=0.0, eps=1e-9, max_iter=100000)
    assert res.status == "diverged"
    assert res.iterations < 1000
    assert "grew" in res.message or "non-finite" in res.message
    assert value_iteration(drift, drift_grid, gain=1.9, initial=5.0, eps=1e-6, max_iter=20000).status == "diverged"


def test_holding_k0_keeps_exit_sets_exact(drift, drift_grid):
    res = value_iteration(drift, drift_grid, initial="exit-sets", eps=1e-9, max_iter=100)
    assert res.settings["hold_k0"] is True
    assert res.value[-1] == 1.0  # x = 10 is the only state of K0
    np.testing.assert_allclose(res.value, 11.0 - drift_grid.axes[0])


def _intro_brute_force(x0, controls):
    """Exact longest exit time by memoized recursion on rational states (no grid)."""
    us = [Fraction(c).limit_denominator(100) for c in controls]

    @lru_cache(maxsize=None)
    def best(r1, r2):
        if not (-3 <= r1 <= 3 and 0 <= r2 <= 1):
            return 0
        return 1 + max(best(r1 - u + 1, r2 - u / 10) for u in us)

    return best(Fraction(x0[0]), Fraction(x0[1]))


def test_intro_matches_brute_force():
    problem = intro_problem(n_controls=3)
    res = value_iteration(problem, intro_grid(), initial=0.0, eps=1e-9, max_iter=1000)
    ref = _intro_brute_force((-3, 1), (0, 0.5, 1))
    assert ref == 17
    assert round(float(res.value_function()(INTRO_X0))) == ref
    assert simulate(problem, res.policy(), INTRO_X0, 100).exit_time == ref
    # and from other grid states
    for x0 in [(-1.0, 0.5), (0.0, 0.2), (2.5, 1.0)]:
        assert round(float(res.value_function()(np.array(x0)))) == _intro_brute_force(x0, (0, 0.5, 1))


def test_remark_2_3_bound():
    """For 0 < k <= 1 and V0 = 0: V_n <= J(x, pi_n) <= V at grid states (exact grid problem)."""
    problem, grid = intro_problem(n_controls=3), intro_grid()
    V = value_iteration(problem, grid, initial=0.0, eps=1e-9, max_iter=1000).value_function()
    pts = grid.points()[::97]
    inside = problem.in_G(pts)
    pts = pts[inside]
    Vstar = V(pts)
    for k in (0.5, 1.0):
        for n in (3, 8, 14):
            Vn = value_iteration(problem, grid, gain=k, initial=0.0, eps=1e-12, max_iter=n)
            Jn = np.array([t.exit_time for t in simulate(problem, Vn.policy(), pts, 200)])
            vn = Vn.value_function()(pts)
            assert np.all(vn <= Jn + 1e-9)
            assert np.all(Jn <= Vstar + 1e-9)


def _vdp_small():
    from dcoc.models.vdp import vdp_grid, vdp_problem

    return vdp_problem(1.0), vdp_grid(8)


def test_jacobi_and_inplace_reach_one_fixed_point():
    problem, grid = _vdp_small()
    a = value_iteration(problem, grid, initial=1.0, eps=1e-8, max_iter=5000)
    b = value_iteration(problem, grid, initial=1.0, eps=1e-8, max_iter=5000, sweep="inplace")
    assert a.success and b.success
    assert b.iterations < a.iterations
    np.testing.assert_allclose(a.value, b.value, atol=1e-5)


def test_adaptive_reaches_same_values():
    problem, grid = _vdp_small()
    a = value_iteration(problem, grid, initial=1.0, eps=1e-8, max_iter=5000)
    c = value_iteration(problem, grid, gain=1.0, learning_rate=0.01, gain_bounds=(0.1, 1.9), initial=1.0,
                        eps=1e-8, max_iter=5000)
    assert c.success
    assert c.gains is not None and c.gains.max() <= 1.9
    np.testing.assert_allclose(a.value, c.value, atol=1e-5)


def test_matrix_free_equals_stencil():
    problem, grid = _vdp_small()
    a = value_iteration(problem, grid, initial=1.0, eps=1e-6, max_iter=500)
    b = value_iteration(problem, grid, initial=1.0, eps=1e-6, max_iter=500, memory_limit=0)
    assert "matrix-free" in b.message
    assert a.iterations == b.iterations
    np.testing.assert_allclose(a.value, b.value, rtol=0, atol=1e-9)


def test_sweep_equals_csr_reference():
    """One Jacobi sweep equals max_j (g + A_j V) with the CSR matrices of the same operator."""
    problem, grid = _vdp_small()
    op = StencilOperator(problem, grid)
    rng = np.random.default_rng(0)
    V0 = rng.random(grid.size) * op.in_G
    res = value_iteration(problem, grid, initial=V0, eps=1e-12, max_iter=1, operator=op)
    ref = np.max([1.0 + A @ V0 for A in op.to_csr()], axis=0)
    np.testing.assert_allclose(res.values[op.in_G], ref[op.in_G], rtol=1e-6)


def test_checkpoint_resume_equals_uninterrupted(tmp_path):
    problem, grid = _vdp_small()
    full = value_iteration(problem, grid, initial=1.0, eps=1e-6, max_iter=60)
    ck = tmp_path / "vi.npz"
    part = value_iteration(problem, grid, initial=1.0, eps=1e-6, max_iter=25, checkpoint=ck)
    assert part.status == "max_iter" and ck.exists()
    rest = value_iteration(problem, grid, initial=1.0, eps=1e-6, max_iter=60, checkpoint=ck, resume=True)
    assert rest.iterations == full.iterations
    np.testing.assert_allclose(rest.values, full.values, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rest.max_error, full.max_error)
    with pytest.raises(ValueError, match="other settings"):
        value_iteration(problem, grid, gain=1.5, initial=1.0, max_iter=60, checkpoint=ck, resume=True)


def test_ctrl_c_keeps_last_iterate():
    problem, grid = _vdp_small()

    def stop(n, err):
        if n == 5:
            raise KeyboardInterrupt

    res = value_iteration(problem, grid, initial=1.0, eps=1e-9, max_iter=100, callback=stop)
    assert res.status == "interrupted"
    ref = value_iteration(problem, grid, initial=1.0, eps=1e-9, max_iter=5)
    np.testing.assert_allclose(res.values, ref.values)


def test_history_delta_v_is_signed_max_change():
    problem, grid = _vdp_small()
    r3 = value_iteration(problem, grid, initial=1.0, eps=1e-9, max_iter=3)
    r4 = value_iteration(problem, grid, initial=1.0, eps=1e-9, max_iter=4)
    d = r4.values - r3.values
    i = np.argmax(np.abs(d))
    assert r4.delta_v[-1] == pytest.approx(d[i])
    assert r4.max_error.shape == (4,)


def test_general_yield_and_polytope():
    """g(x, u) = 1 + u on G = {x : x <= 3, -x <= 0}, x' = x + 1: J = sum of yields, best u = 1 each step."""
    from dcoc import Polytope

    P = Problem(lambda x, u: x + 1.0, Polytope([[1.0], [-1.0]], [3.0, 0.0]), FiniteControls([[0.0], [1.0]]),
                yield_fn=lambda x, u: 1.0 + u[..., 0])
    res = value_iteration(P, Grid([np.arange(0.0, 6.0)]), initial=0.0, eps=1e-12, max_iter=50)
    np.testing.assert_allclose(res.value, [8, 6, 4, 2, 0, 0])
    tr = simulate(P, res.policy(), [0.0], 20)
    assert tr.exit_time == 4 and tr.total_yield == 8.0


@settings(max_examples=15, deadline=None)
@given(length=st.integers(2, 30), start=st.integers(0, 30), gain=st.floats(0.2, 1.3))
def test_drift_exit_time_any_length(length, start, gain):
    """Transients reach 1e7 for length 30 and k = 1.3, so eps = 1e-7 is as fine as double precision resolves."""
    start = min(start, length)
    P = drift_problem(float(length))
    res = value_iteration(P, Grid([np.arange(0.0, length + 1.0)]), gain=gain, initial=0.0, eps=1e-7,
                          max_iter=100000)
    assert res.success
    assert res.value_function()(np.array([float(start)])) == pytest.approx(length - start + 1, abs=1e-4)


def test_beyond_grid_zero_counts_leaving_the_grid_as_exit():
    """x' = x + 1 on G = [0, inf) with the grid 0..5: 'zero' gives V = 6 - x, 'clamp' never exits (diverges
    or hits max_iter)."""
    P = Problem(lambda x, u: x + 1.0, Box([0.0], [np.inf]), FiniteControls([[0.0]]))
    g = Grid([np.arange(0.0, 6.0)])
    z = value_iteration(P, g, initial=0.0, eps=1e-9, max_iter=100, beyond_grid="zero")
    np.testing.assert_allclose(z.value, 6.0 - g.axes[0])
    c = value_iteration(P, g, initial=0.0, eps=1e-9, max_iter=100, beyond_grid="clamp")
    assert not c.success


def test_gain_limit_predicts_divergence():
    """x' = x + 1/2 on the integer grid: A_pi = (I + S) / 2 has the eigenvalue 1/2, so Jacobi VI converges iff
    k < 2 / (1 - 1/2) = 4 (the discrete effect of Section 2.3.2). Check the prediction and both sides of it."""
    from dcoc.dp import jacobi_gain_limit

    P = Problem(lambda x, u: x + 0.5, Box([0.0], [4.0]), FiniteControls([[0.0]]))
    g = Grid([np.arange(0.0, 5.0)])  # a short chain: long ones add non-normal transients (see above)
    ref = value_iteration(P, g, initial="exit-sets", eps=1e-10, max_iter=10000)
    k_max, lam = jacobi_gain_limit(P, g, ref.values)
    assert k_max == pytest.approx(4.0)
    assert np.allclose(lam.real, 0.5)
    ok = value_iteration(P, g, gain=3.6, initial="exit-sets", eps=1e-8, max_iter=100000)
    assert ok.success
    np.testing.assert_allclose(ok.values, ref.values, atol=1e-6)
    bad = value_iteration(P, g, gain=4.4, initial="exit-sets", eps=1e-8, max_iter=5000)
    assert bad.status == "diverged"
