"""The orbit model of Section 6.4 against independent computations: the zonal accelerations as the gradient of
the zonal potential, CW as the linearization of two-body relative motion (quadratic error), the disturbance at
the node in closed form, Hill's frame round trip, Earth rotation against astropy, and pymsis always given its
space weather."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from dcoc.models import orbit as om


def zonal_potential(r):
    x, y, z = r
    rn = math.sqrt(x * x + y * y + z * z)
    s = z / rn
    P2, P3 = 0.5 * (3 * s * s - 1), 0.5 * (5 * s**3 - 3 * s)
    return -om.MU / rn * (om.J2 * (om.R_E / rn) ** 2 * P2 + om.J3 * (om.R_E / rn) ** 3 * P3)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(6600, 8000))
def test_zonal_acceleration_is_the_gradient_of_the_zonal_potential(a, b, c, rad):
    v = np.array([a, b, c])
    if np.linalg.norm(v) < 0.1:
        v = np.array([1.0, 0.2, 0.3])
    r = rad * v / np.linalg.norm(v)
    h = 1e-3
    grad = np.array([(zonal_potential(r + h * e) - zonal_potential(r - h * e)) / (2 * h) for e in np.eye(3)])
    assert np.allclose(om.zonal_acceleration(r), grad, rtol=1e-6, atol=1e-14)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(st.floats(0, 7000), st.lists(st.floats(-50, 50), min_size=6, max_size=6))
def test_hill_round_trip(t, x):
    o = om.CircularOrbit(500.0, 40.0, 20.0)
    x = np.array(x) * np.array([1, 1, 1, 1e-3, 1e-3, 1e-3])
    r, v = o.from_hill(t, x)
    assert np.allclose(o.to_hill(t, r, v), x, rtol=1e-9, atol=1e-9)
    r0, v0 = o.state(t)
    assert np.linalg.norm(r0) == pytest.approx(o.a) and abs(r0 @ v0) < 1e-6
    C = o.hill_basis(t)
    assert np.allclose(C.T @ C, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("inc, raan", [(30.0, 50.0), (-50.0, 0.0)])
def test_cw_is_the_linearization_of_two_body_relative_motion(inc, raan):
    """The nonlinear two-body motion of a nearby spacecraft, seen in Hill's frame, departs from CW by O(|dx|^2)."""
    o = om.CircularOrbit(400.0, inc, raan)
    A, _ = om.cw_matrices(o.n)
    t1 = 600.0

    def two_body(t, y):
        r = y[:3]
        return np.r_[y[3:], -om.MU * r / np.linalg.norm(r) ** 3]

    errs = []
    for scale in (1.0, 2.0):
        x0 = scale * np.array([0.5, -0.8, 0.3, 4e-4, -2e-4, 1e-4])
        sol = solve_ivp(two_body, (0, t1), np.concatenate(o.from_hill(0.0, x0)), method="DOP853", rtol=1e-12,
                        atol=1e-12)
        xh = o.to_hill(t1, sol.y[:3, -1], sol.y[3:, -1])
        lin = expm(A * t1) @ x0
        errs.append(np.linalg.norm(xh - lin))
        assert errs[-1] < 1e-3 * np.linalg.norm(lin)
    assert 3.0 < errs[1] / errs[0] < 5.0


def test_disturbance_at_the_ascending_node_in_closed_form():
    o = om.CircularOrbit(250.0, 30.0, 50.0)
    m = om.OrbitModel(o)
    d = m.disturbance(0.0)
    r = o.a
    r0, v0 = o.state(0.0)
    rho = m.atmosphere.density(0.0, r0)
    j3 = 1.5 * om.J3 * om.MU * om.R_E**3 / r**5  # the z-ECI J3 term at z = 0
    i = math.radians(30.0)
    drag = 0.5e3 * rho * (o.a * o.n) ** 2 / om.BALLISTIC
    assert d[:3] == pytest.approx([0, 0, 0])
    assert d[3] == pytest.approx(-1.5 * om.J2 * om.MU * om.R_E**2 / r**4, rel=1e-10)
    assert d[4] == pytest.approx(-drag + j3 * math.sin(i), rel=1e-10)
    assert d[5] == pytest.approx(j3 * math.cos(i), rel=1e-10)
    assert np.allclose(m.disturbance(np.array([0.0, 10.0]))[0], d)


def test_earth_rotation_angle_matches_astropy():
    Time = pytest.importorskip("astropy.time").Time
    from astropy.utils import iers

    iers.conf.auto_download = False
    gmst = Time(om.EPOCH, scale="utc").sidereal_time("mean", "greenwich").deg
    ours = math.degrees(om.Atmosphere().theta0) % 360.0
    assert abs(ours - gmst) < 0.01  # UT1 = UTC here (|UT1 - UTC| < 0.9 s = 0.004 deg)


def test_geodetic_conversion_round_trip():
    lat, lon, h = np.radians(35.0), np.radians(-120.0), 400.0
    e2 = om.F_WGS84 * (2 - om.F_WGS84)
    N = om.R_E / math.sqrt(1 - e2 * math.sin(lat) ** 2)
    ecef = np.array([(N + h) * math.cos(lat) * math.cos(lon), (N + h) * math.cos(lat) * math.sin(lon),
                     (N * (1 - e2) + h) * math.sin(lat)])
    g = om.geodetic(ecef)
    assert np.allclose([g[0], g[1], g[2]], [-120.0, 35.0, 400.0], atol=1e-9)


def test_pymsis_always_gets_the_space_weather(monkeypatch):
    import pymsis

    calls = []
    real = pymsis.calculate

    def spy(dates, lons, lats, alts, f107s=None, f107as=None, aps=None, **kw):
        calls.append((f107s, f107as, aps, kw.get("version")))
        return real(dates, lons, lats, alts, f107s, f107as, aps, **kw)

    def no_download(*a, **k):
        raise AssertionError("pymsis looked up space-weather files")

    monkeypatch.setattr(pymsis, "calculate", spy)
    monkeypatch.setattr("pymsis.msis.get_f107_ap", no_download)
    monkeypatch.setattr("pymsis.utils.download_f107_ap", no_download)
    atm = om.Atmosphere(weather=om.SpaceWeather(f107=120.0, f107a=130.0, ap=7.0))
    o = om.CircularOrbit(250.0, 30.0, 50.0)
    r, _ = o.state(np.array([0.0, 100.0]))
    rho = atm.density(np.array([0.0, 100.0]), r)
    assert calls and all(f is not None and fa is not None and a is not None and v == 0 for f, fa, a, v in calls)
    assert np.all(calls[0][0] == 120.0) and np.all(calls[0][1] == 130.0) and np.all(calls[0][2] == 7.0)
    assert np.all((rho > 1e-12) & (rho < 1e-9))
    hi = atm.density(0.0, r[0] * (om.R_E + 1000.0) / o.a)
    assert hi < 1e-3 * rho[0]  # the density falls by orders of magnitude from 250 km to 1000 km


def test_bad_weather_and_orbits_are_refused():
    with pytest.raises(ValueError, match="SpaceWeather.ap must be >= 0"):
        om.SpaceWeather(ap=-1.0)
    with pytest.raises(ValueError, match="altitude must be > 0"):
        om.CircularOrbit(0.0, 0.0, 0.0)
