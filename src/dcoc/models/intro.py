"""Example (1.1) of Section 1.1: r1' = r1 - u + 1, r2' = r2 - 0.1 u, u in [0, 1], G = [-3, 3] x [0, 1].

From (-3, 1) the optimal exit time is 17: the budget sum u <= 10 (r2 from 1 to 0) must cover the drift of r1,
sum u >= t - 6. The control set is discretized as gd(0, 1, 11); on the grid gd(-3, 3, 61) x gd(0, 1, 101) every
successor of a grid point is a grid point, so grid DP is exact. G carries a feasibility tolerance of 1e-9 so that
rounding (r2 = 1 - 10 * 0.1) does not push a point on the boundary out of G.
"""

from __future__ import annotations

import numpy as np

from ..grid import Grid, gd
from ..problem import Problem
from ..sets import Box, FiniteControls

X0 = np.array([-3.0, 1.0])


def intro_dynamics(x, u):
    return np.stack([x[..., 0] - u[..., 0] + 1.0, x[..., 1] - 0.1 * u[..., 0]], axis=-1)


def intro_problem(n_controls: int = 11) -> Problem:
    return Problem(intro_dynamics, Box([-3.0, 0.0], [3.0, 1.0], atol=1e-9),
                   FiniteControls(gd(0.0, 1.0, n_controls)), name="intro", state_names=["r1", "r2"])


def intro_linear_model():
    """The same example as a linear DCOC problem (3.7) for the programs of Chapter 3 (u in [0, 1] continuous)."""
    from ..mathprog.linear_model import LinearDCOC

    return LinearDCOC(np.eye(2), np.array([[-1.0], [-0.1]]), Box([-3.0, 0.0], [3.0, 1.0]), Box([0.0], [1.0]),
                      np.array([1.0, 0.0]), name="intro (linear)")


def intro_grid() -> Grid:
    return Grid([gd(-3.0, 3.0, 61), gd(0.0, 1.0, 101)])
