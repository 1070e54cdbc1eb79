"""Nonlinear DCOC by mathematical programming (Section 3.2.2) and the attitude model of Appendix D: the CasADi
and NumPy evaluations of one model code, the linearization against finite differences and against (3.48)-(3.49),
MINLP (3.16) against brute-force enumeration, the events of the continuous-time plant against closed forms."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("casadi")

from dcoc import Box  # noqa: E402
from dcoc.closed_loop import run_closed_loop  # noqa: E402
from dcoc.mathprog.nonlinear import nlp_iter, solve_nonlinear  # noqa: E402
from dcoc.mathprog.nonlinear_model import NonlinearDCOC, linearize  # noqa: E402
from dcoc.models.attitude_rw import ReactionWheelSpacecraft, attitude_rw, attitude_rw_models  # noqa: E402
from dcoc.sampled import sampled_plant  # noqa: E402
from dcoc.symbolic import NUMPY  # noqa: E402


def _random_states(sc, rng, k=5):
    X = np.zeros((k, sc.n))
    X[:, :3] = rng.uniform(-0.3, 0.3, (k, 3))
    X[:, 3:6] = rng.uniform(-1e-2, 1e-2, (k, 3))
    X[:, 6:] = rng.uniform(10, 250, (k, sc.p))
    return X, rng.uniform(-4, 4, (k, sc.p))


@pytest.mark.parametrize("p", [1, 2, 3])
def test_casadi_and_numpy_evaluations_of_the_model_agree(p):
    sc, model, _ = attitude_rw_models(p)
    F = model.casadi_function()
    X, U = _random_states(sc, np.random.default_rng(p))
    for x, u in zip(X, U):
        np.testing.assert_allclose(np.array(F(x, u, np.zeros(0))).ravel(), model.step(x, u, 0), rtol=1e-13,
                                   atol=1e-16)


@pytest.mark.parametrize("p", [1, 3])
def test_jacobians_equal_central_finite_differences(p):
    sc, model, _ = attitude_rw_models(p)
    X, U = _random_states(sc, np.random.default_rng(10 + p), k=3)
    for x, u in zip(X, U):
        A, B = model.jacobians(x, u)
        for j in range(sc.n):
            h = 1e-6 * max(1.0, abs(x[j]))
            e = np.zeros(sc.n)
            e[j] = h
            fd = (model.step(x + e, u, 0) - model.step(x - e, u, 0)) / (2 * h)
            np.testing.assert_allclose(A[:, j], fd, rtol=1e-5, atol=1e-9)
        for j in range(sc.p):
            e = np.zeros(sc.p)
            e[j] = 1e-4
            fd = (model.step(x, u + e, 0) - model.step(x, u - e, 0)) / 2e-4
            np.testing.assert_allclose(B[:, j], fd, rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("p", [1, 2, 3])
def test_linear_model_has_the_structure_of_3_48_and_3_49(p):
    sc, _, linear = attitude_rw_models(p)
    A, B, d = linear._A(0), linear._B(0), linear._d(0)
    dt, Ji, W = sc.dt, sc.Jbar_inv, sc.W
    np.testing.assert_allclose(A[:3, :3], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(A[:3, 3:6], dt * np.eye(3), atol=1e-15)
    h = sc.Jw * W @ np.asarray(sc.reference()[6:])
    S = np.array([[0, -h[2], h[1]], [h[2], 0, -h[0]], [-h[1], h[0], 0]])
    np.testing.assert_allclose(A[3:6, 3:6], np.eye(3) + dt * Ji @ S, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(A[6:, :], np.hstack([np.zeros((p, 6)), np.eye(p)]), atol=1e-15)
    np.testing.assert_allclose(B[3:6], -dt * Ji @ (sc.Jw * W), rtol=1e-12)
    np.testing.assert_allclose(B[6:], dt * np.eye(p), atol=1e-15)
    np.testing.assert_allclose(d[3:6], dt * Ji @ sc.srp_torque(np.zeros(3)), rtol=1e-12)
    # T (the SRP block) by finite differences of the torque, as (3.49) says it was obtained
    T = np.stack([(sc.srp_torque(1e-6 * e) - sc.srp_torque(-1e-6 * e)) / 2e-6 for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(A[3:6, :3], dt * Ji @ T, rtol=1e-5, atol=1e-16)


def test_srp_torque_with_the_sun_on_one_axis_is_one_lit_panel():
    sc = ReactionWheelSpacecraft(W=np.ones((3, 1)) / np.sqrt(3), sun_I=np.array([1.0, 0.0, 0.0]))
    beta = 4 * 0.2 / 9
    force = -sc.kappa * (2.5 * 5.0) * (1 + beta) * np.array([1.0, 0.0, 0.0])
    arm = np.array([1.0, 0.0, 0.0]) - np.array([0.0, 0.5, 0.0])
    np.testing.assert_allclose(sc.srp_torque(np.zeros(3)), np.cross(arm, force), rtol=1e-14)
    assert sc.kappa == pytest.approx(1367 / (299_792_458 * 0.99 ** 2))


@given(st.lists(st.floats(-10, 10), min_size=6, max_size=6))
@settings(max_examples=30, deadline=None)
def test_symbolic_cross_and_dot_match_numpy(v):
    a, b = np.array(v[:3]), np.array(v[3:])
    np.testing.assert_allclose(NUMPY.cross(a, b), np.cross(a, b), atol=1e-12)
    assert NUMPY.dot(a, b) == pytest.approx(float(a @ b), abs=1e-12)


def _drift_model(integer=True):
    """x1' = x1 + 0.2 sin(x2) + 0.3, x2' = x2 + 0.4 u - 0.2 x1^2; G = [-1, 1]^2, U = {-1, 0, 1} (integer): x1 grows
    by at least 0.13 a step, so every sequence leaves G."""
    def f(x, u, theta, ops):
        return ops.vector([x[0] + 0.2 * ops.sin(x[1]) + 0.3, x[1] + 0.4 * u[0] - 0.2 * x[0] * x[0]])
    return NonlinearDCOC(f, 2, 1, Box([-1.0, -1.0], [1.0, 1.0]), Box([-1.0], [1.0]), integer_controls=integer,
                         name="drift")


def _brute_force(model, x0, N):
    best = 0
    for seq in itertools.product((-1.0, 0.0, 1.0), repeat=N):
        best = max(best, model.exit_time(x0, np.array(seq)[:, None], max_steps=N + 1))
    return best


def test_minlp_equals_brute_force_and_the_nlp_stays_below():
    model = _drift_model()
    x0 = np.array([-0.3, 0.5])
    N = 8
    opt = _brute_force(model, x0, N)
    assert 2 < opt <= N  # the optimum exits inside the horizon, so the MINLP sees it
    minlp = solve_nonlinear(model, x0, N, 1, "minlp", big_m=50.0, time_limit=120)
    assert minlp.status == "optimal"
    assert np.all(np.isin(minlp.controls, (-1.0, 0.0, 1.0)))
    assert minlp.exit_time == opt
    assert minlp.tau_program == opt
    relaxed = _drift_model(integer=False)
    nlp = solve_nonlinear(relaxed, x0, N, 1, "nlp")
    assert nlp.status == "optimal"
    assert 1 <= nlp.exit_time  # a continuous-control sequence: its exit time is simulated, not the program's
    assert nlp.exit_time == relaxed.exit_time(x0, nlp.controls)


def test_nlp_iter_on_one_wheel_grows_the_horizon_and_simulates_its_exit():
    sc, model, linear = attitude_rw_models(1)
    res = nlp_iter(model, sc.x0(), linear, 25)
    assert res.status == "optimal"
    assert res.exit_time == model.exit_time(sc.x0(), res.controls)
    assert res.exit_time >= res.lp.exit_time - 1  # at least what the LP sequence promised on the linear model
    assert [h["program"] for h in res.history][-1] == "nlp"
    assert np.all(np.abs(res.controls) <= 4.0 + 1e-9)


def test_infeasible_program_is_reported_not_answered():
    model = _drift_model(integer=False)
    x0 = np.array([-0.3, 0.5])
    res = solve_nonlinear(model, x0, 40, 40, "nlp")  # held in G for 40 steps: impossible under the drift
    assert res.status in ("infeasible", "error")
    assert "NLP solver" in res.message
    assert res.controls.size == 0 and res.exit_time == 0


def test_bad_models_and_arguments_give_clear_errors():
    G, U = Box([-1.0], [1.0]), Box([-1.0], [1.0])
    with pytest.raises(TypeError, match="f must be a callable"):
        NonlinearDCOC(None, 1, 1, G, U)
    with pytest.raises(ValueError, match=r"shape \(1,\)"):
        NonlinearDCOC(lambda x, u, th, ops: ops.vector([x[0], x[0]]), 1, 1, G, U)
    nan = NonlinearDCOC(lambda x, u, th, ops: ops.vector([x[0] * np.nan if ops is NUMPY and u[0] > 0 else x[0]]),
                        1, 1, G, U)
    with pytest.raises(FloatingPointError, match="non-finite"):
        nan.step(np.zeros(1), np.ones(1), 0)
    model = _drift_model()
    with pytest.raises(ValueError, match="not in G"):
        solve_nonlinear(model, np.array([2.0, 0.0]), 5)
    with pytest.raises(ValueError, match="kind"):
        solve_nonlinear(model, np.zeros(2), 5, kind="qp")
    with pytest.raises(ValueError, match="tau_lb"):
        solve_nonlinear(model, np.zeros(2), 5, tau_lb=6)
    with pytest.raises(TypeError, match="NonlinearDCOC"):
        solve_nonlinear(object(), np.zeros(2), 5)
    with pytest.raises(ValueError, match="p \\(the number of wheels\\)"):
        attitude_rw(4)


def test_linearize_is_exact_at_the_reference_and_tracks_a_reference_trajectory():
    model = _drift_model(integer=False)
    lin = linearize(model, np.array([0.2, -0.1]), np.array([0.5]))
    x, u = np.array([0.2, -0.1]), np.array([0.5])
    np.testing.assert_allclose(lin.step(x, u, 0), model.step(x, u, 0), rtol=1e-14)
    ref = lambda t: np.array([0.1 * t, 0.0])  # noqa: E731
    tv = linearize(model, ref)
    for t in (0, 3):
        np.testing.assert_allclose(tv.step(ref(t), np.zeros(1), t), model.step(ref(t), np.zeros(1), t), rtol=1e-14)


def test_continuous_plant_event_finds_the_crossing_between_samples():
    # x' = 1 from x = 0, G = {x <= 0.55}, samples every 0.2: the crossing is at t = 0.55, not at a sample
    plant = sampled_plant(lambda t, y, u: np.ones(1), 0.2, 1, 1, G=(np.ones((1, 1)), np.array([0.55])),
                          in_G=lambda x, k: x[0] <= 0.55 + 1e-9)
    ctl = lambda X, t: np.zeros((len(np.atleast_2d(X)), 1))  # noqa: E731
    *_, runs, _ = run_closed_loop(plant, ctl, np.zeros((1, 1)), max_steps=20)
    tr = runs[0]
    assert tr.exit_time == 3
    assert plant.exit_time(tr.states[-1], tr.exit_time) == pytest.approx(0.55, abs=1e-9)
    with pytest.raises(ValueError, match="G: C must"):
        sampled_plant(lambda t, y, u: y, 0.1, 2, 1, G=(np.ones((1, 3)), np.ones(1)))


def test_continuous_attitude_plant_approaches_the_euler_model_with_fine_steps():
    sc = attitude_rw(2)
    x, u = sc.x0(), np.array([0.5, -0.3])
    plant = sampled_plant(lambda t, y, uu: sc.rhs(y, uu), 2.0, sc.n, sc.p, rtol=1e-12, atol=1e-15)
    exact = plant.step(x, u, 0)
    errors = []
    for k in (10, 100, 1000):
        fine = ReactionWheelSpacecraft(W=sc.W, dt=2.0 / k)
        y = x.copy()
        for _ in range(k):
            y = fine.step(y, u)
        errors.append(np.max(np.abs(y - exact)[:6] / np.maximum(np.abs(exact[:6]), 1e-8)))
    assert errors[0] / errors[1] > 8 and errors[1] / errors[2] > 8  # Euler's first order: error ~ dt / k
    assert errors[2] < 2e-4
    np.testing.assert_allclose(exact[6:], x[6:] + 2.0 * u, rtol=1e-12)  # nu' = u exactly


def test_pulse_hold_delivers_the_impulse_of_3_39():
    # y' = u: over one interval the state changes by the impulse, for any split of the pulse
    level = np.array([0.1, 0.1, 0.1])
    plant = sampled_plant(lambda t, y, u: u, 500.0, 3, 3, hold="pulse", pulse_level=level)
    u = np.array([0.03, -0.1, 0.0])
    np.testing.assert_allclose(plant.step(np.zeros(3), u, 0), u * 500.0, rtol=1e-12, atol=1e-12)
    # y'' = u: the pulse acts early in the interval, so the position gains more than under a zero-order hold
    pos = sampled_plant(lambda t, y, u: np.array([y[1], u[0]]), 10.0, 2, 1, hold="pulse", pulse_level=1.0)
    y = pos.step(np.zeros(2), np.array([0.5]), 0)  # on for 5 s at level 1: v = 5, x = 12.5 + 5 * 5
    np.testing.assert_allclose(y, [37.5, 5.0], rtol=1e-10)
    with pytest.raises(ValueError, match="pulse_level"):
        sampled_plant(lambda t, y, u: u, 1.0, 1, 1, hold="pulse")
    with pytest.raises(ValueError, match="exceeds pulse_level"):
        pos.step(np.zeros(2), np.array([2.0]), 0)


@pytest.fixture(scope="module")
def geo():
    pytest.importorskip("astropy")
    from dcoc.models.geo_station import GeoStation, geo_station_models

    station = GeoStation()
    model, linear = geo_station_models(station, 50)
    return station, model, linear


def test_geo_perturbation_equals_the_batched_appendix_c_code(geo):
    from dcoc.models.geo_perturbations import N0_ORBIT, R0, perturbations

    station, _, _ = geo
    rng = np.random.default_rng(3)
    for t in (0.0, 7.3e4, 2.1e5):
        r = rng.uniform(-7000, 7000, 3)
        c, s = np.cos(N0_ORBIT * t), np.sin(N0_ORBIT * t)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])  # Hill -> ECI
        ref = perturbations(np.array([t]), (R @ (np.array([R0, 0, 0]) + r))[None])["total"][0]
        np.testing.assert_allclose(station.perturbation(r, station.parameters(t)[0]), R.T @ ref, rtol=1e-9)


def test_geo_casadi_model_equals_numpy_and_the_linear_model_is_3_36_3_37(geo):
    from dcoc.models.geo_perturbations import N0_ORBIT

    station, model, linear = geo
    F = model.casadi_function()
    rng = np.random.default_rng(4)
    for t in (0, 7, 30):
        x = np.concatenate([rng.uniform(-7000, 7000, 3), rng.uniform(-1, 1, 3), [0.3]])
        u = rng.uniform(-0.1, 0.1, 3)
        y = np.array(F(x, u, model.parameters(t))).ravel() + station.B_abs @ np.abs(u)
        np.testing.assert_allclose(y, model.step(x, u, t), rtol=1e-13, atol=1e-9)
        np.testing.assert_allclose(model.step(x, u, t), station.step(x, u, model.parameters(t)), rtol=1e-14)
    dt, n0, m = 500.0, N0_ORBIT, 4000.0
    A = np.eye(7)
    A[0, 3] = A[1, 4] = A[2, 5] = dt
    A[3, 0], A[3, 4], A[4, 3], A[5, 2] = 3 * n0 ** 2 * dt, 2 * n0 * dt, -2 * n0 * dt, -n0 ** 2 * dt
    np.testing.assert_allclose(linear._A(0), A, rtol=1e-6, atol=1e-9)  # perturbation gradients ~1e-10
    B = np.zeros((7, 3))
    B[3:6] = dt / m * np.eye(3)
    np.testing.assert_allclose(linear._B(0), B, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(linear._Babs(0)[6], np.full(3, dt / m))
    for t in (0, 11):  # d_t = dt [0, d_p at the reference orbit, 0]
        d = np.zeros(7)
        d[3:6] = dt * np.array(station.perturbation(np.zeros(3), model.parameters(t)))
        np.testing.assert_allclose(linear._d(t), d, rtol=1e-9, atol=1e-12)


def test_quadratic_mpc_is_the_finite_horizon_lqr_and_keeps_no_history():
    """do-mpc's quadratic-cost MPC on a linear model with G and U too wide to bind: its first control is the
    finite-horizon LQR feedback of the backward Riccati recursion (terminal weight Q), at every step of a closed
    loop; do-mpc's per-step history is not kept (it grows by whole-array copies)."""
    pytest.importorskip("do_mpc")
    from dcoc.mpc.quadratic import QuadraticMPCController

    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])

    def f(x, u, theta, ops):
        return ops.vector([x[0] + 0.1 * x[1] + 0.005 * u[0], x[1] + 0.1 * u[0]])

    model = NonlinearDCOC(f, 2, 1, Box([-1e3, -1e3], [1e3, 1e3]), Box([-1e3], [1e3]), name="double integrator")
    Q, R, H = np.diag([1.0, 0.5]), np.array([[0.2]]), 12
    P = Q.copy()
    for _ in range(H):  # P_k = Q + A'P A - A'P B (R + B'P B)^-1 B'P A, K = (R + B'P B)^-1 B'P A after H steps
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ A - A.T @ P @ B @ K
    ctl = QuadraticMPCController(model, Q, R, H, dt=0.1, ipopt_options={"ipopt.tol": 1e-12})
    x = np.array([0.8, -0.3])
    for t in range(6):
        u = ctl.control(x, t)
        np.testing.assert_allclose(u, -K @ x, rtol=1e-6, atol=1e-9)
        assert ctl._mpc.data._u.shape[0] == 0  # no history
        x = A @ x + B @ u
    assert ctl.solve_failures == 0
    with pytest.raises(ValueError, match=r"Q must be \(2, 2\)"):
        QuadraticMPCController(model, np.eye(3), R, H)
