"""Underactuated spacecraft attitude with two reaction wheels (axes 1 and 3), Section 3.4.1.2.

x = [phi, theta, psi, omega_1, omega_2, omega_3, omega_w1, omega_w3] (3-2-1 Euler angles [rad], body rates
[rad/s], wheel spin rates [rad/s]), u = [alpha_w1, alpha_w3] in [-1, 1]^2 rad/s^2. J = diag(800, 800, 300) kg m^2,
J_w = 0.01 kg m^2, constant external torque M = [-1.2e-5, -1e-5, 0.9e-5] N m, Delta t = 2 s.

Continuous-time model: the 3-2-1 kinematics, and Euler's equations with the wheel momentum h = J_w [w_w1, 0, w_w3]:
J omega' = M - omega x (J omega + h) - J_w [alpha_1, 0, alpha_3], omega_w' = alpha.

Linear model (``attitude_linear_model("physical")``): the Jacobian of that model at omega = 0, wheel rates
(190, -100) and Euler angles 0, discretized by Euler's method, with d = Delta t f(x_lin, 0). Reading: the printed
A (identity kinematics rows phi' = phi + 2 omega_1, ...) is the linearization at zero Euler angles; the set G is
centred at 45 deg and x0 has angles of 45 deg (pi/4), which the identity kinematics carries unchanged. This
linearization reproduces every printed entry of A (0.0025 -> .003, 0.00475 -> .005, 0.01267 -> .013) and d_1, d_3,
but gives B = diag-like (-2.5e-5, -6.67e-5) and d_2 = -2.5e-8 where the dissertation prints -.5e-5, -.7e-5 and
-.5e-8: the printed B and d read as misprints with a dropped leading digit. ``attitude_linear_model("printed")``
uses the printed matrices as they stand.

G: phi, theta in 45 +- 0.005 deg, psi in 45 +- 0.05 deg, omega_w1 in [10, 200], omega_w3 in [-200, -10] rad/s.
Normalization ranges (Section 3.4.1.2): G's bounds, omega_1, omega_2 in +-1e-4 and omega_3 in +-1e-2 rad/s.
"""

from __future__ import annotations

import numpy as np

from ..sets import Box

DT = 2.0
J = np.array([800.0, 800.0, 300.0])
JW = 0.01
M_EXT = np.array([-1.2e-5, -1.0e-5, 0.9e-5])
X_LIN = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 190.0, -100.0])
DEG = np.pi / 180.0
X0 = np.array([45 * DEG, 45 * DEG, 45 * DEG, 0.0, 0.0, 0.0, 190.0, -100.0])

A_PRINTED = np.eye(8)
A_PRINTED[0, 3] = A_PRINTED[1, 4] = A_PRINTED[2, 5] = 2.0
A_PRINTED[3, 4], A_PRINTED[4, 3], A_PRINTED[4, 5], A_PRINTED[5, 4] = 0.003, -0.003, -0.005, 0.013
B_PRINTED = np.zeros((8, 2))
B_PRINTED[3, 0], B_PRINTED[5, 1], B_PRINTED[6, 0], B_PRINTED[7, 1] = -0.5e-5, -0.7e-5, 2.0, 2.0
D_PRINTED = np.array([0.0, 0.0, 0.0, -3e-8, -0.5e-8, 6e-8, 0.0, 0.0])


def attitude_rhs(x, u):
    """dx/dt of the nonlinear continuous-time model (one state (8,) and control (2,))."""
    phi, th = x[0], x[1]
    w = x[3:6]
    h = JW * np.array([x[6], 0.0, x[7]])
    kin = np.array([w[0] + (w[1] * np.sin(phi) + w[2] * np.cos(phi)) * np.tan(th),
                    w[1] * np.cos(phi) - w[2] * np.sin(phi),
                    (w[1] * np.sin(phi) + w[2] * np.cos(phi)) / np.cos(th)])
    wdot = (M_EXT - np.cross(w, J * w + h) - JW * np.array([u[0], 0.0, u[1]])) / J
    return np.concatenate([kin, wdot, u])


def linearize(x_lin=X_LIN, u_lin=np.zeros(2), dt: float = DT, h: float = 1e-6):
    """Euler discretization of the Jacobian at (x_lin, u_lin): A = I + dt df/dx, B = dt df/du,
    d = dt f(x_lin, u_lin) - (A - I) x_lin - B u_lin, so that x' = A x + B u + d is exact at x_lin."""
    f0 = attitude_rhs(x_lin, u_lin)
    Jx = np.column_stack([(attitude_rhs(x_lin + h * e, u_lin) - attitude_rhs(x_lin - h * e, u_lin)) / (2 * h)
                          for e in np.eye(8)])
    Ju = np.column_stack([(attitude_rhs(x_lin, u_lin + h * e) - attitude_rhs(x_lin, u_lin - h * e)) / (2 * h)
                          for e in np.eye(2)])
    A = np.eye(8) + dt * Jx
    B = dt * Ju
    d = dt * f0 - dt * Jx @ x_lin - B @ u_lin
    return A, B, d


def attitude_G() -> Box:
    lo = np.array([44.995 * DEG, 44.995 * DEG, 44.95 * DEG, -np.inf, -np.inf, -np.inf, 10.0, -200.0])
    hi = np.array([45.005 * DEG, 45.005 * DEG, 45.05 * DEG, np.inf, np.inf, np.inf, 200.0, -10.0])
    return Box(lo, hi)


def attitude_scale():
    G = attitude_G()
    lo, hi = G.lower.copy(), G.upper.copy()
    lo[3:6], hi[3:6] = [-1e-4, -1e-4, -1e-2], [1e-4, 1e-4, 1e-2]
    return lo, hi


def attitude_linear_model(which: str = "physical"):
    from ..mathprog.linear_model import LinearDCOC

    if which == "physical":
        A, B, d = linearize()
        # the angle rows of the kinematics at zero angles are exact: drop the 1e-17 finite-difference noise
        A, B, d = np.where(np.abs(A) < 1e-12, 0.0, A), np.where(np.abs(B) < 1e-14, 0.0, B), d
    elif which == "printed":
        A, B, d = A_PRINTED, B_PRINTED, D_PRINTED
    else:
        raise ValueError(f"which must be 'physical' or 'printed', got {which!r}")
    return LinearDCOC(A, B, attitude_G(), Box([-1.0, -1.0], [1.0, 1.0]), d, scale=attitude_scale(),
                      name=f"attitude-linear ({which})")
