"""The orbital maneuver of Section 6.4: the nonlinear model (6.41) with J2, J3 and NRLMSISE-00 drag, the circular
target orbit, Hill's frame and the Clohessy-Wiltshire (CW) model with the disturbance d along the target orbit.

Units: km, s, km/s^2 (Section 6.4.2). Constants: mu = 398600.4418 km^3/s^2, R_E = 6378.137 km, J2 = 1.08262668e-3,
J3 = -2.53265649e-6 (EGM-96 values, Vallado); m = 250 kg, BC = 20 kg/m^2 (A = 5 m^2, C_D = 2.5).

Readings of what Chapter 6 does not print (stated here and in the study's notes):
- the epoch: 2016-01-01 00:00:00 UTC; t = 0 is the epoch and the target orbit crosses its ascending node at t = 0
  (argument of latitude u(0) = 0);
- the space weather for NRLMSISE-00 (pymsis version 0, always passed explicitly so that pymsis never reads or
  downloads index files): F10.7 = F10.7a = 150 sfu (moderate solar activity) and Ap = 4 (quiet) for all seven
  ap entries;
- the atmosphere does not rotate (Section 6.4.1: "the effect of a moving atmosphere is neglected"): the drag
  velocity is the inertial velocity; the density is evaluated at the geodetic position, the Earth's rotation
  angle from the GMST formula of Meeus (eq. 12.4) with UT1 = UTC, the WGS84 ellipsoid by Bowring's iteration;
- a negative inclination (case 2, i = -50 deg) is used as printed: the orbit plane is R3(-RAAN) R1(-i) of the
  equatorial plane, which is the i = 50 deg plane with the node line reversed;
- Hill's frame: x along r0, z along r0 x v0, y = z x x (Section 6.4.1); relative velocity in the rotating frame,
  dv_H = C'(v - v0) - omega x dr_H, omega = [0, 0, n].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..validation import check_number

__all__ = ["MU", "R_E", "J2", "J3", "OMEGA_E", "EPOCH", "SpaceWeather", "Atmosphere", "CircularOrbit",
           "OrbitModel", "zonal_acceleration", "drag_acceleration", "cw_matrices", "geodetic"]

MU = 398600.4418  # km^3/s^2
R_E = 6378.137  # km
J2 = 1.08262668e-3
J3 = -2.53265649e-6
OMEGA_E = 7.292115e-5  # rad/s
F_WGS84 = 1.0 / 298.257223563
EPOCH = "2016-01-01T00:00:00"
MASS = 250.0  # kg
BALLISTIC = 20.0  # kg/m^2


def zonal_acceleration(r) -> np.ndarray:
    """f_g of (6.41): the J2 and J3 accelerations (km/s^2) at ECI positions r (..., 3) km."""
    r = np.asarray(r, dtype=float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    rn2 = x * x + y * y + z * z
    rn = np.sqrt(rn2)
    s = z * z / rn2
    k2 = -1.5 * J2 * MU * R_E**2 / rn**5
    a2 = np.stack([k2 * x * (1 - 5 * s), k2 * y * (1 - 5 * s), k2 * z * (3 - 5 * s)], axis=-1)
    k3 = -2.5 * J3 * MU * R_E**3 / rn**7
    h = 3 * z - 7 * z**3 / rn2
    a3 = np.stack([k3 * x * h, k3 * y * h, k3 * (6 * z * z - 7 * z**4 / rn2 - 0.6 * rn2)], axis=-1)
    return a2 + a3


def drag_acceleration(v, rho, ballistic: float = BALLISTIC) -> np.ndarray:
    """-rho ||v|| v / (2 BC) of (6.41) in km/s^2 for v (..., 3) in km/s and rho (...) in kg/m^3, BC in kg/m^2."""
    v = np.asarray(v, dtype=float)
    speed = np.linalg.norm(v, axis=-1, keepdims=True)
    return -0.5e3 * np.asarray(rho, dtype=float)[..., None] * speed * v / ballistic


def geodetic(r_ecef) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """WGS84 geodetic longitude (deg), latitude (deg) and altitude (km) of ECEF positions (..., 3) km."""
    r = np.asarray(r_ecef, dtype=float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    e2 = F_WGS84 * (2 - F_WGS84)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1 - e2))
    for _ in range(4):
        N = R_E / np.sqrt(1 - e2 * np.sin(lat) ** 2)
        alt = p / np.cos(lat) - N
        lat = np.arctan2(z, p * (1 - e2 * N / (N + alt)))
    N = R_E / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    alt = p / np.cos(lat) - N
    return np.degrees(np.arctan2(y, x)), np.degrees(lat), alt


@dataclass(frozen=True)
class SpaceWeather:
    """The NRLMSISE-00 inputs: daily F10.7 of the previous day, its 81-day mean F10.7a (sfu) and the daily Ap
    (used for all seven ap entries)."""

    f107: float = 150.0
    f107a: float = 150.0
    ap: float = 4.0

    def __post_init__(self):
        for name in ("f107", "f107a", "ap"):
            check_number(getattr(self, name), f"SpaceWeather.{name}", low=0.0)


class Atmosphere:
    """Mass density of NRLMSISE-00 (pymsis, version 0) at ECI positions and times t (s after ``epoch``), with
    the space weather always passed explicitly."""

    def __init__(self, epoch: str = EPOCH, weather: SpaceWeather = SpaceWeather()):
        try:
            import pymsis  # noqa: F401
        except ImportError as e:  # pragma: no cover - the extra is installed by the test command
            raise ImportError("the NRLMSISE-00 atmosphere needs pymsis: pip install 'dcoc[studies]'") from e
        self.epoch = np.datetime64(epoch, "ms")
        self.weather = weather
        jd = (self.epoch - np.datetime64("2000-01-01T12:00:00", "ms")) / np.timedelta64(1, "D")
        self.theta0 = math.radians((280.46061837 + 360.98564736629 * jd) % 360.0)  # Meeus (12.4), at t = 0

    def earth_angle(self, t) -> np.ndarray:
        """Greenwich sidereal angle (rad) at t seconds after the epoch."""
        return self.theta0 + OMEGA_E * np.asarray(t, dtype=float)

    def density(self, t, r) -> np.ndarray:
        """rho (kg/m^3) at the times t (...) and ECI positions r (..., 3) km."""
        import pymsis

        t = np.asarray(t, dtype=float)
        r = np.asarray(r, dtype=float)
        t, _ = np.broadcast_arrays(t, r[..., 0])
        th = self.earth_angle(t)
        c, s = np.cos(th), np.sin(th)
        ecef = np.stack([c * r[..., 0] + s * r[..., 1], -s * r[..., 0] + c * r[..., 1], r[..., 2]], axis=-1)
        lon, lat, alt = geodetic(ecef)
        shape = t.shape
        N = t.size
        dates = self.epoch + np.round(t.reshape(-1) * 1e3).astype("timedelta64[ms]")
        w = self.weather
        out = pymsis.calculate(dates, lon.reshape(-1), lat.reshape(-1), alt.reshape(-1), np.full(N, w.f107),
                               np.full(N, w.f107a), np.full((N, 7), w.ap), version=0)
        return out[..., pymsis.Variable.MASS_DENSITY].reshape(shape)


class CircularOrbit:
    """The circular target orbit: altitude (km), inclination and RAAN (deg), crossing its ascending node at t = 0.
    Positions and velocities in ECI, Hill's frame C(t) = [x^, y^, z^] (columns), and relative states."""

    def __init__(self, altitude: float, inclination: float, raan: float):
        self.altitude = check_number(altitude, "altitude", low=0.0, low_inclusive=False)
        self.inclination = check_number(inclination, "inclination")
        self.raan = check_number(raan, "raan")
        self.a = R_E + self.altitude
        self.n = math.sqrt(MU / self.a**3)
        self.period = 2 * math.pi / self.n
        i, O = math.radians(self.inclination), math.radians(self.raan)
        # perifocal axes of the node line (P) and of u = 90 deg (Qv) in ECI: R3(-RAAN) R1(-i)
        self._P = np.array([math.cos(O), math.sin(O), 0.0])
        self._Q = np.array([-math.sin(O) * math.cos(i), math.cos(O) * math.cos(i), math.sin(i)])
        self._h = np.cross(self._P, self._Q)

    def state(self, t) -> tuple[np.ndarray, np.ndarray]:
        """r0(t), v0(t) in ECI (..., 3)."""
        u = self.n * np.asarray(t, dtype=float)[..., None]
        r = self.a * (np.cos(u) * self._P + np.sin(u) * self._Q)
        v = self.a * self.n * (-np.sin(u) * self._P + np.cos(u) * self._Q)
        return r, v

    def hill_basis(self, t) -> np.ndarray:
        """C(t) (..., 3, 3) with the Hill axes x^ (radial), y^ (along track), z^ (orbit normal) as columns."""
        u = self.n * np.asarray(t, dtype=float)[..., None]
        xh = np.cos(u) * self._P + np.sin(u) * self._Q
        yh = -np.sin(u) * self._P + np.cos(u) * self._Q
        zh = np.broadcast_to(self._h, xh.shape)
        return np.stack([xh, yh, zh], axis=-1)

    def to_hill(self, t, r, v) -> np.ndarray:
        """The relative state [r_x, r_y, r_z, v_x, v_y, v_z] in Hill's frame of ECI r, v at time t."""
        r0, v0 = self.state(t)
        C = self.hill_basis(t)
        dr = np.einsum("...ji,...j->...i", C, np.asarray(r) - r0)
        dv = np.einsum("...ji,...j->...i", C, np.asarray(v) - v0)
        w = np.array([0.0, 0.0, self.n])
        return np.concatenate([dr, dv - np.cross(w, dr)], axis=-1)

    def from_hill(self, t, x) -> tuple[np.ndarray, np.ndarray]:
        """ECI r, v of the Hill relative state x (..., 6) at time t (the inverse of :meth:`to_hill`)."""
        x = np.asarray(x, dtype=float)
        r0, v0 = self.state(t)
        C = self.hill_basis(t)
        w = np.array([0.0, 0.0, self.n])
        dr, dv = x[..., :3], x[..., 3:]
        r = r0 + np.einsum("...ij,...j->...i", C, dr)
        v = v0 + np.einsum("...ij,...j->...i", C, dv + np.cross(w, dr))
        return r, v


def cw_matrices(n: float) -> tuple[np.ndarray, np.ndarray]:
    """A, B of the CW equations with mean motion n: x'' = 3 n^2 x + 2 n y' + u_x, y'' = -2 n x' + u_y,
    z'' = -n^2 z + u_z (state [r; v], control the accelerations in Hill's frame)."""
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3, 0], A[3, 4] = 3 * n * n, 2 * n
    A[4, 3] = -2 * n
    A[5, 2] = -n * n
    B = np.vstack([np.zeros((3, 3)), np.eye(3)])
    return A, B


class OrbitModel:
    """(6.41) for a spacecraft near ``orbit``: r'' = -mu r / ||r||^3 - rho ||r'|| r' / (2 BC) + f_g(r) + u."""

    def __init__(self, orbit: CircularOrbit, atmosphere: Atmosphere | None = None, ballistic: float = BALLISTIC):
        self.orbit = orbit
        self.atmosphere = Atmosphere() if atmosphere is None else atmosphere
        self.ballistic = check_number(ballistic, "ballistic", low=0.0, low_inclusive=False)

    def perturbation(self, t, r, v) -> np.ndarray:
        """Drag plus J2 and J3 (ECI, km/s^2) at time t for ECI r, v (..., 3)."""
        rho = self.atmosphere.density(t, r)
        return drag_acceleration(v, rho, self.ballistic) + zonal_acceleration(r)

    def rhs(self, t, y, u_hill) -> np.ndarray:
        """d/dt [r; v] in ECI of (6.41) with the control u given in Hill's frame of the target orbit at t."""
        r, v = y[:3], y[3:]
        rn = math.sqrt(r @ r)
        a = -MU * r / rn**3 + self.perturbation(t, r, v) + self.orbit.hill_basis(t) @ np.asarray(u_hill)
        return np.r_[v, a]

    def disturbance(self, t) -> np.ndarray:
        """d of the CW model at time t: [0, 0, 0, d_x, d_y, d_z], the perturbations of (6.41) on the target orbit
        resolved in Hill's frame (Section 6.4.1). Vectorized over t (...) -> (..., 6)."""
        t = np.asarray(t, dtype=float)
        r0, v0 = self.orbit.state(t)
        a = self.perturbation(t, r0, v0)
        dh = np.einsum("...ji,...j->...i", self.orbit.hill_basis(t), a)
        return np.concatenate([np.zeros(dh.shape), dh], axis=-1)

    def cw_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        return cw_matrices(self.orbit.n)
