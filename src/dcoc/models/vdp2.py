"""Forced van der Pol oscillator 2, Section 2.6.3.1, (2.75)-(2.76), with the time step in the state:
x = [r1, r2, t], r1' = r1 + dt r2, r2' = r2 + dt (alpha sin(omega t dt) + 2 (1 - r1^2) r2 - r1), t' = t + 1,
dt = 0.001 s, G = {r1 in [1, 2], r2 in [1, 2]} (t free), x0 = [1, 2, 0].

Reading (calibrated independently): omega = 5 "Hz" is used as 5 rad/s in sin(omega t dt), with the factor 2 kept;
a fine time-indexed DP then gives an optimum of about 633 steps, consistent with Table 2.5, while 2 pi x 5 rad/s
gives more than 700. The two-control case reads omega in {0, 0.5, ..., 5} the same way. The t axis of the grids
ends at 1000; later times are clamped onto the last layer.
"""

from __future__ import annotations

import numpy as np

from ..grid import Grid, gd
from ..problem import Problem
from ..sets import Box, FiniteControls, control_product

DT = 0.001
X0 = np.array([1.0, 2.0, 0.0])


def _f(x, u):
    r1, r2, t = x[..., 0], x[..., 1], x[..., 2]
    alpha, omega = u[..., 0], u[..., 1]
    return np.stack([r1 + DT * r2, r2 + DT * (alpha * np.sin(omega * t * DT) + 2 * (1 - r1**2) * r2 - r1),
                     t + 1.0], axis=-1)


def vdp2_problem(controls: str = "1u") -> Problem:
    if controls == "1u":
        U = FiniteControls(np.column_stack([gd(-10.0, 10.0, 21), np.full(21, 5.0)]))
    elif controls == "2u":
        U = control_product([-10.0, 0.0, 10.0], np.arange(0.0, 5.01, 0.5))
    else:
        raise ValueError(f"controls must be '1u' or '2u', got {controls!r}")
    return Problem(_f, Box([1.0, 1.0, -np.inf], [2.0, 2.0, np.inf]), U, name=f"vdp2-{controls}",
                   state_names=["r1", "r2", "t"], dt=DT)


def vdp2_grid(kind: str = "nominal-1u") -> Grid:
    if kind == "nominal-1u":
        return Grid([gd(1.0, 2.0, 4), gd(1.0, 2.0, 4), gd(0.0, 1000.0, 10)])
    if kind == "dense-1u":
        return Grid([gd(1.0, 2.0, 105), gd(1.0, 2.0, 105), gd(0.0, 1000.0, 105)])
    if kind == "nominal-2u":
        return Grid([gd(1.0, 2.0, 15), gd(1.0, 2.0, 15), gd(0.0, 1000.0, 30)])
    raise ValueError(f"unknown grid {kind!r}")
