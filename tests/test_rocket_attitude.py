"""Spacecraft attitude control during a burn (Section 2.6.4, Appendix A): the model against independent
computations, and the staged base-trajectory pass on it against the stored one."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcoc.dp.base_trajectory import base_trajectory_vi
from dcoc.interpolation import ValueFunction
from dcoc.kernels import get_backend
from dcoc.policy import GreedyPolicy
from dcoc.grid import Grid, gd
from dcoc.models.rocket_attitude import (DT, M_PROP0, THETA_LIMIT, RocketAttitudeModel, RocketParameters,
                                         mass_properties)

from backend_wrappers import WithoutCellMaxima


@pytest.fixture(scope="module")
def model():
    return RocketAttitudeModel()


def test_printed_parameters_follow_from_the_engine():
    p = RocketParameters()
    assert p.m_B0 == 13117.0
    M1, M2, f1, f2 = p.disturbances
    assert abs(M1 - 66.7) < 0.05 and abs(M2 - 58.2) < 0.05 and abs(f1 + 58.2) < 0.05 and f2 == 0.0  # (2.86)-(2.87)
    assert abs(p.c_m - 2.0 / 312 / 9.81 / 2.86) < 1e-7  # c_m = 2 / Isp / g / 2.86 m


def test_rates_of_the_mass_properties_are_their_derivatives():
    """v3 (A.20) = d r3/dt (A.19) and dJ_T/dt = d J_T/dt (A.23), by central differences; J_R (A.22) falls at the
    constant rate (A.24)."""
    t = np.linspace(1.0, 199.0, 9)
    h = 1e-3
    lo, mid, hi = mass_properties(t - h), mass_properties(t), mass_properties(t + h)
    np.testing.assert_allclose(mid["v3"], (hi["r3"] - lo["r3"]) / (2 * h), rtol=1e-6)
    np.testing.assert_allclose(mid["Jdot_T"], (hi["J_T"] - lo["J_T"]) / (2 * h), rtol=1e-6)
    np.testing.assert_allclose((hi["J_R"] - lo["J_R"]) / (2 * h), -0.8**2 / 2 * (5.8 + 4.83), rtol=1e-8)
    assert np.all(mid["J_T"] - mid["r3"] ** 2 * mid["m_B"] > 0)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=6, max_size=6))
def test_kinematics_are_the_stereographic_projection_of_a_rotating_axis(v):
    """theta of (2.81) along a3' = -omega x a3 (an inertial axis seen from the rotating body) has the rates
    (2.82)-(2.83); omega3 = 0 in the model, so the check uses omega3 = 0 too."""
    a3 = np.array(v[:3]) + np.array([0.0, 0.0, 2.0])
    a3 /= np.linalg.norm(a3)
    omega = np.array([v[3], v[4], 0.0]) * 0.01
    a, b, c = a3
    th1, th2 = b / (1 + c), -a / (1 + c)
    da, db, dc = -np.cross(omega, a3)
    exact1 = db / (1 + c) - b * dc / (1 + c) ** 2
    exact2 = -da / (1 + c) + a * dc / (1 + c) ** 2
    r = RocketAttitudeModel().rates(np.array([omega[0], omega[1], th1, th2, 1.0, 10.0]), np.zeros(2))
    np.testing.assert_allclose(r[2:4], [exact1, exact2], rtol=1e-9, atol=1e-15)


def test_compiled_step_equals_the_numpy_step(model):
    rng = np.random.default_rng(1)
    step = model.jit_step()
    out = np.empty(6)
    for _ in range(20):
        x = np.array([*rng.normal(0, 0.01, 2), *rng.uniform(-0.004, 0.004, 2), rng.uniform(0, 15), rng.uniform(0, 200)])
        u = rng.choice([-1401.0, 0.0, 1401.0], 2)
        step(x, u, 0, out)
        np.testing.assert_allclose(out, model.step(x, u), rtol=1e-12, atol=1e-15)


def test_one_thruster_pair_step_uses_one_propellant_level(model):
    level = M_PROP0 / 159
    y = model.step(np.array([0, 0, 0, 0, 10 * level, 0.0]), np.array([1401.0, -1401.0]))
    assert abs(y[4] - 8 * level) < 1e-12


def test_bad_parameters_are_refused():
    with pytest.raises(TypeError, match="unknown rocket parameter 'thrust'"):
        RocketParameters(thrust=1.0)
    with pytest.raises(ValueError, match="scale must be finite"):
        RocketParameters(scale=np.inf)


def test_staged_pass_equals_iterated_base_trajectory_vi(model):
    problem = model.problem()
    w = np.radians(0.86)
    grid = Grid([gd(-w, w, 3), gd(-w, w, 3), gd(-THETA_LIMIT, THETA_LIMIT, 3), gd(-THETA_LIMIT, THETA_LIMIT, 3),
                 np.arange(4) * M_PROP0 / 159, gd(0.0, 30 * DT, 3)])
    ref = base_trajectory_vi(problem, grid, eps=1e-9, max_iter=20)
    staged = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=100)
    assert staged.info["compiled"] and ref.status == "converged"
    np.testing.assert_allclose(staged.values, ref.values, atol=1e-4)  # float32 fractions in the stored path
    assert staged.values.max() > 5


def test_float32_values_differ_from_float64_by_rounding_only(model):
    """values='float32': every stored value is rounded to 24 bits and interpolation weights sum to 1, so after L
    levels the values differ by at most L * 2^-24 * max V (in steps) from the float64 pass; the greedy runs from
    x0 are the same here. Refused without stage_axis."""
    from dcoc.models.rocket_attitude import X0, rocket_grid
    from dcoc.simulation import simulate

    problem = model.problem()
    grid = rocket_grid(5, 5, 160, 4)
    a = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=700)
    b = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=700, values="float32")
    assert a.values.dtype == np.float64 and b.values.dtype == np.float32
    gap = np.max(np.abs(a.values - b.values.astype(np.float64)))
    assert 0 < gap <= 160 * 2.0**-24 * a.values.max()
    ra, rb = (simulate(problem, r.policy(), X0, 700) for r in (a, b))
    assert ra.exit_time == rb.exit_time and np.array_equal(ra.controls, rb.controls, equal_nan=True)
    # the value function and the policy read the float32 array itself (a float64 copy of the dense grid's values
    # would need 22 GiB) and interpolate as the float64 copy would
    vf = b.value_function()
    assert vf.values.dtype == np.float32 and np.shares_memory(vf.values, b.values)
    assert np.shares_memory(b.policy().value_function.values, b.values)
    copy = ValueFunction(grid, b.values.astype(np.float64), problem.G)
    np.testing.assert_array_equal(vf(ra.states[:-1]), copy(ra.states[:-1]))
    rc = simulate(problem, GreedyPolicy(problem, copy), X0, 700)
    assert rc.exit_time == rb.exit_time and np.array_equal(rc.controls, rb.controls, equal_nan=True)
    with pytest.raises(ValueError, match="values='float32' needs stage_axis"):
        base_trajectory_vi(problem, grid, values="float32")
    with pytest.raises(ValueError, match="values"):
        base_trajectory_vi(problem, grid, stage_axis=4, values="float16")


def test_the_A12_reading_is_the_general_equation_A12():
    """Solve (A.12) for the angular acceleration numerically (mdot_B = d m_B / dt, r = r_c/z = (0, 0, r3)) and
    compare with the rates of reading='A.12'; the printed reading differs exactly in the two noted terms."""
    p = RocketParameters(reading="A.12")
    model = RocketAttitudeModel(p)
    t = 73.2
    mp = mass_properties(np.array([t]), p)
    r = np.array([0.0, 0.0, mp["r3"][0]])
    v = np.array([0.0, 0.0, mp["v3"][0]])
    mB, dmB = mp["m_B"][0], -(p.mdot_ox + p.mdot_f)
    J = np.diag([mp["J_T"][0], mp["J_T"][0], mp["J_R"][0]])
    Jdot = np.diag([mp["Jdot_T"][0], mp["Jdot_T"][0], -p.r_E**2 / 2 * (p.mdot_ox + p.mdot_f)])
    M1, M2, f1, f2 = p.disturbances
    f = np.array([f1, f2, p.F_t * np.cos(p.beta)])
    omega = np.array([0.004, -0.007, 0.0])
    u = np.array([1401.0, 0.0])
    M = np.array([M1 + u[0], M2 + u[1], 0.0])

    def residual(alpha):
        inner = (mB * (2 * np.cross(omega, v) + np.cross(alpha, r) + np.cross(omega, np.cross(omega, r)))
                 + dmB * (v + np.cross(omega, r)) - f)
        return Jdot @ omega + J @ alpha + np.cross(omega, J @ omega) - np.cross(r, inner) - M

    r0 = residual(np.zeros(3))
    A = np.column_stack([residual(e) - r0 for e in np.eye(3)])
    alpha = np.linalg.solve(A, -r0)
    x = np.array([omega[0], omega[1], 0.001, -0.002, 5.0, t])
    np.testing.assert_allclose(model.rates(x, u)[:2], alpha[:2], rtol=1e-9)
    printed = RocketAttitudeModel(RocketParameters()).rates(x, u)[:2]
    assert np.all(np.abs(printed - alpha[:2]) > 1e-6)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_shared_successors_equal_the_per_level_simulation(model, backend):
    """shared_successors=True (the base trajectories and switches of one level stored once: attitude and time do
    not depend on the propellant) against the pass that simulates them again at every level: the same values up to
    the float32 fractions the shared form stores (switches land one and two levels lower, so both rows of the
    lower levels' window are read); the same longest base trajectory; the values interpolate real ones, so the
    gap is not zero. The NumPy and the compiled forms of the shared level give the same values to rounding."""
    from dcoc.models.rocket_attitude import rocket_grid

    problem = model.problem()
    grid = rocket_grid(5, 3, 160, 4)
    exact = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=700, shared_successors=False)
    shared = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=700, shared_successors=True, backend=backend)
    assert shared.info["shared_successors"] and not exact.info["shared_successors"]
    assert shared.info["shared_successors_bytes"] > 0
    assert shared.info["longest_base_trajectory"] == exact.info["longest_base_trajectory"]
    gap = np.max(np.abs(shared.values - exact.values))
    assert 0 < gap < 1e-3 and exact.values.max() > 50
    auto = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=700)
    assert not auto.info["shared_successors"] and "fewer than" in auto.info["shared_successors_reason"]
    np.testing.assert_array_equal(auto.values, exact.values)
    if hasattr(get_backend(backend), "cell_maxima"):  # the bounds (skipping successors) change no value
        unbounded = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=700, shared_successors=True,
                                       backend=WithoutCellMaxima(get_backend(backend)))
        np.testing.assert_array_equal(unbounded.values, shared.values)
