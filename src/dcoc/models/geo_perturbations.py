"""Perturbing accelerations on a geostationary satellite, Appendix C, (C.7)-(C.11): the gravity of the Moon and
the Sun (three-body terms (C.8)-(C.9)), solar radiation pressure (C.10) and Earth's oblateness J2 (C.11).

Vectors are resolved in the Earth-centred inertial frame I (here the ICRS axes, i.e. the J2000 equator), in m and
m/s^2. The Sun and Moon positions come from astropy's built-in ephemeris (ERFA's epv00 and the Meeus lunar
theory), so nothing is downloaded at run time. The nominal GEO orbit (radius r0, rate n0 of (C.4)) starts on the
x axis of I at t = 0 (Section 2.6.3.2).
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = ["MU_E", "MU_M", "MU_S", "R_E", "J2", "R0", "EPOCH_UTC", "sun_moon_positions", "nominal_orbit",
           "perturbations", "SRPSpacecraft"]

MU_E = 3.986004418e14  # m^3/s^2
MU_M = 4.9028e12
MU_S = 1.32712440018e20
R_E = 6378137.0  # m, equatorial radius
J2 = 1.08264e-3  # (C.11)
R0 = 42160e3  # m, GEO radius of Section 3.4.2.1
N0_ORBIT = float(np.sqrt(MU_E / R0**3))  # (C.4)
EPOCH_UTC = "2015-09-03 05:00:00"  # September 3, 2015, 12 am US Central (daylight) time


class SRPSpacecraft:
    """The SRP parameters of Section 3.4.2.1: C_srp = 9.1e-6 N/m^2, c_refl = 0.6, S_SC = 200 m^2, m_SC = 4000 kg."""

    def __init__(self, c_srp: float = 9.1e-6, c_refl: float = 0.6, area: float = 200.0, mass: float = 4000.0):
        if not (c_srp >= 0 and area >= 0 and mass > 0):
            raise ValueError(f"need c_srp >= 0, area >= 0 and mass > 0, got {c_srp}, {area}, {mass}")
        self.c_srp, self.c_refl, self.area, self.mass = c_srp, c_refl, area, mass

    @property
    def magnitude(self) -> float:
        """|d_srp| of (C.10) in m/s^2."""
        return self.c_srp * self.area * (1.0 + self.c_refl) / (2.0 * self.mass)


@functools.lru_cache(maxsize=8)
def _ephemeris(t_end: float, sample: float, epoch: str):
    try:
        from astropy import units as u
        from astropy.coordinates import get_body_barycentric, solar_system_ephemeris
        from astropy.time import Time
    except ImportError as exc:
        raise ImportError("the Sun and Moon positions come from astropy's built-in ephemeris: "
                          "pip install 'dcoc[studies]'") from exc
    from astropy.utils import iers

    ts = np.arange(0.0, t_end + 2 * sample, sample)
    with iers.conf.set_temp("auto_download", False), solar_system_ephemeris.set("builtin"):
        times = Time(epoch, scale="utc") + ts * u.s
        earth = get_body_barycentric("earth", times)
        sun = (get_body_barycentric("sun", times) - earth).xyz.to_value(u.m).T
        moon = (get_body_barycentric("moon", times) - earth).xyz.to_value(u.m).T
    return ts, np.ascontiguousarray(sun), np.ascontiguousarray(moon)


def sun_moon_positions(t, epoch: str = EPOCH_UTC, sample: float = 100.0):
    """r_S/E and r_M/E (each (len(t), 3), m, frame I) at t seconds after ``epoch``; the ephemeris is evaluated
    every ``sample`` seconds and interpolated by cubic splines (the Moon's chord error over 100 s is ~3 m)."""
    from scipy.interpolate import CubicSpline

    t = np.atleast_1d(np.asarray(t, dtype=float))
    if t.size and (t.min() < 0 or not np.all(np.isfinite(t))):
        raise ValueError("t must be finite seconds >= 0 after the epoch")
    t_end = float(np.ceil((t.max() if t.size else 0.0) / sample) * sample)
    ts, sun, moon = _ephemeris(t_end, float(sample), epoch)
    return CubicSpline(ts, sun)(t), CubicSpline(ts, moon)(t)


def nominal_orbit(t, r0: float = R0, n0: float = N0_ORBIT) -> np.ndarray:
    """r_GEO/E(t) in frame I: the equatorial circle of radius r0, on the x axis at t = 0."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    return r0 * np.column_stack([np.cos(n0 * t), np.sin(n0 * t), np.zeros_like(t)])


def _third_body(mu, r_body_e, r_sc):
    rel = r_body_e - r_sc
    return mu * (rel / np.linalg.norm(rel, axis=1, keepdims=True) ** 3
                 - r_body_e / np.linalg.norm(r_body_e, axis=1, keepdims=True) ** 3)


def perturbations(t, r_sc=None, spacecraft: SRPSpacecraft | None = None, epoch: str = EPOCH_UTC) -> dict:
    """The four terms of (C.7) at t seconds after the epoch, each (len(t), 3) in m/s^2, frame I.

    r_sc: spacecraft positions (len(t), 3) in m; default the nominal GEO orbit. Keys: 'moon' (C.8), 'sun' (C.9),
    'srp' (C.10), 'j2' (C.11), 'total'."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    r = nominal_orbit(t) if r_sc is None else np.asarray(r_sc, dtype=float).reshape(t.size, 3)
    sc = spacecraft or SRPSpacecraft()
    r_s, r_m = sun_moon_positions(t, epoch)
    out = {"moon": _third_body(MU_M, r_m, r), "sun": _third_body(MU_S, r_s, r)}
    rel = r_s - r
    out["srp"] = -sc.magnitude * rel / np.linalg.norm(rel, axis=1, keepdims=True)
    rn = np.linalg.norm(r, axis=1, keepdims=True)
    z = r[:, 2:3]
    k = np.array([0.0, 0.0, 1.0])
    out["j2"] = 1.5 * MU_E * J2 * R_E**2 / rn**5 * ((5.0 * z**2 / rn**2 - 1.0) * r - 2.0 * z * k)
    out["total"] = out["moon"] + out["sun"] + out["srp"] + out["j2"]
    return out
