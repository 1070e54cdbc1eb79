"""Attitude control of an axisymmetric spacecraft during a 200-s burn with time-varying mass and inertia,
Section 2.6.4: rotational dynamics (2.79)-(2.80) with the mass properties of Appendix A, (A.14)-(A.29), the
Tsiotras-Longuski kinematics (2.82)-(2.83), the attitude-propellant equation (2.84), Euler steps (2.85) with
dt = 0.3 s, and the parameters of Section 2.6.4.2 and Table 2.8.

State x = [omega1, omega2, theta1, theta2, m, t] (rad/s, -, -, kg, s); controls u1, u2 in {-1401, 0, 1401} Nm.
G (2.88): sqrt(theta1^2 + theta2^2) <= theta_limit = 0.004363 (a 0.5 deg cone), m >= 0, and t <= T = 200 s (the
burn: the problem ends with it, so exit times are at most T).

Readings (recorded here, checked in the tests):
- dJ_T/dt: (A.25) prints mdot_ox in the fuel term; the exact derivative of (A.23) has mdot_f there, and that is
  what is used (the oxidizer terms of (A.25) equal the derivative of (A.23) as printed);
- mdot_B in (2.79)-(2.80) is mdot_ox + mdot_f > 0 as the text below (A.28) defines it;
- omega3,0 is not printed; omega3 = 0 (then (A.29) keeps it 0 and the omega1 omega3 couplings vanish);
- c_m: the printed 2.285e-4 s/m^2 is used as 15.27 / 159 / (0.3 x 1401) = 2.28498e-4, the value that makes one
  step of one thruster pair use exactly one level of the propellant grid gd(0, 15.27, 160) (2/Isp/g/2.86 m gives
  2.2850e-4 to the same four digits);
- "gr(-0.86 deg/s, 0.86 deg/s, 29)" in (2.89) is read as gd(...).

A mismatch found by deriving (2.79)-(2.80) from (A.12): there mdot_B is d m_B / dt = -(mdot_ox + mdot_f) (it
enters through m_B a + mdot_B v = f), and the moment of the lateral thrust force about c is M - r_c/z x f, i.e.
M1 + r3 f2 and M2 - r3 f1, where (2.79)-(2.80) and (A.26)-(A.27) print M1 - r3 f2 and M2 + r3 f1. The study
follows the printed equations (``reading='printed'``, the default); ``reading='A.12'`` gives the derived form.
"""

from __future__ import annotations

import functools

import numpy as np

from ..grid import Grid, gd
from ..problem import Problem
from ..sets import Predicate, control_product

DT = 0.3
T_BURN = 200.0
THETA_LIMIT = 0.004363
U_MOMENT = 1401.0
M_PROP0 = 15.27
X0 = np.array([0.0, 0.0, 0.0, 0.0, M_PROP0, 0.0])


class RocketParameters:
    """Section 2.6.4.2 and Table 2.8 (SI units). ``scale`` multiplies the disturbances f1, f2, M1, M2 (Table 2.10)."""

    def __init__(self, scale: float = 1.0, reading: str = "printed", **overrides):
        if reading not in ("printed", "A.12"):
            raise ValueError(f"reading must be 'printed' or 'A.12', got {reading!r}")
        self.reading = reading
        self.F_t = 33360.0
        self.mdot_ox, self.mdot_f = 5.8, 4.83
        self.m_e, self.m_f0, self.m_ox0, self.m_p = 117.0, 2273.0, 2727.0, 8000.0
        self.beta = np.radians(0.1)
        self.d1, self.d2 = 0.002, 1.0
        self.l_p, self.l_ox0, self.l_e, self.l_f0 = 3.0, 0.96, 1.75, 1.15
        self.r_E, self.r_p = 0.8, 1.5
        self.rho_ox, self.rho_f = 1456.0, 1013.0
        self.omega3_0 = 0.0
        self.c_m = M_PROP0 / 159.0 / (DT * U_MOMENT)
        for k, v in overrides.items():
            if not hasattr(self, k):
                raise TypeError(f"unknown rocket parameter {k!r}")
            setattr(self, k, float(v))
        if not np.isfinite(scale):
            raise ValueError(f"scale must be finite, got {scale}")
        self.scale = float(scale)

    @property
    def m_B0(self):
        return self.m_e + self.m_f0 + self.m_ox0 + self.m_p  # 13117 kg

    @property
    def disturbances(self):
        """(M1, M2, f1, f2) of (2.86)-(2.87), times ``scale``."""
        c, s = np.cos(self.beta), np.sin(self.beta)
        return (self.scale * self.d1 * self.F_t * c, self.scale * self.d2 * self.F_t * s,
                -self.scale * self.F_t * s, 0.0)


def mass_properties(t, p: RocketParameters | None = None) -> dict:
    """m_B (A.14), r3 (A.19), v3 (A.20), J_R (A.22), J_T (A.23), dJ_T/dt (A.23 differentiated; (A.25)) at t [s]."""
    p = p or RocketParameters()
    t = np.asarray(t, dtype=float)
    area = np.pi * p.r_E**2
    ldot_ox, ldot_f = p.mdot_ox / (area * p.rho_ox), p.mdot_f / (area * p.rho_f)
    m_ox, m_f = p.m_ox0 - p.mdot_ox * t, p.m_f0 - p.mdot_f * t
    l_ox, l_f = p.l_ox0 - ldot_ox * t, p.l_f0 - ldot_f * t
    mdot_B = p.mdot_ox + p.mdot_f
    m_B = p.m_B0 - mdot_B * t
    C_r3 = p.m_e * p.l_e / 2 + p.m_p * (p.l_e + p.l_ox0 + p.l_f0 + p.l_p / 2)
    r3 = (C_r3 + m_ox * (p.l_e + l_ox / 2) + m_f * (p.l_e + p.l_ox0 + l_f / 2)) / m_B
    C_v3 = -p.mdot_ox * p.l_e - p.mdot_f * (p.l_e + p.l_ox0)
    v3 = (C_v3 - m_ox * ldot_ox / 2 - p.mdot_ox * l_ox / 2 - m_f * ldot_f / 2 - p.mdot_f * l_f / 2
          + r3 * mdot_B) / m_B
    J_R = 0.5 * (p.r_E**2 * p.m_e + p.r_p**2 * p.m_p + p.r_E**2 * (m_ox + m_f))
    C_JT = (p.m_e * (p.r_E**2 / 4 + p.l_e**2 / 3)
            + p.m_p * (p.r_p**2 / 4 + p.l_p**2 / 12 + (p.l_e + p.l_ox0 + p.l_f0 + p.l_p / 2) ** 2))
    a_ox = p.r_E**2 / 4 + l_ox**2 / 12 + (p.l_e + l_ox / 2) ** 2
    a_f = p.r_E**2 / 4 + l_f**2 / 12 + (p.l_e + p.l_ox0 + l_f / 2) ** 2
    J_T = C_JT + m_ox * a_ox + m_f * a_f
    Jdot_T = (-p.mdot_ox * a_ox - m_ox * ldot_ox * (p.l_e + 2 * l_ox / 3)
              - p.mdot_f * a_f - m_f * ldot_f * (p.l_e + p.l_ox0 + 2 * l_f / 3))
    Jdot_R = -p.r_E**2 / 2 * mdot_B  # (A.24)
    J_R0 = 0.5 * (p.r_E**2 * (p.m_ox0 + p.m_f0) + p.r_E**2 * p.m_e + p.r_p**2 * p.m_p)
    omega3 = p.omega3_0 * J_R0 / (J_R0 + Jdot_R * t)  # (A.29)
    return {"m_B": m_B, "r3": r3, "v3": v3, "J_R": J_R, "J_T": J_T, "Jdot_T": Jdot_T, "omega3": omega3,
            "mdot_B": mdot_B}


class RocketAttitudeModel:
    """The discrete-time model (2.85): the time-dependent coefficients of (2.79)-(2.80) are tabulated on the
    t-grid of the 0.3-s steps (and interpolated linearly in between for states at other times)."""

    def __init__(self, params: RocketParameters | None = None):
        self.params = p = params or RocketParameters()
        n = int(round(T_BURN / DT)) + 3
        self.t_table = np.arange(n) * DT
        mp = mass_properties(self.t_table, p)
        M1, M2, f1, f2 = p.disturbances
        den = mp["J_T"] - mp["r3"] ** 2 * mp["m_B"]
        if np.any(den <= 0):
            raise ValueError("J_T - r3^2 m_B must stay positive over the burn (check the parameters)")
        # omega_dot_i = a * omega_i + (u_i + c_i) / den + b_i * omega_j * omega3
        sign = 1.0 if p.reading == "printed" else -1.0  # mdot_B and the lever of f, see the module docstring
        self.coef = np.column_stack([
            (2 * mp["r3"] * mp["v3"] * mp["m_B"] + sign * mp["r3"] ** 2 * mp["mdot_B"] - mp["Jdot_T"]) / den,
            1.0 / den,
            M1 - sign * mp["r3"] * f2,
            M2 + sign * mp["r3"] * f1,
            (mp["J_T"] - mp["J_R"] - mp["r3"] ** 2 * mp["m_B"]) / den * mp["omega3"],
            mp["omega3"]])

    def _coef(self, t):
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.t_table[-1])
        pos = t / DT
        i = np.minimum(np.floor(pos).astype(np.int64), len(self.t_table) - 2)
        w = (pos - i)[..., None]
        return (1.0 - w) * self.coef[i] + w * self.coef[i + 1]

    def rates(self, x, u) -> np.ndarray:
        """The right-hand side [omega1', omega2', theta1', theta2', m', t'] of (2.79)-(2.84), vectorized."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        w1, w2, th1, th2, m, t = np.moveaxis(x, -1, 0)
        u1, u2 = u[..., 0], u[..., 1]
        a, inv, c1, c2, b1, w3 = np.moveaxis(self._coef(t), -1, 0)
        return np.stack([a * w1 + inv * (u1 + c1) + b1 * w2,
                         a * w2 + inv * (u2 + c2) - b1 * w1,
                         w3 * th2 + w2 * th1 * th2 + 0.5 * w1 * (1 + th1**2 - th2**2),
                         -w3 * th1 + w1 * th1 * th2 + 0.5 * w2 * (1 + th2**2 - th1**2),
                         -self.params.c_m * (np.abs(u1) + np.abs(u2)) + 0.0 * m,
                         np.ones_like(t)], axis=-1)

    def step(self, x, u) -> np.ndarray:
        """One Euler step (2.85), vectorized over leading axes."""
        return np.asarray(x, dtype=float) + DT * self.rates(x, u)

    def jit_step(self):
        """``step`` compiled for one state (Problem.jit_dynamics)."""
        from ..kernels import jit

        coef, last, c_m, t_end = self.coef, len(self.t_table) - 2, self.params.c_m, float(self.t_table[-1])

        @jit
        def step(x, u, t, out):
            tt = min(max(x[5], 0.0), t_end)
            pos = tt / DT
            i = min(int(pos), last)
            w = pos - i
            a = (1 - w) * coef[i, 0] + w * coef[i + 1, 0]
            inv = (1 - w) * coef[i, 1] + w * coef[i + 1, 1]
            c1 = (1 - w) * coef[i, 2] + w * coef[i + 1, 2]
            c2 = (1 - w) * coef[i, 3] + w * coef[i + 1, 3]
            b1 = (1 - w) * coef[i, 4] + w * coef[i + 1, 4]
            w3 = (1 - w) * coef[i, 5] + w * coef[i + 1, 5]
            w1, w2, th1, th2 = x[0], x[1], x[2], x[3]
            out[0] = w1 + DT * (a * w1 + inv * (u[0] + c1) + b1 * w2)
            out[1] = w2 + DT * (a * w2 + inv * (u[1] + c2) - b1 * w1)
            out[2] = th1 + DT * (w3 * th2 + w2 * th1 * th2 + 0.5 * w1 * (1 + th1 * th1 - th2 * th2))
            out[3] = th2 + DT * (-w3 * th1 + w1 * th1 * th2 + 0.5 * w2 * (1 + th2 * th2 - th1 * th1))
            out[4] = x[4] - DT * c_m * (abs(u[0]) + abs(u[1]))
            out[5] = x[5] + DT

        return step

    @staticmethod
    def in_G(x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return ((x[..., 2] ** 2 + x[..., 3] ** 2 <= THETA_LIMIT**2 * (1 + 1e-12)) & (x[..., 4] >= -1e-9)
                & (x[..., 5] <= T_BURN + 1e-9))

    def problem(self) -> Problem:
        G = Predicate(self.in_G, 6, bounds=([-np.inf, -np.inf, -THETA_LIMIT, -THETA_LIMIT, 0.0, 0.0],
                                            [np.inf, np.inf, THETA_LIMIT, THETA_LIMIT, np.inf, T_BURN]),
                      name="attitude cone, propellant, burn", jit_fn=_compiled_inside())
        U = control_product([-U_MOMENT, 0.0, U_MOMENT], [-U_MOMENT, 0.0, U_MOMENT])
        return Problem(self.step, G, U, name="rocket-attitude", jit_dynamics=self.jit_step(),
                       state_names=["omega1", "omega2", "theta1", "theta2", "m", "t"], dt=DT)


@functools.lru_cache(maxsize=None)
def _compiled_inside():
    """``in_G`` compiled for one state; the same for every parameter set, so compiled once."""
    from ..kernels import jit

    lim2, t_end = THETA_LIMIT**2 * (1 + 1e-12), T_BURN + 1e-9

    @jit
    def inside(x):
        return x[2] * x[2] + x[3] * x[3] <= lim2 and x[4] >= -1e-9 and x[5] <= t_end

    return inside


def rocket_grid(n_omega: int = 29, n_theta: int = 17, n_m: int = 160, n_t: int = 40) -> Grid:
    """(2.89)-(2.90): omega in gd(-0.86 deg/s, 0.86 deg/s, n_omega), theta in gd(-theta_limit, theta_limit,
    n_theta), m in gd(0, 15.27 kg, n_m), t in gd(0, 200 s, n_t)."""
    w = np.radians(0.86)
    return Grid([gd(-w, w, n_omega), gd(-w, w, n_omega), gd(-THETA_LIMIT, THETA_LIMIT, n_theta),
                 gd(-THETA_LIMIT, THETA_LIMIT, n_theta), gd(0.0, M_PROP0, n_m), gd(0.0, T_BURN, n_t)])


__all__ = ["RocketParameters", "RocketAttitudeModel", "mass_properties", "rocket_grid", "DT", "T_BURN",
           "THETA_LIMIT", "U_MOMENT", "M_PROP0", "X0"]
