"""Spacecraft attitude with p reaction wheels and solar radiation pressure torque, Section 3.4.2.2 and Appendix D.

x = [phi, theta, psi, omega_1, omega_2, omega_3, nu_1, .., nu_p] (3.41): 3-2-1 Euler angles [rad], body rates
[rad/s], wheel spin rates [rad/s]; u = [nu_1', .., nu_p'] wheel accelerations in [-4, 4] rad/s^2.

Continuous time: the kinematics (D.2) and the rotational dynamics (D.5) solved for omega' (3.43):
omega' = Jbar^-1 (tau_srp - S[omega] (Jbar omega + J_w W nu) - J_w W u), nu' = u, Jbar = J + J_w W W^T (D.4).
Discrete time (3.42): Euler's forward method with dt = 2 s.

SRP torque (D.6)-(D.9): a cuboid of six flat panels, kappa = Phi_S / (c (r_SC/S / r_E/S)^2) with r_SC/S = 0.99 AU,
beta = 4 C_diff / 9, P_j = -kappa (q_j . q_S)(q_j + beta q_S) on each panel facing the Sun (q_j . q_S > 0) and
tau_j = S[r_j/O - r_C/O] A_j P_j. The Sun direction q_S|I of Table 3.3 is resolved in the body frame by the 3-2-1
rotation of the current Euler angles, q_S|B = R1(phi) R2(theta) R3(psi) q_S|I. The indicator I_j is written as
max(q_j . q_S, 0), which is the same function.

Reading of Table 3.3: the centre-of-mass offset r_C/O = [l_x, l_y, l_z] = [0, 0.5, 0] m, the cuboid
L_x x L_y x L_z = 2 x 2.5 x 5 m. The model is written once against :mod:`dcoc.symbolic` and evaluates with NumPy
(simulation) and CasADi (the NLP and the Jacobians of the linear model (3.48)-(3.49)).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..sets import Box
from ..symbolic import NUMPY

__all__ = ["ReactionWheelSpacecraft", "WHEEL_AXES", "WHEEL_SPEEDS_0", "attitude_rw", "X0_ANGLES", "X0_RATES",
           "ANGLE_LIMITS", "WHEEL_LIMITS", "U_MAX", "attitude_rw_models"]

DT = 2.0
WHEEL_AXES = (np.ones(3) / np.sqrt(3.0), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]))
WHEEL_SPEEDS_0 = {1: (100.0,), 2: (100.0, 230.0), 3: (100.0, 230.0, 249.7)}
X0_ANGLES = np.array([-0.001, 0.00035, -0.0105])  # (3.47a)
X0_RATES = np.array([3.5, 3.5, 35.0]) * 1e-5  # (3.47b)
ANGLE_LIMITS = np.array([0.00175, 0.00175, 0.0175])  # (3.46a)-(3.46b), symmetric
WHEEL_LIMITS = (10.0, 250.0)  # (3.46c)
U_MAX = 4.0
TIGHTENING = 1.004  # (3.45)
RATE_SCALE = 1e-3  # omega_j in [-1e-3, 1e-3] rad/s maps onto [0, 1] (Section 3.4.2.2)


@dataclass(frozen=True)
class ReactionWheelSpacecraft:
    """The parameters of Table 3.3 and the wheel axes W = [g_1, .., g_p] (D.3)."""

    W: np.ndarray
    J: np.ndarray = field(default_factory=lambda: np.diag([430.0, 1210.0, 1300.0]))
    Jw: float = 0.043
    L: np.ndarray = field(default_factory=lambda: np.array([2.0, 2.5, 5.0]))
    l: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.5, 0.0]))
    sun_I: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0))
    flux: float = 1367.0
    c: float = 299_792_458.0
    C_diff: float = 0.2
    distance_au: float = 0.99
    dt: float = DT

    def __post_init__(self):
        W = np.asarray(self.W, dtype=float)
        if W.ndim != 2 or W.shape[0] != 3 or W.shape[1] < 1:
            raise ValueError(f"W must have shape (3, p) with p >= 1 wheel axes as columns, got {W.shape}")
        if not np.allclose(np.linalg.norm(W, axis=0), 1.0):
            raise ValueError("the wheel axes (columns of W) must be unit vectors")
        object.__setattr__(self, "W", W)
        Jbar = np.asarray(self.J, dtype=float) + self.Jw * W @ W.T
        object.__setattr__(self, "Jbar", Jbar)
        object.__setattr__(self, "Jbar_inv", np.linalg.inv(Jbar))

    @property
    def p(self) -> int:
        return self.W.shape[1]

    @property
    def n(self) -> int:
        return 6 + self.p

    @property
    def kappa(self) -> float:
        """(D.6)."""
        return self.flux / (self.c * self.distance_au ** 2)

    def sun_body(self, angles, ops=NUMPY):
        """q_S|B = R1(phi) R2(theta) R3(psi) q_S|I (3-2-1 Euler angles)."""
        phi, th, psi = angles[0], angles[1], angles[2]
        s = self.sun_I
        a = [ops.cos(psi) * s[0] + ops.sin(psi) * s[1], -ops.sin(psi) * s[0] + ops.cos(psi) * s[1], s[2]]
        b = [ops.cos(th) * a[0] - ops.sin(th) * a[2], a[1], ops.sin(th) * a[0] + ops.cos(th) * a[2]]
        return [b[0], ops.cos(phi) * b[1] + ops.sin(phi) * b[2], -ops.sin(phi) * b[1] + ops.cos(phi) * b[2]]

    def srp_torque(self, angles, ops=NUMPY):
        """tau_srp (D.7)-(D.9) in the body frame."""
        qs = self.sun_body(angles, ops)
        kappa, beta = self.kappa, 4.0 * self.C_diff / 9.0
        L, l = self.L, self.l
        areas = (L[1] * L[2], L[0] * L[2], L[0] * L[1])
        total = None
        for i in range(3):
            for sign in (1.0, -1.0):
                normal = [0.0, 0.0, 0.0]
                normal[i] = sign
                lit = ops.positive(sign * qs[i])  # (q_j . q_S) I_j
                force = [-kappa * areas[i] * lit * (normal[k] + beta * qs[k]) for k in range(3)]
                arm = [sign * L[k] / 2.0 * (k == i) - l[k] for k in range(3)]
                tau = ops.cross(arm, force)
                total = tau if total is None else total + tau
        return total

    def rhs(self, x, u, ops=NUMPY):
        """dx/dt, (D.2) and (3.43)."""
        p = self.p
        phi, th = x[0], x[1]
        w = [x[3], x[4], x[5]]
        nu = [x[6 + i] for i in range(p)]
        uu = [u[i] for i in range(p)]
        kin = [w[0] + (ops.sin(phi) * w[1] + ops.cos(phi) * w[2]) * ops.tan(th),
               ops.cos(phi) * w[1] - ops.sin(phi) * w[2],
               (ops.sin(phi) * w[1] + ops.cos(phi) * w[2]) / ops.cos(th)]
        Wnu = [sum(self.W[k, i] * nu[i] for i in range(p)) for k in range(3)]
        Wu = [sum(self.W[k, i] * uu[i] for i in range(p)) for k in range(3)]
        Jb = self.Jbar
        h = [sum(Jb[k, j] * w[j] for j in range(3)) + self.Jw * Wnu[k] for k in range(3)]
        gyro = ops.cross(w, h)
        tau = self.srp_torque([x[0], x[1], x[2]], ops)
        rhs_w = ops.vector([tau[k] - gyro[k] - self.Jw * Wu[k] for k in range(3)])
        wdot = ops.matvec(self.Jbar_inv, rhs_w)
        return ops.vector(kin + [wdot[k] for k in range(3)] + uu)

    def step(self, x, u, ops=NUMPY):
        """x_{t+1} = x_t + dt f(x_t, u_t), (3.42)."""
        f = self.rhs(x, u, ops)
        return ops.vector([x[i] + self.dt * f[i] for i in range(self.n)])

    def G(self, tightened: bool = False) -> Box:
        """G (3.44)/(3.46) or the tightened G~ (3.45); the body rates are free."""
        a = ANGLE_LIMITS / (TIGHTENING if tightened else 1.0)
        lo = np.concatenate([-a, np.full(3, -np.inf), np.full(self.p, WHEEL_LIMITS[0])])
        hi = np.concatenate([a, np.full(3, np.inf), np.full(self.p, WHEEL_LIMITS[1])])
        return Box(lo, hi)

    def U(self) -> Box:
        return Box(np.full(self.p, -U_MAX), np.full(self.p, U_MAX))

    def scale(self):
        """The normalization ranges of Section 3.4.2.2: G~'s bounds and omega_j in [-1e-3, 1e-3]."""
        G = self.G(tightened=True)
        lo, hi = np.array(G.lower, dtype=float), np.array(G.upper, dtype=float)
        lo[3:6], hi[3:6] = -RATE_SCALE, RATE_SCALE
        return lo, hi

    def x0(self) -> np.ndarray:
        """(3.47) with the initial wheel speeds of the case with p wheels."""
        return np.concatenate([X0_ANGLES, X0_RATES, WHEEL_SPEEDS_0[self.p]])

    def reference(self) -> np.ndarray:
        """The linearization point of (3.48)-(3.49): angles and rates 0, the initial wheel speeds."""
        return np.concatenate([np.zeros(6), WHEEL_SPEEDS_0[self.p]])


def attitude_rw(p: int) -> ReactionWheelSpacecraft:
    """The spacecraft with the first p wheels of Section 3.4.2.2 (p = 1, 2 or 3)."""
    if p not in (1, 2, 3):
        raise ValueError(f"p (the number of wheels) must be 1, 2 or 3, got {p!r}")
    return ReactionWheelSpacecraft(W=np.stack(WHEEL_AXES[:p], axis=1))


def attitude_rw_models(p: int):
    """(spacecraft, nonlinear model (3.42)-(3.44), linear model (3.48)-(3.49)) of the case with p wheels: the
    nonlinear discrete-time model on G with the normalization of Section 3.4.2.2, and its linearization at
    :meth:`ReactionWheelSpacecraft.reference` by automatic differentiation (the SRP block T included)."""
    from ..mathprog.nonlinear_model import NonlinearDCOC, linearize

    sc = attitude_rw(p)
    model = NonlinearDCOC(lambda x, u, theta, ops: sc.step(x, u, ops), sc.n, sc.p, sc.G(), sc.U(),
                          scale=sc.scale(), name=f"attitude, {p} wheel(s)")
    return sc, model, linearize(model, sc.reference(), name=f"attitude, {p} wheel(s), linearized")
