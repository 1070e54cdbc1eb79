"""North-south station keeping of a GEO satellite, Section 2.6.3.2, (2.77)-(2.78).

r_{t+1} = r_t + dt v_t, v_{t+1} = v_t + dt (-n0^2 r_t + u_t + a_p(t dt)), fuel_{t+1} = fuel_t - dt |u_t| / u_norm,
dt = 10 s, n0 = 7.3e-5 rad/s, u in {-5e-5, 0, 5e-5} m/s^2 (0.2 N on 4000 kg), u_norm = dt 0.005 m/s^2, so one
decision interval of 100 steps with a nonzero control uses one unit of fuel. G: |r| <= 7.4 km, |v| <= 0.65 m/s,
fuel >= 0. Units here: m, m/s, fuel units, t in 10-s steps.

a_p is the out-of-plane (Hill 3-axis = the z axis of the ECI frame for the equatorial nominal orbit) component of
the perturbations of Appendix C along the nominal orbit (:mod:`dcoc.models.geo_perturbations`), sampled at the
10-s steps and held over each step.

The decision model (what the DP solves) is the 100-step state transition of the linear system with the control
held, x_{t+100} = Phi x_t + Gamma u + c(t), c(t) = sum_k A^(99-k) B a_p(t + k) ("state transition formula",
Section 2.6.3.2). Readings (not printed):
- grid times gd(0, 120000, 500) are not multiples of 100 steps: c(t) at a non-integer t is interpolated linearly
  between the integer steps;
- the time grid is the horizon: a state with t > 120000 steps (13.9 days) counts as outside G, so exit times are
  at most 120000 steps;
- n0 = 7.3e-5 as printed in (2.77); the nominal orbit's phase uses n0 = sqrt(mu_E / r0^3) of (C.4).
"""

from __future__ import annotations

import numpy as np

from ..grid import Grid, gd
from ..problem import Problem
from ..sets import Box, FiniteControls
from ..validation import check_int
from .geo_perturbations import N0_ORBIT, perturbations

DT = 10.0
N0 = 7.3e-5
STEPS = 100  # 10-s steps per decision (1000 s)
U_MAX = 0.2 / 4000.0  # m/s^2
U_NORM = DT * 0.005
R_MAX, V_MAX = 7400.0, 0.65
HORIZON = 120_000  # steps, the last grid time
X0 = np.array([0.0, 0.0, 10.0, 0.0])


class GeoNSModel:
    """The N-S dynamics with its perturbation table a_p[t] (t = 0 .. horizon + STEPS steps)."""

    def __init__(self, horizon: int = HORIZON, n0: float = N0, a_p: np.ndarray | None = None, coast_steps: int = 0):
        """coast_steps: how far past the horizon the 10-s plant (``fine_step``) can be run (the a_p table's
        length is horizon + coast_steps + 2 STEPS + 1)."""
        horizon = check_int(horizon, "horizon", 1)
        coast_steps = check_int(coast_steps, "coast_steps", 0)
        self.horizon, self.n0, self.coast_steps = int(horizon), float(n0), int(coast_steps)
        n_t = self.horizon + self.coast_steps + 2 * STEPS + 1
        if a_p is None:
            t = np.arange(n_t) * DT
            a_p = perturbations(t)["total"][:, 2]
        a_p = np.asarray(a_p, dtype=float)
        if a_p.shape != (n_t,):
            raise ValueError(f"a_p must have shape ({n_t},) (one value per 10-s step), got {a_p.shape}")
        self.a_p = a_p
        A = np.array([[1.0, DT], [-self.n0**2 * DT, 1.0]])
        B = np.array([0.0, DT])
        H = np.empty((STEPS, 2))  # H[k] = A^(STEPS-1-k) B
        P = np.eye(2)
        for k in range(STEPS - 1, -1, -1):
            H[k] = P @ B
            P = A @ P
        self.A, self.B, self.Phi, self.Gamma = A, B, P, H.sum(axis=0)
        m = n_t - STEPS + 1
        self.c = np.stack([np.correlate(a_p, H[:, i], mode="valid")[:m] for i in range(2)], axis=1)

    def forcing(self, t) -> np.ndarray:
        """c(t) of the decision model, linear in between integer steps; (N, 2)."""
        t = np.asarray(t, dtype=float)
        if np.any(t < 0) or np.any(t > self.c.shape[0] - 1):
            raise ValueError(f"t must lie in [0, {self.c.shape[0] - 1}] steps")
        i = np.minimum(np.floor(t).astype(np.int64), self.c.shape[0] - 2)
        w = (t - i)[..., None]
        return (1.0 - w) * self.c[i] + w * self.c[i + 1]

    def decision_step(self, x, u) -> np.ndarray:
        """x = [r, v, fuel, t] -> the state STEPS steps later with u held (vectorized)."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)[..., 0]
        rv = x[..., :2] @ self.Phi.T + u[..., None] * self.Gamma + self.forcing(np.minimum(x[..., 3], self.horizon))
        fuel = x[..., 2] - STEPS * DT * np.abs(u) / U_NORM
        return np.concatenate([rv, fuel[..., None], (x[..., 3] + STEPS)[..., None]], axis=-1)

    def fine_step(self, x, u) -> np.ndarray:
        """One 10-s step of (2.77) at an integer step t = x[3]."""
        x = np.asarray(x, dtype=float)
        return np.array(self.fine_steps(x, float(np.asarray(u).reshape(-1)[0]), 1)[0])

    def fine_steps(self, x, u: float, k: int):
        """``k`` 10-s steps of (2.77) with u held, in scalar arithmetic (bit-identical to ``fine_step``; a closed
        loop of 10^5 steps takes seconds instead of minutes): the list of the k states, each a tuple."""
        r, v, f, t = float(x[0]), float(x[1]), float(x[2]), int(round(float(x[3])))
        a_p, n2, du = self.a_p, self.n0**2, DT * abs(u) / U_NORM
        out = []
        for _ in range(k):
            r, v, f = r + DT * v, v + DT * (-n2 * r + u + float(a_p[t])), f - du
            t += 1
            out.append((r, v, f, float(t)))
        return out

    @staticmethod
    def in_G(x) -> np.ndarray:
        """G of (2.78) itself, for the 10-s plant: without the DP's horizon on t."""
        x = np.asarray(x, dtype=float)
        return (np.abs(x[..., 0]) <= R_MAX) & (np.abs(x[..., 1]) <= V_MAX) & (x[..., 2] >= -1e-9)

    def jit_decision_step(self):
        """``decision_step`` compiled for one state: step(x, u, t, out) (Problem.jit_dynamics)."""
        from ..kernels import jit

        (p00, p01), (p10, p11) = self.Phi
        g0, g1 = self.Gamma
        c = self.c
        last, horizon, per_u = c.shape[0] - 2, float(self.horizon), STEPS * DT / U_NORM

        @jit
        def step(x, u, t, out):
            tt = min(x[3], horizon)
            i = min(int(tt), last)
            w = tt - i
            out[0] = p00 * x[0] + p01 * x[1] + g0 * u[0] + (1.0 - w) * c[i, 0] + w * c[i + 1, 0]
            out[1] = p10 * x[0] + p11 * x[1] + g1 * u[0] + (1.0 - w) * c[i, 1] + w * c[i + 1, 1]
            out[2] = x[2] - per_u * abs(u[0])
            out[3] = x[3] + STEPS

        return step

    def problem(self) -> Problem:
        G = Box([-R_MAX, -V_MAX, -1e-9, 0.0], [R_MAX, V_MAX, np.inf, float(self.horizon)])
        U = FiniteControls([[-U_MAX], [0.0], [U_MAX]])
        return Problem(self.decision_step, G, U, name="geo-ns", state_names=["r", "v", "fuel", "t"],
                       dt=DT * STEPS, jit_dynamics=self.jit_decision_step())


def geo_ns_grid(kind: str = "nominal", horizon: int = HORIZON) -> Grid:
    """Nominal: r, v in gd(., ., 75), fuel in {0, ..., 10}, t in gd(0, 120000, 500); dense: 251 / 2500."""
    sizes = {"nominal": (75, 500), "dense": (251, 2500)}
    if kind not in sizes:
        raise ValueError(f"grid must be one of {sorted(sizes)}, got {kind!r}")
    q, qt = sizes[kind]
    return Grid([gd(-R_MAX, R_MAX, q), gd(-V_MAX, V_MAX, q), np.arange(11.0), gd(0.0, float(horizon), qt)])


__all__ = ["GeoNSModel", "geo_ns_grid", "DT", "N0", "STEPS", "U_MAX", "HORIZON", "X0", "N0_ORBIT"]
