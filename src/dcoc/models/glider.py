"""Glider flight management, Section 4.6.2, (4.68).

State x = [h, s, d]: altitude h [ft], range s [miles], direction d in {-1, 1}. Controls u = [tau, sigma, v]:
climb a thermal (tau in {0, 1}), turn 180 deg (sigma in {0, 1}), horizontal speed v [mph] in 11 values (44
controls). Disturbance w = [w_th, w_d]: thermal strength {0, 100, 200} ft per step and updraft {-6.67, -3.33, 0,
3.33} ft/s, independent chains with state-dependent matrices: P_th for s <= 2 and s > 2 miles, P_d for s <= 3 and
s > 3 miles, so P_W(w' | w, x) = P_th(s) (x) P_d(s) (Kronecker product, w_th the slower index) in three regions
s <= 2, 2 < s <= 3, s > 3 of the current state. Delta t = 60 s, Delta h_turn = 250 ft,
v_z = 8.2582 - 0.287 v + 0.0038 v^2 [ft/s]. G = {h in [1000, 3000], s in [0, 5]} (d free), grid 15 x 15 (x 2).

Reading (``printed=False``, the default): tau = 1 is read as tau = 0 when w_th = 0, i.e. there is no climbing
without a thermal. As printed, tau = 1 with w_th = 0 gives h_{t+1} = h_t and s_{t+1} = s_t: the glider can hold
its altitude forever by "climbing" a zero-strength thermal, a policy that never leaves G exists, Assumption 4.1
fails and value iteration cannot converge (the test suite shows both). With the reading, an independent
implementation gave the dissertation's 205 conventional-VI iterations (Jacobi sweeps, V0 = 1, eps = 0.01).
"""

from __future__ import annotations

import numpy as np

from ..disturbances import StateDependentChain
from ..grid import Grid, gd
from ..problem import StochasticProblem
from ..sets import Box, control_product

DT, DH_TURN = 60.0, 250.0
W_TH = np.array([0.0, 100.0, 200.0])
W_D = np.array([-6.67, -3.33, 0.0, 3.33])
SPEEDS = np.array([34.0, 36.0, 38.0, 40.0, 42.0, 44.0, 46.0, 48.0, 52.0, 60.0, 66.0])
P_TH_NEAR = np.array([[0.7, 0.25, 0.05], [0.3, 0.55, 0.15], [0.2, 0.4, 0.4]])  # s <= 2
P_TH_FAR = np.array([[0.75, 0.05, 0.2], [0.3, 0.3, 0.4], [0.55, 0.2, 0.25]])  # s > 2
P_D_NEAR = np.array([[0.04, 0.25, 0.7, 0.01], [0.1, 0.25, 0.55, 0.1], [0.05, 0.1, 0.7, 0.15],
                     [0.01, 0.04, 0.75, 0.2]])  # s <= 3
P_D_FAR = np.array([[0.02, 0.07, 0.83, 0.08], [0.01, 0.08, 0.81, 0.1], [0.01, 0.03, 0.65, 0.31],
                    [0.01, 0.05, 0.54, 0.4]])  # s > 3


def sink_rate(v):
    """v_z [ft/s] at horizontal speed v [mph]."""
    return 8.2582 - 0.287 * v + 0.0038 * v**2


def glider_dynamics(printed: bool = False):
    def f(x, u, w):
        h, s, d = x[..., 0], x[..., 1], x[..., 2]
        tau, sigma, v = u[..., 0], u[..., 1], u[..., 2]
        wth, wd = w[..., 0], w[..., 1]
        if not printed:
            tau = np.where(wth > 0, tau, 0.0)
        h1 = h + (1 - sigma) * (tau * wth + DT * (wd - sink_rate(v)) * (1 - tau)) \
            - sigma * (DH_TURN * (1 - tau) - tau * wth)
        s1 = s + DT * (1 - sigma) * (1 - tau) * d * v / 3600.0
        d1 = d - 2 * sigma * np.sign(d)
        return np.stack([h1, s1, d1], axis=-1)

    return f


def glider_region(x):
    """0: s <= 2, 1: 2 < s <= 3, 2: s > 3 (the current range)."""
    s = x[..., 1]
    return np.where(s <= 2.0, 0, np.where(s <= 3.0, 1, 2))


def glider_chain() -> StateDependentChain:
    values = np.array([[a, b] for a in W_TH for b in W_D])
    mats = [np.kron(P_TH_NEAR, P_D_NEAR), np.kron(P_TH_FAR, P_D_NEAR), np.kron(P_TH_FAR, P_D_FAR)]
    return StateDependentChain(values, mats, glider_region, region_names=["s<=2", "2<s<=3", "s>3"])


def glider_problem(printed: bool = False, d_first: bool = False) -> StochasticProblem:
    """``d_first``: the same problem with the state ordered [d, h, s] (the order only matters to in-place
    sweeps, which visit the grid lexicographically)."""
    f, region = glider_dynamics(printed), glider_region
    lo, hi, names = [1000.0, 0.0, -1.0], [3000.0, 5.0, 1.0], ["h", "s", "d"]
    if d_first:
        perm, inv = [2, 0, 1], [1, 2, 0]
        f0 = f
        f = (lambda x, u, w: f0(x[..., inv], u, w)[..., perm])
        region = (lambda x: glider_region(x[..., inv]))
        lo, hi, names = [lo[i] for i in perm], [hi[i] for i in perm], [names[i] for i in perm]
    chain = glider_chain()
    chain = StateDependentChain(chain.values, chain.matrices, region, region_names=chain.region_names)
    return StochasticProblem(f, Box(lo, hi), control_product([0.0, 1.0], [0.0, 1.0], SPEEDS), chain,
                             name="glider" + ("-printed" if printed else "") + ("-dhs" if d_first else ""),
                             state_names=names, dt=DT)


def glider_grid(q: int = 15, d_first: bool = False) -> Grid:
    axes = [gd(1000.0, 3000.0, q), gd(0.0, 5.0, q), np.array([-1.0, 1.0])]
    return Grid([axes[2], axes[0], axes[1]] if d_first else axes)
