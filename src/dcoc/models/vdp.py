"""Forced van der Pol oscillator 1, Section 2.6.2.1, (2.71)-(2.72).

x = [r1, r2, r3], x_{t+1} = x_t + Delta t [r2, s, 1], s = u sin(omega r3) + mu (1 - r1^2) r2 - r1, Delta t = 0.01 s,
omega = 10 1/s, G = {r1 in [1, 3], r2 in [1, 3]}, U = {-10, ..., 10}.

The printed model has mu = 2. With it, a fine time-indexed DP gives an optimum of only about 33 steps from
x0 = [1.5, 3, 0], below the 52-59 of Table 2.1; with mu = 1 it gives about 63, consistent with the table. Both
are offered (``mu``); the printed value is the default. r3 = t Delta t is time, so the same model is also given
as a 2-D time-varying problem for backward induction.
"""

from __future__ import annotations

import numpy as np

from ..grid import Grid, gd
from ..problem import Problem
from ..sets import Box, FiniteControls

DT = 0.01
OMEGA = 10.0
X0 = np.array([1.5, 3.0, 0.0])
CONTROLS = np.arange(-10.0, 11.0)


def vdp_problem(mu: float = 2.0) -> Problem:
    """The 3-D time-invariant model (time r3 in the state)."""

    def f(x, u):
        r1, r2, r3 = x[..., 0], x[..., 1], x[..., 2]
        s = u[..., 0] * np.sin(OMEGA * r3) + mu * (1.0 - r1**2) * r2 - r1
        return np.stack([r1 + DT * r2, r2 + DT * s, r3 + DT], axis=-1)

    G = Box([1.0, 1.0, -np.inf], [3.0, 3.0, np.inf])
    return Problem(f, G, FiniteControls(CONTROLS), name=f"vdp1-mu{mu:g}", state_names=["r1", "r2", "r3"], dt=DT)


def vdp_time_varying(mu: float = 2.0) -> Problem:
    """The same model as a 2-D time-varying problem, r3 = t Delta t."""

    def f(x, u, t):
        r1, r2 = x[..., 0], x[..., 1]
        r3 = np.asarray(t) * DT
        s = u[..., 0] * np.sin(OMEGA * r3) + mu * (1.0 - r1**2) * r2 - r1
        return np.stack([r1 + DT * r2, r2 + DT * s], axis=-1)

    return Problem(f, Box([1.0, 1.0], [3.0, 3.0]), FiniteControls(CONTROLS), time_varying=True,
                   name=f"vdp1-tv-mu{mu:g}", state_names=["r1", "r2"], dt=DT)


def vdp_grid(q0: int) -> Grid:
    """GD(a, b, [q0, q0, q0]) with a = [1, 1, 0], b = [3, 3, 1 s]."""
    return Grid.GD([1.0, 1.0, 0.0], [3.0, 3.0, 1.0], [q0, q0, q0])


def vdp_fine_grid(q: int) -> Grid:
    return Grid([gd(1.0, 3.0, q), gd(1.0, 3.0, q)])
