"""Stochastic pendulum, Section 4.6.1, (4.67): a horizontal disturbance force F_w from a Markov chain.

phi' = phi + dt omega, omega' = omega + dt (M_u / (m l^2) - g_E / l sin(phi) - F_w / (m l) cos(phi)), dt = 0.1 s,
l = 1 m, m = 1 kg; the dynamics are driven by the current disturbance w_t. G = [-0.4, 0.4] x [-1.2, 1.2],
U = gd(-1, 1, 21) N m, W = {-1.75, -0.75, 0, 0.75, 1.75} N with the printed P_W.
"""

from __future__ import annotations

import numpy as np

from ..disturbances import MarkovChain
from ..grid import Grid, gd
from ..problem import StochasticProblem
from ..sets import Box, FiniteControls

DT, L, M, G_E = 0.1, 1.0, 1.0, 9.81
W = np.array([-1.75, -0.75, 0.0, 0.75, 1.75])
P_W = np.array([[0.25, 0.4, 0.35, 0.0, 0.0],
                [0.35, 0.2, 0.25, 0.2, 0.0],
                [0.2, 0.3, 0.25, 0.15, 0.1],
                [0.1, 0.1, 0.5, 0.2, 0.1],
                [0.2, 0.1, 0.3, 0.2, 0.2]])


def pendulum_dynamics(x, u, w):
    phi, om = x[..., 0], x[..., 1]
    acc = u[..., 0] / (M * L**2) - G_E / L * np.sin(phi) - w[..., 0] / (M * L) * np.cos(phi)
    return np.stack([phi + DT * om, om + DT * acc], axis=-1)


def pendulum_problem() -> StochasticProblem:
    return StochasticProblem(pendulum_dynamics, Box([-0.4, -1.2], [0.4, 1.2]), FiniteControls(gd(-1.0, 1.0, 21)),
                             MarkovChain(W, P_W), name="pendulum", state_names=["phi", "omega"], dt=DT)


def pendulum_grid() -> Grid:
    return Grid([gd(-0.4, 0.4, 9), gd(-1.2, 1.2, 25)])
