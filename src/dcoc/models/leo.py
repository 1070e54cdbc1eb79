"""LEO satellite station keeping 1 and 2, Sections 2.6.1 ((2.65)-(2.66)) and 2.6.2.2 ((2.73), Delta t = 2 s).

An equatorial near-circular LEO with drag and J2, Euler-discretized with Delta t = 1 s. The polar angle theta does
not influence the other states (the value function does not depend on it, Section 2.6.1), so the state used here is
x = [r, v_r, v_theta, m] (theta_{t+1} = theta_t + Delta t v_theta can be integrated beside it if wanted).

Reading of a misprint: (2.65) prints the mass rate as -c|u_t|; with c = 2171.4 m/s that is kilograms per second of
propellant per newton. The rocket equation gives dm/dt = -|u|/c (0.96 N burns 0.44 g/s, so the 350 g of fuel
last 792 s of thrust), which is what is used here.

G (2.66) bounds the altitude and the mass only; the velocity ranges of the grid of Section 2.6.1 are a property
of the discretization (see ``beyond_grid`` in :mod:`dcoc.interpolation` and the study ``leo1``).
"""

from __future__ import annotations

import numpy as np
from ..kernels import jit

from ..grid import Grid, gd
from ..problem import Problem
from ..sets import Box, FiniteControls

MU = 3.986004418e14  # m^3/s^2
R_E = 6378.137e3  # m
J2 = 1082.64e-6
RHO = 3.5e-11  # kg/m^3
CD_R, A_R = 2.1, 0.0374
CD_T, A_T = 2.3, 0.0154
F_T = 0.96  # N
ISP = 221.4  # s
C_EX = ISP * 9.81  # 2171.9 m/s (the text rounds to 2171.4)
M_DRY, M_0 = 4.0, 4.35
DT = 1.0
ALT_MIN, ALT_MAX = 270e3, 330e3
DT2, M2_0 = 2.0, 4.04  # LEO 2, Section 2.6.2.2
ALT2_MIN, ALT2_MAX = 280e3, 320e3


def _leo_euler(x, u, dt: float):
    """(2.65) on x = [r, v_r, v_theta, m] (..., 4), u (..., 1): thrust along theta-hat in newtons, Euler step dt."""
    r, vr, vt, m = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    ut = u[..., 0]
    fdt = A_T * RHO * CD_T * (r * vt) ** 2 / 2.0
    fdr = A_R * RHO * CD_R * vr * np.abs(vr) / 2.0
    ar = r * vt**2 - MU / r**2 - fdr / m - 3.0 * MU * R_E**2 * J2 / (2.0 * r**4)
    at = -2.0 * vr * vt / r - fdt / (r * m) + ut / (r * m)
    return np.stack([r + dt * vr, vr + dt * ar, vt + dt * at, m - dt * np.abs(ut) / C_EX], axis=-1)


def leo_dynamics(x, u):
    """(2.65) with Delta t = 1 s (LEO 1)."""
    return _leo_euler(x, u, DT)


@jit(cache=True)
def _leo_advance(x, u, dt, out):
    r, vr, vt, m = x[0], x[1], x[2], x[3]
    ut = u[0]
    fdt = A_T * RHO * CD_T * (r * vt) ** 2 / 2.0
    fdr = A_R * RHO * CD_R * vr * abs(vr) / 2.0
    ar = r * vt**2 - MU / r**2 - fdr / m - 3.0 * MU * R_E**2 * J2 / (2.0 * r**4)
    at = -2.0 * vr * vt / r - fdt / (r * m) + ut / (r * m)
    out[0] = r + dt * vr
    out[1] = vr + dt * ar
    out[2] = vt + dt * at
    out[3] = m - dt * abs(ut) / C_EX


@jit(cache=True)
def leo_step(x, u, t, out):
    _leo_advance(x, u, DT, out)


@jit(cache=True)
def leo2_step(x, u, t, out):
    _leo_advance(x, u, DT2, out)


def leo_problem() -> Problem:
    G = Box([R_E + ALT_MIN, -np.inf, -np.inf, M_DRY], [R_E + ALT_MAX, np.inf, np.inf, np.inf])
    return Problem(leo_dynamics, G, FiniteControls([[0.0], [F_T]]), jit_dynamics=leo_step, name="leo1",
                   state_names=["r", "v_r", "v_theta", "m"], dt=DT)


def leo2_problem() -> Problem:
    """LEO station keeping 2 (Section 2.6.2.2): the model of LEO 1 with Delta t = 2 s and G (2.73), altitude in
    [280, 320] km and m >= 4 kg (the 40 g of fuel of m_0 = 4.04 kg enter through the initial state)."""
    G = Box([R_E + ALT2_MIN, -np.inf, -np.inf, M_DRY], [R_E + ALT2_MAX, np.inf, np.inf, np.inf])
    return Problem(lambda x, u: _leo_euler(x, u, DT2), G, FiniteControls([[0.0], [F_T]]), jit_dynamics=leo2_step,
                   name="leo2", state_names=["r", "v_r", "v_theta", "m"], dt=DT2)


def leo2_box() -> tuple[np.ndarray, np.ndarray]:
    """a and b of Section 2.6.2.2 without theta (the problem does not depend on it): r in R_E + [280, 320] km,
    v_r in [-10, 10] m/s, v_theta in [0.001147, 0.001167] rad/s, m in [4, 4.04] kg."""
    return (np.array([R_E + ALT2_MIN, -10.0, 0.001147, M_DRY]), np.array([R_E + ALT2_MAX, 10.0, 0.001167, M2_0]))


def leo2_grid(q0: int) -> Grid:
    """GD(a, b, [q0, q0, 0, q0, q0]) of Section 2.6.2.2 (theta dropped): q0^4 states."""
    a, b = leo2_box()
    return Grid.GD(a, b, [q0] * 4)


def leo_grid(q=(90, 30, 20, 10)) -> Grid:
    """The grid of Section 2.6.1: 90 x 30 x 20 x 10 states."""
    return Grid([R_E + gd(ALT_MIN, ALT_MAX, q[0]), gd(-7.0, 7.0, q[1]), gd(1.145e-3, 1.168e-3, q[2]),
                 gd(M_DRY, M_0, q[3])])


def circular_orbit(altitude_m: float, mass: float = M_0) -> np.ndarray:
    """Initial state of a circular orbit: v_theta = sqrt(mu / r^3), v_r = 0, the x0 of Sections 2.6.1 and 2.6.2.2.

    Circular for the point-mass field only: with the J2 term of (2.65) it is the apoapsis of an eccentric orbit.
    At 300 km it is 5.72 m/s slower than the circular speed with J2, and the perigee lies about 20 km lower. So
    coasting from it, leo2 leaves G (280 km) after 4040 steps (2.2 h), and |v_r| reaches 11.6 m/s on the way
    (measured by stepping the model; ``tests/test_leo2.py``)."""
    r = R_E + altitude_m
    return np.array([r, 0.0, np.sqrt(MU / r**3), mass])


def drag_compensation_days(altitude_m: float) -> float:
    """How long the propellant can cancel the tangential drag of a circular orbit at this altitude:
    (m_0 - m_dry) c / F_D,theta with F_D,theta = A_theta rho c_d,theta v^2 / 2 (a bound on the controlled
    lifetime apart from the coasting before the first burn and after the last)."""
    r = R_E + altitude_m
    drag = A_T * RHO * CD_T * (MU / r) / 2.0
    return (M_0 - M_DRY) * C_EX / drag / 86400.0
