"""GEO N-S station keeping (Section 2.6.3.2, Appendix C) and the exact resource-level base-trajectory pass."""

import numpy as np
import pytest

from dcoc import Problem
from dcoc.dp.base_trajectory import base_trajectory_vi
from dcoc.grid import Grid, gd
from dcoc.models.geo_ns import STEPS, GeoNSModel
from dcoc.models.geo_perturbations import J2, MU_E, R0, R_E, SRPSpacecraft, nominal_orbit, perturbations, \
    sun_moon_positions
from dcoc.sets import Box, FiniteControls


@pytest.fixture(scope="module")
def model():
    return GeoNSModel(horizon=12_000)


def test_perturbation_orders_of_magnitude():
    """Luni-solar gravity and J2 of order 1e-5 m/s^2, SRP of order 1e-7 m/s^2 at GEO (issue 6, item 4)."""
    p = perturbations(np.arange(0.0, 86400.0, 900.0))
    for key in ("moon", "sun", "j2"):
        mag = np.linalg.norm(p[key], axis=1)
        assert 1e-6 < mag.max() < 1e-4, key
    srp = np.linalg.norm(p["srp"], axis=1)
    assert 1e-8 < srp.max() < 1e-6
    np.testing.assert_allclose(srp, SRPSpacecraft().magnitude)  # |(C.10)| = C_srp S (1 + c) / (2 m)


def test_j2_on_the_equator_is_the_closed_form():
    """For r . k = 0, (C.11) reduces to -3 mu J2 R_E^2 / (2 r^4) along r: radial, no out-of-plane part."""
    t = np.linspace(0.0, 86400.0, 7)
    r = nominal_orbit(t)
    a = perturbations(t)["j2"]
    expect = -1.5 * MU_E * J2 * R_E**2 / R0**4 * r / R0
    np.testing.assert_allclose(a, expect, rtol=1e-12, atol=1e-20)
    assert np.all(a[:, 2] == 0.0)


def test_sun_and_moon_against_almanac_values():
    """Sun on 3 September 2015: distance ~1.509e11 m, declination ~ +7 deg (Cooper's formula gives 7.0 deg);
    Moon: distance within the orbit's perigee/apogee range."""
    sun, moon = sun_moon_positions(np.array([0.0]))
    ds = np.linalg.norm(sun[0])
    assert abs(ds - 1.509e11) / 1.509e11 < 0.005
    dec = np.degrees(np.arcsin(sun[0, 2] / ds))
    assert 6.0 < dec < 8.5
    assert 3.56e8 < np.linalg.norm(moon[0]) < 4.07e8


def test_decision_step_is_100_fine_steps(model):
    rng = np.random.default_rng(0)
    for _ in range(4):
        x = np.array([rng.uniform(-7e3, 7e3), rng.uniform(-0.6, 0.6), 5.0, float(100 * rng.integers(0, 100))])
        u = rng.choice([-5e-5, 0.0, 5e-5])
        y = x.copy()
        for _ in range(STEPS):
            y = model.fine_step(y, u)
        z = model.decision_step(x[None], np.array([[u]]))[0]
        np.testing.assert_allclose(z, y, rtol=1e-10, atol=1e-9)


def test_bad_perturbation_table_is_refused():
    with pytest.raises(ValueError, match="a_p must have shape"):
        GeoNSModel(horizon=1000, a_p=np.zeros(5))
    with pytest.raises(ValueError, match="horizon"):
        GeoNSModel(horizon=0)


def _small_grid(model, fuel_levels=3):
    return Grid([gd(-7400.0, 7400.0, 7), gd(-0.65, 0.65, 7), np.arange(float(fuel_levels)),
                 gd(0.0, float(model.horizon), 9)])


def test_staged_pass_equals_iterated_base_trajectory_vi(model):
    """One exact pass per fuel level (compiled and NumPy forms) = Algorithm 2.3 iterated to convergence."""
    problem = model.problem()
    grid = _small_grid(model)
    ref = base_trajectory_vi(problem, grid, eps=1e-9, max_iter=50)
    staged = base_trajectory_vi(problem, grid, stage_axis=2)
    assert staged.info["compiled"]
    numpy_problem = Problem(problem.dynamics, problem.G, problem.U, name="geo-ns numpy")
    lock = base_trajectory_vi(numpy_problem, grid, stage_axis=2)
    assert not lock.info["compiled"]
    assert ref.iterations <= grid.shape[2] + 1  # exact fuel levels: converges in levels + 1 sweeps
    np.testing.assert_allclose(staged.values, ref.values, atol=1e-5)  # the stored path keeps float32 fractions
    np.testing.assert_allclose(lock.values, staged.values, atol=1e-9)
    assert staged.values.max() > 1.0


def test_stage_axis_refuses_a_level_that_is_not_exact():
    f = (lambda x, u: np.stack([x[..., 0] + 0.1 + u[..., 0], x[..., 1] - 0.5 * np.abs(u[..., 0])], axis=-1))
    problem = Problem(f, Box([0.0, 0.0], [1.0, 2.0]), FiniteControls([[-0.1], [0.0], [0.1]]))
    grid = Grid([gd(0.0, 1.0, 11), np.arange(3.0)])
    with pytest.raises(ValueError, match="does not lower state 1 by a whole grid level"):
        base_trajectory_vi(problem, grid, stage_axis=1)
    g = (lambda x, u: np.stack([x[..., 0] + 0.1, x[..., 1] - 0.1], axis=-1))
    with pytest.raises(ValueError, match="base control changes state 1"):
        base_trajectory_vi(Problem(g, problem.G, problem.U), grid, stage_axis=1)
    with pytest.raises(ValueError, match="stage_axis must be a state index"):
        base_trajectory_vi(problem, grid, stage_axis=5)
