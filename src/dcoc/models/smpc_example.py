"""The stochastic linear time-varying system (5.43) of Section 5.5.1:
r1' = r1 + 0.1 r2, r2' = -0.1 r1 + 1.2 r2 + 0.5 sin(t / 2) u + w, u in [-1, 1], w in {-1, 0, 1} from the printed
chain, G = [-2, 2]^2, x0 = [0, 0], w0 = -1.

Three views of the same system: the SMPC's linear model (``linear_model``), the simulated plant with the time
in the state (``plant``: x = [r1, r2, t], so that it is time-invariant), and the problem of one time step for the
DP reference (``problem_at(t)``, controls gd(-1, 1, 21))."""

from __future__ import annotations

import numpy as np

from ..disturbances import MarkovChain
from ..grid import Grid, gd
from ..problem import StochasticProblem
from ..sets import Box, FiniteControls

A = np.array([[1.0, 0.1], [-0.1, 1.2]])
W_VALUES = np.array([-1.0, 0.0, 1.0])
P_W = np.array([[0.0, 0.8, 0.2], [0.3, 0.5, 0.2], [0.35, 0.4, 0.25]])
E = np.array([[0.0], [1.0]])
X0 = np.array([0.0, 0.0])
W0 = 0  # w0 = -1


def B_at(t):
    return np.array([[0.0], [0.5 * np.sin(t / 2.0)]])


def chain() -> MarkovChain:
    return MarkovChain(W_VALUES, P_W)


def linear_model():
    from ..mathprog.linear_model import LinearDCOC

    return LinearDCOC(A, B_at, Box([-2.0, -2.0], [2.0, 2.0]), Box([-1.0], [1.0]), name="(5.43)")


def _step(x, u, w, t):
    r1, r2 = x[..., 0], x[..., 1]
    return np.stack([r1 + 0.1 * r2, -0.1 * r1 + 1.2 * r2 + 0.5 * np.sin(t / 2.0) * u[..., 0] + w[..., 0]], axis=-1)


def plant() -> StochasticProblem:
    def f(x, u, w):
        t = x[..., 2]
        return np.concatenate([_step(x, u, w, t), (t + 1.0)[..., None]], axis=-1)

    return StochasticProblem(f, Box([-2.0, -2.0, -np.inf], [2.0, 2.0, np.inf]), FiniteControls([[-1.0], [1.0]]),
                             chain(), name="(5.43) plant", state_names=["r1", "r2", "t"])


def problem_at(t: int, n_controls: int = 21) -> StochasticProblem:
    return StochasticProblem(lambda x, u, w: _step(x, u, w, float(t)), Box([-2.0, -2.0], [2.0, 2.0]),
                             FiniteControls(gd(-1.0, 1.0, n_controls)), chain(), name=f"(5.43) at t = {t}")


def dp_grid(q: int) -> Grid:
    return Grid([gd(-2.0, 2.0, q), gd(-2.0, 2.0, q)])
