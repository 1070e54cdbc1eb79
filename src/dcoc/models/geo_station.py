"""GEO station keeping in Hill's frame with thrust in three axes, Section 3.4.2.1, (3.23)-(3.31), Appendix C.

x = [r1, r2, r3, v1, v2, v3, dv_acc] (3.27): position [m] and velocity [m/s] relative to the GEO reference orbit in
Hill's frame (1: radial, 2: along track, 3: out of plane), and the accumulated Delta v [m/s] (3.26);
u = [F1, F2, F3] thrust forces [N] along Hill's axes (3.25), |F_i| <= F_th = 0.1 N (3.30).

Continuous time (C.6): r' = v, v' = a(r, v, u, t) with (3.24)
a1 = -mu (r1 + r0) / r^3 + 2 n0 v2 + n0^2 r1 + mu / r0^2 + F1 / m + d1,
a2 = -mu r2 / r^3 - 2 n0 v1 + n0^2 r2 + F2 / m + d2,   a3 = -mu r3 / r^3 + F3 / m + d3,
r = |(r1 + r0, r2, r3)|, and dv_acc' = |u|_1 / m. Discrete time (3.23), (3.26): Euler's method, dt = 500 s.

The perturbations d (C.7)-(C.11) (Moon, Sun, SRP, J2) act at the spacecraft's own position r_SC/E = R_IH(t)
(r0 e1 + r) and are resolved in Hill's frame; R_IH(t) turns by n0 t about the 3-axis of the ECI frame (the reference
orbit starts on its x axis, as in ``geo-ns``). The time-varying data theta_t = [cos n0 t, sin n0 t, r_S/E, r_M/E]
(Sun and Moon from astropy's built-in ephemeris, epoch of :mod:`dcoc.models.geo_perturbations`) are the model's
parameters, so the same code is the NumPy simulation and the CasADi program. The linear model (3.33)-(3.37) is the
Jacobian at the reference orbit (x = 0, u = 0: the CW equations) with d_t = dt [0, d_p(t) at the reference, 0]
and the accumulated Delta v through zeta >= |u| (B_abs).

Readings: (C.11) prints (r . k) where the J2 term needs (r . k)^2 / |r|^2 (the standard J2 acceleration; the
printed form is not dimensionless) - the square is used, as in ``geo-ns``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sets import Box
from ..symbolic import NUMPY
from .geo_perturbations import EPOCH_UTC, J2, MU_E, MU_M, MU_S, N0_ORBIT, R0, R_E, SRPSpacecraft, sun_moon_positions

__all__ = ["GeoStation", "geo_station_models", "X0_CONTINUOUS"]

X0_CONTINUOUS = np.array([0.0, 0.0, -5000.0, 0.0, -0.4, 0.0, 0.0])  # (3.38)
R_MAX = 7400.0  # (3.28): +-0.01 deg
R_MAX_TIGHT = 7392.6  # (3.29)
V_SCALE = 1.0  # v_i in [-1, 1] m/s maps onto [0, 1]


@dataclass(frozen=True)
class GeoStation:
    """The satellite of Section 3.4.2.1: m = 4000 kg, F_th = 0.1 N, the SRP parameters, dt = 500 s."""

    dv_max: float = 1.0
    mass: float = 4000.0
    thrust: float = 0.1
    dt: float = 500.0
    r_max: float = R_MAX
    epoch: str = EPOCH_UTC

    @property
    def srp(self) -> SRPSpacecraft:
        return SRPSpacecraft(mass=self.mass)

    def parameters(self, t_seconds) -> np.ndarray:
        """theta at times t (seconds): (len(t), 8) = [cos n0 t, sin n0 t, r_S/E (3), r_M/E (3)]."""
        t = np.atleast_1d(np.asarray(t_seconds, dtype=float))
        sun, moon = sun_moon_positions(t, self.epoch)
        return np.column_stack([np.cos(N0_ORBIT * t), np.sin(N0_ORBIT * t), sun, moon])

    def parameter_function(self, t_end: float, sample: float = 100.0):
        """A fast theta(t) for t in [0, t_end] seconds (one cubic spline of the Sun and Moon positions, for the
        continuous-time plant, which asks for theta at every stage of its integrator)."""
        from scipy.interpolate import CubicSpline

        ts = np.arange(0.0, float(t_end) + 2 * sample, sample)
        sun, moon = sun_moon_positions(ts, self.epoch, sample)
        spline = CubicSpline(ts, np.column_stack([sun, moon]))

        def theta(t):
            if not 0.0 <= t <= ts[-1]:
                raise ValueError(f"t = {t} s is outside the tabulated [0, {ts[-1]}] s")
            sm = spline(t)
            return np.concatenate([[np.cos(N0_ORBIT * t), np.sin(N0_ORBIT * t)], sm])
        return theta

    def perturbation(self, r, theta, ops=NUMPY):
        """d_p (C.7)-(C.11) at the relative position r (Hill), resolved in Hill's frame."""
        c, s = theta[0], theta[1]
        rh = [r[0] + R0, r[1], r[2]]
        p = [c * rh[0] - s * rh[1], s * rh[0] + c * rh[1], rh[2]]  # r_SC/E in frame I
        acc = [0.0, 0.0, 0.0]
        for mu, k0 in ((MU_S, 2), (MU_M, 5)):
            body = [theta[k0], theta[k0 + 1], theta[k0 + 2]]
            rel = [body[k] - p[k] for k in range(3)]
            d_rel = ops.sqrt(ops.dot(rel, rel)) ** 3
            d_body = ops.sqrt(ops.dot(body, body)) ** 3
            acc = [acc[k] + mu * (rel[k] / d_rel - body[k] / d_body) for k in range(3)]
            if mu == MU_S:
                sun_rel, sun_dist = rel, ops.sqrt(ops.dot(rel, rel))
        mag = self.srp.magnitude
        acc = [acc[k] - mag * sun_rel[k] / sun_dist for k in range(3)]
        rn2 = ops.dot(p, p)
        rn = ops.sqrt(rn2)
        z = p[2]
        coef = 1.5 * MU_E * J2 * R_E ** 2 / rn ** 5
        acc = [acc[k] + coef * ((5.0 * z * z / rn2 - 1.0) * p[k] - (2.0 * z if k == 2 else 0.0)) for k in range(3)]
        return [c * acc[0] + s * acc[1], -s * acc[0] + c * acc[1], acc[2]]  # back to Hill's frame

    def rhs(self, x, u, theta, ops=NUMPY):
        """dx/dt, (C.6) with the Delta v rate of (3.26)."""
        n0, m = N0_ORBIT, self.mass
        r1, r2, r3, v1, v2, v3 = x[0], x[1], x[2], x[3], x[4], x[5]
        rr = ops.sqrt((r1 + R0) ** 2 + r2 * r2 + r3 * r3)
        g = MU_E / rr ** 3
        d = self.perturbation([r1, r2, r3], theta, ops)
        a1 = -g * (r1 + R0) + 2 * n0 * v2 + n0 ** 2 * r1 + MU_E / R0 ** 2 + u[0] / m + d[0]
        a2 = -g * r2 - 2 * n0 * v1 + n0 ** 2 * r2 + u[1] / m + d[1]
        a3 = -g * r3 + u[2] / m + d[2]
        dv = (ops.fabs(u[0]) + ops.fabs(u[1]) + ops.fabs(u[2])) / m
        return ops.vector([v1, v2, v3, a1, a2, a3, dv])

    def smooth_step(self, x, u, theta, ops=NUMPY):
        """(3.23) and dv_acc unchanged: Euler's step without the dt |u|_1 / m of (3.26), which the programs carry
        as B_abs zeta (:attr:`B_abs`)."""
        f = self.rhs(x, u, theta, ops)
        return ops.vector([x[i] + self.dt * f[i] for i in range(6)] + [x[6]])

    def step(self, x, u, theta, ops=NUMPY):
        """(3.23), (3.26): Euler's method over dt."""
        f = self.rhs(x, u, theta, ops)
        return ops.vector([x[i] + self.dt * f[i] for i in range(7)])

    def G(self, tightened: bool = False, r_max: float | None = None) -> Box:
        """(3.28) or the tightened (3.29) (the window 0.1 % smaller)."""
        r = self.r_max if r_max is None else r_max
        r = r * (R_MAX_TIGHT / R_MAX) if tightened else r
        inf = np.inf
        return Box([-r, -r, -r, -inf, -inf, -inf, 0.0], [r, r, r, inf, inf, inf, self.dv_max])

    def U(self) -> Box:
        return Box(np.full(3, -self.thrust), np.full(3, self.thrust))

    def scale(self):
        """Normalization of Section 3.4.2.1: G~'s bounds and v_i in [-1, 1] m/s."""
        G = self.G(tightened=True)
        lo, hi = np.array(G.lower, dtype=float), np.array(G.upper, dtype=float)
        lo[3:6], hi[3:6] = -V_SCALE, V_SCALE
        return lo, hi

    @property
    def B_abs(self) -> np.ndarray:
        """The Delta v row of (3.37): dv_acc,t+1 = dv_acc,t + dt / m 1^T zeta_t."""
        Ba = np.zeros((7, 3))
        Ba[6] = self.dt / self.mass
        return Ba


def geo_station_models(station: GeoStation, horizon_steps: int):
    """(nonlinear model (3.23)-(3.28), linear model (3.33)-(3.37)) with theta tabulated for ``horizon_steps``
    steps; the linear model's A, B are the Jacobians at the reference orbit at t = 0 (constant: the CW equations,
    perturbation gradients of ~1e-12 left out as in (3.36)) and d_t = f(0, 0, t) its time-varying disturbance."""
    from ..mathprog.nonlinear_model import NonlinearDCOC, linearize

    table = station.parameters(np.arange(horizon_steps + 1) * station.dt)

    def theta(t):
        if t >= len(table):
            raise ValueError(f"t = {t} is past the tabulated horizon of {len(table) - 1} steps")
        return table[t]

    model = NonlinearDCOC(lambda x, u, th, ops: station.smooth_step(x, u, th, ops), 7, 3, station.G(), station.U(),
                          parameters=theta, B_abs=station.B_abs, scale=station.scale(), name="GEO station keeping")
    linear = linearize(model, np.zeros(7), np.zeros(3), constant_jacobians=True,
                       name="GEO station keeping (CW, linearized)")
    return model, linear
