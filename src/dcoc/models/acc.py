"""Adaptive cruise control, Section 4.6.3, (4.69), with the cut-in event as a hybrid mode (Section 4.5.2).

x = [s, v_f]: distance [m] and follower speed [m/s]; u = a in {-0.25, -0.125, 0, 0.125, 0.25} m/s^2; w = v_l, the
lead speed, a 21-state chain on {26.4, 26.645, ..., 31.3} m/s. s_{t+1} = s_t + Delta t (v_l - v_f),
v_{f,t+1} = v_f + Delta t a, Delta t = 1 s. G = {T_g = s / v_f in [0.5, 2.5] s, v_f <= 30 m/s}; grid 15 points
10..80 m times 10 points 25.4..30 m/s (successors beyond the grid box are clamped onto it).

Cut-in (mode 1): with probability 0.1 when T_g > 2.2 s at the nearest grid point (nn of (4.55) onto the grid),
another vehicle cuts in: the distance is set to half of the previous distance, s_{t+1} = s_t / 2 (reading: the
previous distance is s_t), v_f moves as usual, and the lead speed becomes 28.85 m/s (P_W of mode 1 sends every w to
28.85). Mode 0 is (4.69) with the lead-speed chain.

The lead-speed transition matrix is not printed in the dissertation (it cites "values similar to [37], based on
experimental data"). Shipped instead: ``data/acc_lead_speed_chain.csv``, a discretized mean-reverting random walk
built by :func:`lead_speed_chain_construction`: v' = v + kappa (mu - v) + sigma xi, xi ~ N(0, 1), mu = 28.85 m/s (the
centre of W, also the cut-in speed), kappa = 0.05 1/step (a 20 s correlation time), sigma = 0.2 m/s per step, the
Gaussian mass of each bin between midpoints (outer bins open). Results that depend on it (iteration counts, mean
exit times) are not comparable number for number with the dissertation's.

Two more chains, by name (``lead_speed_matrix(chain)``): ``"sumo"``, counted in SUMO traffic by
:mod:`dcoc.traffic.lead_speed` (``data/acc_lead_speed_sumo.json``, regenerated bit for bit by the command in its
``source``), and ``"persistent-B"``, the reconstruction made more persistent, (1 - B) P + B I (B in [0, 1)).
Measured on the SUMO chain (seed 0, 50,000 steps): SUMO's Krauss drivers (imperfection 0.5) change speed by about
0.9 m/s from one second to the next and drive below their desired speeds, so the counted chain is far less
persistent than the reconstruction (probability of keeping the bin 0.1-0.2 away from the lowest speed, against
0.38) and spends most of its time in the lowest speed of W: it is not the "experimental data" chain the dissertation
describes, and the studies keep the reconstruction for their main keys and report the others beside it.
"""

from __future__ import annotations

from importlib import resources

import numpy as np
from scipy.stats import norm

from ..disturbances import MarkovChain, ModeModel
from ..grid import Grid, gd
from ..problem import StochasticProblem
from ..sets import FiniteControls, Polytope

DT = 1.0
LEAD_SPEEDS = np.round(np.linspace(26.4, 31.3, 21), 6)
CONTROLS = np.array([-0.25, -0.125, 0.0, 0.125, 0.25])
CUT_IN_SPEED, CUT_IN_PROBABILITY, CUT_IN_GAP = 28.85, 0.1, 2.2
CHAIN_FILE = "acc_lead_speed_chain.csv"
SUMO_CHAIN_FILE = "acc_lead_speed_sumo.json"
KAPPA, SIGMA, MU = 0.02, 0.245, 28.85


def lead_speed_chain_construction(kappa: float = KAPPA, sigma: float = SIGMA, mu: float = MU) -> np.ndarray:
    """The discretized mean-reverting random walk on LEAD_SPEEDS (rows: current speed)."""
    v = LEAD_SPEEDS
    edges = np.concatenate([[-np.inf], 0.5 * (v[1:] + v[:-1]), [np.inf]])
    m = v + kappa * (mu - v)
    cdf = norm.cdf((edges[None, :] - m[:, None]) / sigma)
    P = np.diff(cdf, axis=1)
    return P / P.sum(axis=1, keepdims=True)


def lead_speed_matrix(chain: str = "reconstructed") -> np.ndarray:
    """A lead-speed transition matrix (21 x 21): ``"reconstructed"`` (the shipped CSV), ``"sumo"`` (counted in
    SUMO traffic) or ``"persistent-B"`` ((1 - B) P + B I of the reconstruction)."""
    if chain == "reconstructed":
        with resources.files("dcoc.models.data").joinpath(CHAIN_FILE).open() as fh:
            return np.loadtxt(fh, delimiter=",")
    if chain == "sumo":
        return sumo_lead_speed_matrix()
    if isinstance(chain, str) and chain.startswith("persistent-"):
        try:
            b = float(chain.split("-", 1)[1])
        except ValueError:
            b = -1.0
        if not 0.0 <= b < 1.0:
            raise ValueError(f"chain 'persistent-B' needs B in [0, 1), got {chain!r}")
        return (1.0 - b) * lead_speed_matrix() + b * np.eye(len(LEAD_SPEEDS))
    raise ValueError(f"chain must be 'reconstructed', 'sumo' or 'persistent-B', got {chain!r}")


def sumo_lead_speed_file() -> dict:
    """The shipped SUMO counts (``counts``, ``speeds``, ``source``)."""
    import json

    return json.loads(resources.files("dcoc.models.data").joinpath(SUMO_CHAIN_FILE).read_text())


def sumo_lead_speed_matrix() -> np.ndarray:
    return chain_from_counts(sumo_lead_speed_file()["counts"])


def chain_from_counts(counts) -> np.ndarray:
    """Row-normalized transition counts; a row never observed keeps its state (probability 1 on the diagonal)."""
    counts = np.asarray(counts, dtype=float)
    if counts.ndim != 2 or counts.shape[0] != counts.shape[1] or np.any(counts < 0):
        raise ValueError(f"counts must be a square array of non-negative counts, got shape {counts.shape}")
    rows = counts.sum(axis=1, keepdims=True)
    return np.where(rows > 0, counts / np.where(rows > 0, rows, 1.0), np.eye(len(counts)))


def lead_speed_chain(chain: str = "reconstructed") -> MarkovChain:
    return MarkovChain(LEAD_SPEEDS, lead_speed_matrix(chain))


def acc_grid() -> Grid:
    return Grid([gd(10.0, 80.0, 15), gd(25.4, 30.0, 10)])


def acc_G() -> Polytope:
    """T_g in [0.5, 2.5] and v_f <= 30 as C x <= b."""
    return Polytope([[-1.0, 0.5], [1.0, -2.5], [0.0, 1.0]], [0.0, 0.0, 30.0])


def _dynamics(x, u, w, theta):
    s, vf = x[..., 0], x[..., 1]
    s1 = np.where(theta == 1, 0.5 * s, s + DT * (w[..., 0] - vf))
    return np.stack([s1, vf + DT * u[..., 0]], axis=-1)


def cut_in_modes(grid: Grid | None = None, chain: str = "reconstructed") -> ModeModel:
    """Mode 1 (cut-in) with probability 0.1 where T_g > 2.2 s at nn(x) on ``grid`` (default: the DP grid)."""
    n = len(LEAD_SPEEDS)
    to_cut_in = np.zeros((n, n))
    to_cut_in[:, int(np.argmin(np.abs(LEAD_SPEEDS - CUT_IN_SPEED)))] = 1.0
    P0 = lead_speed_matrix(chain)

    def probabilities(x, u, w):
        p1 = np.where(x[:, 0] / x[:, 1] > CUT_IN_GAP, CUT_IN_PROBABILITY, 0.0)
        return np.stack([1.0 - p1, p1], axis=1)

    return ModeModel(2, probabilities, np.stack([P0, to_cut_in]), x_support=grid or acc_grid(),
                     names=["no cut-in", "cut-in"])


def acc_problem(cut_in: bool = True, chain: str = "reconstructed") -> StochasticProblem:
    """The ACC problem with the lead-speed ``chain`` (see :func:`lead_speed_matrix`); ``cut_in=False`` gives the
    linear model without the cut-in event (the SMPC's model)."""
    sfx = "" if chain == "reconstructed" else f" ({chain} chain)"
    if cut_in:
        return StochasticProblem(_dynamics, acc_G(), FiniteControls(CONTROLS[:, None]), lead_speed_chain(chain),
                                 modes=cut_in_modes(chain=chain), name="acc" + sfx, state_names=["s", "v_f"], dt=DT)
    return StochasticProblem(lambda x, u, w: _dynamics(x, u, w, np.zeros(x.shape[:-1], dtype=np.int64)), acc_G(),
                             FiniteControls(CONTROLS[:, None]), lead_speed_chain(chain), name="acc-no-cut-in" + sfx,
                             state_names=["s", "v_f"], dt=DT)


def acc_x0() -> np.ndarray:
    """The initial state used here (not printed): both cars at 28.85 m/s, T_g = 1.5 s (the middle of G)."""
    return np.array([1.5 * CUT_IN_SPEED, CUT_IN_SPEED])


def acc_linear_model():
    """The SMPC's model (Section 5.5.2): (4.69) as x' = A x + B a + E v_l without the cut-in, a in
    [-0.25, 0.25] m/s^2 (continuous), normalized on the DP grid's ranges."""
    from ..mathprog.linear_model import LinearDCOC
    from ..sets import Box

    return LinearDCOC(np.array([[1.0, -DT], [0.0, 1.0]]), np.array([[0.0], [DT]]), acc_G(), Box([-0.25], [0.25]),
                      scale=([10.0, 25.4], [80.0, 30.0]), name="acc (linear, no cut-in)")


ACC_E = np.array([[DT], [0.0]])
