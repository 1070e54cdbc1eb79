"""Chapter 6: the closed-form LQ solution with previewed disturbance against independent computations (the
algebraic Riccati solution, numerical TPBVPs, the dt^2 law of Theorem 6.1 and the bound itself), the MPC's
principle of optimality, the sampled plant against exact discretizations, and bad input."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.linalg import expm, solve_continuous_are

from dcoc.lq import (LQProblem, average_error, error_bound, max_second_derivative, preview_matrices,
                     solve_lq_preview, solve_tpbvp_numeric)
from dcoc.mpc.lq_preview import LQPreviewMPC, first_order_hold_cost
from dcoc.closed_loop import run_closed_loop
from dcoc.sampled import sampled_plant


def random_problem(seed, n=3, m=2, stable=True):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) - (2.0 * np.eye(n) if stable else 0.0)
    B = rng.normal(size=(n, m))
    G = rng.normal(size=(n, n))
    return LQProblem(A, B, G @ G.T / n, np.eye(m) * (0.5 + rng.random()), np.diag(rng.random(n) * 5)), rng


def smooth_d(t):
    return np.array([np.sin(3.0 * t), np.cos(2.0 * t) + 0.5, t * t - t])


def test_zero_disturbance_with_S_the_are_solution_is_the_lqr_feedback():
    """With d = 0 and S = P_inf (the algebraic Riccati solution), the finite-horizon optimum is the infinite-horizon
    LQR: x(t) = expm((A - B K) t) x0 and u = -K x, K = R^-1 B' P_inf."""
    p0, rng = random_problem(1)
    P = solve_continuous_are(p0.A, p0.B, p0.Q, p0.R)
    p = LQProblem(p0.A, p0.B, p0.Q, p0.R, P)
    x0 = rng.normal(size=3)
    res = solve_lq_preview(p, x0, 2.0, None, nu=21)
    K = np.linalg.solve(p.R, p.B.T @ P)
    x_ref = np.array([expm((p.A - p.B @ K) * t) @ x0 for t in res.t])
    assert res.success
    assert np.allclose(res.x, x_ref, rtol=1e-8, atol=1e-10)
    assert np.allclose(res.u, -x_ref @ K.T, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("seed", [2, 3])
def test_zero_disturbance_equals_the_finite_horizon_riccati_solution(seed):
    p, rng = random_problem(seed)
    x0 = rng.normal(size=3)
    res = solve_lq_preview(p, x0, 1.5, None, nu=16)
    ref = solve_tpbvp_numeric(p, x0, 1.5, None, t_eval=res.t, method="riccati", rtol=1e-10, atol=1e-12)
    assert np.allclose(res.u, ref.u, rtol=1e-6, atol=1e-8)
    assert np.allclose(res.x, ref.x, rtol=1e-6, atol=1e-8)
    assert res.J == pytest.approx(ref.J, rel=1e-6)


@pytest.mark.parametrize("method", ["inverse", "general"])
def test_exactly_piecewise_linear_d_equals_the_numerical_tpbvp(method):
    p, rng = random_problem(4)
    x0 = rng.normal(size=3)
    T, nu = 2.0, 11
    tk = np.linspace(0.0, T, nu)
    Dk = rng.normal(size=(nu, 3))
    d = lambda t: np.array([np.interp(t, tk, Dk[:, i]) for i in range(3)])  # noqa: E731
    res = solve_lq_preview(p, x0, T, Dk, nu=nu, method=method)
    assert res.method == method
    for m in ("shooting", "riccati"):
        ref = solve_tpbvp_numeric(p, x0, T, d, t_eval=tk, method=m)
        scale = np.abs(ref.augmented).max()
        assert np.abs(res.augmented - ref.augmented).max() < 1e-6 * scale, m


def test_exactly_piecewise_constant_d_equals_the_numerical_tpbvp():
    p, rng = random_problem(5)
    x0 = rng.normal(size=3)
    T, nu = 2.0, 9
    tk = np.linspace(0.0, T, nu)
    Dk = rng.normal(size=(nu, 3))
    d = lambda t: Dk[min(int(t / (T / (nu - 1))), nu - 2)]  # noqa: E731
    res = solve_lq_preview(p, x0, T, Dk, nu=nu, approximation="constant")
    ref = solve_tpbvp_numeric(p, x0, T, d, t_eval=tk)
    assert np.abs(res.augmented - ref.augmented).max() < 1e-6 * np.abs(ref.augmented).max()


@pytest.mark.parametrize("seed", [6, 7, 8])
def test_the_error_shrinks_as_dt_squared(seed):
    """Theorem 6.1: e_avrg = O(dt^2) for a smooth d; the piecewise-constant approximation only O(dt)."""
    p, rng = random_problem(seed)
    x0 = rng.normal(size=3)
    T = 2.0
    errs, errs_c = [], []
    for nu in (11, 21, 41):
        ref = solve_tpbvp_numeric(p, x0, T, smooth_d, t_eval=np.linspace(0, T, nu))
        errs.append(average_error(ref, solve_lq_preview(p, x0, T, smooth_d, nu=nu)))
        errs_c.append(average_error(ref, solve_lq_preview(p, x0, T, smooth_d, nu=nu, approximation="constant")))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 3.5) & (ratios < 4.5)), ratios
    ratios_c = np.array(errs_c[:-1]) / np.array(errs_c[1:])
    assert np.all((ratios_c > 1.6) & (ratios_c < 2.4)), ratios_c


def test_the_bound_of_theorem_6_1_holds():
    p, rng = random_problem(9)
    x0 = rng.normal(size=3)
    T, nu = 1.0, 11
    res = solve_lq_preview(p, x0, T, smooth_d, nu=nu)
    ref = solve_tpbvp_numeric(p, x0, T, smooth_d, t_eval=res.t)
    err = np.linalg.norm(ref.augmented - res.augmented, axis=1)
    d2 = max_second_derivative(smooth_d, T, h=1e-3)
    s = np.linspace(0.0, T, 100001)
    exact_d2 = np.sqrt(81 * np.sin(3 * s)**2 + 16 * np.cos(2 * s)**2 + 4).max()  # d'' = [-9 sin 3t, -4 cos 2t, 2]
    assert d2 == pytest.approx(exact_d2, rel=1e-4)
    bound = error_bound(p, T, T / (nu - 1), d2, res.t)
    assert np.all(err <= bound)
    assert np.all(error_bound(p, T, T / (nu - 1) / 2, d2, res.t) == pytest.approx(bound / 4, rel=1e-12))


def test_singular_hamiltonian_needs_the_general_case():
    """A double integrator with Q = 0 has A~ singular (Section 6.2.2): 'inverse' is refused, 'auto' takes the
    general construction, which matches the numerical TPBVP."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    p = LQProblem(A, np.array([[0.0], [1.0]]), np.zeros((2, 2)), np.eye(1), np.eye(2) * 10)
    assert np.linalg.matrix_rank(p.hamiltonian) < 4
    with pytest.raises(ValueError, match="invertible"):
        preview_matrices(p, 1.0, nu=5, method="inverse")
    tk = np.linspace(0.0, 3.0, 7)
    Dk = np.c_[np.zeros(7), np.cos(tk)]
    res = solve_lq_preview(p, [1.0, -1.0], 3.0, Dk, nu=7)
    assert res.method == "general"
    d = lambda t: np.array([0.0, np.interp(t, tk, Dk[:, 1])])  # noqa: E731
    ref = solve_tpbvp_numeric(p, [1.0, -1.0], 3.0, d, t_eval=tk)
    assert np.allclose(res.augmented, ref.augmented, rtol=1e-6, atol=1e-7)


@settings(max_examples=15, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), nu=st.integers(2, 30))
def test_inverse_and_general_agree_where_both_apply(seed, nu):
    p, rng = random_problem(seed)
    x0 = rng.normal(size=3)
    D = rng.normal(size=(nu, 3))
    a = solve_lq_preview(p, x0, 1.0, D, nu=nu, method="inverse")
    b = solve_lq_preview(p, x0, 1.0, D, nu=nu, method="general")
    assert np.allclose(a.augmented, b.augmented, rtol=1e-7, atol=1e-9)


def test_mpc_from_the_optimal_state_returns_the_optimal_controls():
    """Principle of optimality: from x(t_k) of the open-loop solution, the shrinking-horizon problem's solution is
    the tail of the same solution, so the MPC returns [u(t_k), u(t_k+1)]."""
    p, rng = random_problem(10)
    x0 = rng.normal(size=3)
    res = solve_lq_preview(p, x0, 2.0, smooth_d, nu=21)
    mpc = LQPreviewMPC(p, 2.0, smooth_d, nu=21)
    k = np.arange(20)
    out = mpc(res.x[:-1], k)
    assert np.allclose(out[:, :2], res.u[:-1], rtol=1e-7, atol=1e-9)
    assert np.allclose(out[:, 2:], res.u[1:], rtol=1e-7, atol=1e-9)
    with pytest.raises(ValueError, match="step index"):
        mpc(res.x[:1], [20])


def test_mpc_on_the_linear_plant_in_closed_loop_converges_to_the_optimal_cost():
    """On the linear model itself the receding-horizon loop with first-order hold costs what the optimum costs,
    up to the O(dt^2) errors of the hold and of the trapezoid rule: the gap shrinks four-fold as dt halves."""
    p, rng = random_problem(11)
    x0 = rng.normal(size=3)
    T = 2.0
    ref = solve_tpbvp_numeric(p, x0, T, smooth_d, t_eval=np.linspace(0, T, 4001))
    gaps = []
    for steps in (20, 40):
        plant = sampled_plant(lambda t, x, u: p.A @ x + p.B @ u + smooth_d(t), T / steps, 3, 2, hold="linear")
        mpc = LQPreviewMPC(p, T, smooth_d, nu=steps + 1)
        _, _, _, trajs, _ = run_closed_loop(plant, mpc, x0[None], max_steps=mpc.steps, time_steps=True)
        tr = trajs[0]
        assert tr.exit_time == steps and tr.step_times.size == steps
        gaps.append(abs(first_order_hold_cost(p, tr, mpc.dt) - ref.J))
    assert gaps[1] < 5e-3 * ref.J
    assert 3.0 < gaps[0] / gaps[1] < 5.0, gaps


def test_sampled_plant_zero_hold_is_the_exact_discretization():
    rng = np.random.default_rng(12)
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 2))
    dt = 0.3
    M = np.zeros((5, 5))
    M[:3, :3], M[:3, 3:] = A, B
    F = expm(M * dt)
    plant = sampled_plant(lambda t, x, u: A @ x + B @ u, dt, 3, 2)
    x, u = rng.normal(size=3), rng.normal(size=2)
    assert np.allclose(plant.step(x, u, 4), F[:3, :3] @ x + F[:3, 3:] @ u, rtol=1e-9, atol=1e-11)
    ramp = sampled_plant(lambda t, x, u: u, dt, 1, 1, hold="linear", t0=5.0)
    assert ramp.p == 2
    assert ramp.step(np.array([1.0]), np.array([2.0, 4.0]), 3)[0] == pytest.approx(1.0 + dt * 3.0, rel=1e-12)


def test_first_order_hold_cost_is_the_exact_integral():
    p, rng = random_problem(13)
    from dcoc.closed_loop import Trajectory
    U = rng.normal(size=(5, 4))
    X = rng.normal(size=(6, 3))
    ctrl = np.vstack([U, np.full(4, np.nan)])
    tr = Trajectory(t=np.arange(6), states=X, controls=ctrl, exit_time=5)
    dt = 0.2
    s = np.linspace(0, 1, 20001)
    ctrl_int = 0.0
    for a, b in zip(U[:, :2], U[:, 2:]):
        us = a + np.outer(s, b - a)
        ctrl_int += np.trapezoid(np.einsum("ki,ij,kj->k", us, p.R, us), s * dt)
    state = np.trapezoid(np.einsum("ki,ij,kj->k", X, p.Q, X), dx=dt)
    expect = 0.5 * (ctrl_int + state) + 0.5 * X[-1] @ p.S @ X[-1]
    assert first_order_hold_cost(p, tr, dt) == pytest.approx(expect, rel=1e-8)


@pytest.mark.parametrize("kw, match", [
    (dict(A=np.ones((2, 3))), "A must be a square"),
    (dict(B=np.ones((3, 1))), "B must have shape"),
    (dict(R=np.array([[0.0]])), "R must be positive definite"),
    (dict(R=np.array([[-1.0]])), "R must be positive definite"),
    (dict(Q=-np.eye(2)), "Q must be positive semidefinite"),
    (dict(S=np.array([[1.0, 2.0], [0.0, 1.0]])), "S must be symmetric"),
    (dict(S=np.array([[1.0, 0.0], [0.0, np.nan]])), "S must be finite"),
    (dict(Q=np.eye(3)), "Q must have shape"),
])
def test_bad_problems_are_refused(kw, match):
    args = dict(A=np.eye(2), B=np.ones((2, 1)), Q=np.eye(2), R=np.eye(1), S=np.eye(2))
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        LQProblem(**args)


def test_bad_solve_arguments_are_refused():
    p = LQProblem(np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(1), np.eye(2))
    with pytest.raises(ValueError, match="x0 must be a finite vector of length 2"):
        solve_lq_preview(p, [1.0], 1.0, nu=3)
    with pytest.raises(ValueError, match="exactly one of dt"):
        solve_lq_preview(p, [1.0, 0.0], 1.0)
    with pytest.raises(ValueError, match="dt must not exceed"):
        solve_lq_preview(p, [1.0, 0.0], 1.0, dt=2.0)
    with pytest.raises(ValueError, match="nu must be an integer >= 2"):
        solve_lq_preview(p, [1.0, 0.0], 1.0, nu=1)
    with pytest.raises(ValueError, match="T must be > 0"):
        solve_lq_preview(p, [1.0, 0.0], -1.0, nu=3)
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        solve_lq_preview(p, [1.0, 0.0], 1.0, np.zeros((4, 2)), nu=3)
    with pytest.raises(ValueError, match=r"d\(t\) must give 3 samples of length 2"):
        solve_lq_preview(p, [1.0, 0.0], 1.0, lambda t: np.zeros(3), nu=3)
    with pytest.raises(ValueError, match="approximation must be one of"):
        solve_lq_preview(p, [1.0, 0.0], 1.0, nu=3, approximation="cubic")
    with pytest.raises(ValueError, match="method must be one of"):
        solve_lq_preview(p, [1.0, 0.0], 1.0, nu=3, method="jordan")
    with pytest.raises(TypeError, match="problem must be a dcoc.lq.LQProblem"):
        preview_matrices("A", 1.0, nu=3)
    with pytest.raises(ValueError, match="method must be 'shooting' or 'riccati'"):
        solve_tpbvp_numeric(p, [1.0, 0.0], 1.0, method="fsolve")
    with pytest.raises(ValueError, match="t_eval must be increasing"):
        solve_tpbvp_numeric(p, [1.0, 0.0], 1.0, t_eval=[0.0, 2.0])
    with pytest.raises(ValueError, match="hold must be one of"):
        sampled_plant(lambda t, x, u: u, 1.0, 1, 1, hold="cubic")
    M = preview_matrices(p, 2.0, nu=3)
    with pytest.raises(ValueError, match="built for T = 2.0"):
        solve_lq_preview(p, [1.0, 0.0], 1.0, matrices=M)
