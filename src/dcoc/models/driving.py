"""The hybrid driving model of Section 4.5.1 with the lane-change limit of Section 4.5.4, (4.50)-(4.57), (4.65),
(4.66).

x = [s_c, s_o, v_m, L]: the gaps [m] to the closest cars ahead in the current and the other lane, the ego's speed
[m/s] and the lane-change-limit state L; u = [a_m, l_m] in U = {-2.5, 0, 2.5} m/s^2 x {0, 1}; w = [v_c, v_o], the
two cars' speeds, a chain on V x V (V = {62, 71, 80, 89, 98} km/h); theta in {1, ..., 7} (mode index theta - 1)
the transition of the closest cars (:mod:`dcoc.traffic.scenes`). Delta t = 1 s, s_max = 90 m, d = 6 m.

    s_c' = min{s_max, s_c + dt (v_c - v_m)} (theta 1, 2), init_c (3, 4, 7), min{s_max, s_o + dt (v_o - v_m)} (5, 6)
    s_o' = min{s_max, s_o + dt (v_o - v_m)} (1, 4), init_o (2, 3, 5), min{s_max, s_c + dt (v_c - v_m)} (6, 7)
    v_m' = v_m + dt a_m,   L' = min{L_max, L + dt / s} - L_max l_m
    G = {s_c / v_m >= 0.5 s, L >= 0, v_min <= v_m <= v_max}

P_theta(p | nn_T(T_g,c), nn_T(T_g,o), l), P_W(v_q, v_r | v_i, v_j, p) (4.54), init_c and init_o (4.56)-(4.57) on
T = {0.5, 1, ..., 3} s are estimated from counts of observed events (the dissertation divides the number of times
an event is observed by the number of observations); the counts come from SUMO traffic (:mod:`dcoc.traffic`) and
are shipped in ``data/driving_calibration.json``. Rules for cells without observations (stated, not tuned):

* P_theta(. | i, j, l) with no count: the counts of (i, j) pooled over l; if still none, the nearest (i', j') in T x
  T (Euclidean, ties to the first) with counts for that l.
* P_W(. | w, p) with no count: the row of w pooled over all p; if still none (a pair of speeds never observed),
  the two cars change speed independently, each by its own observed chain (its transitions pooled over p and the
  other car's speed); a speed never observed at all stays.
* init_c / init_o (i, j, p) with no count: the mean over all (i, j) for that p; if none, s_max.

Measured on the shipped counts (200,000 SUMO steps): the closest car ahead bins to 62 / 71 / 80 / 89 / 98 km/h in
45.3 / 42.2 / 9.8 / 2.1 / 0.6 % of the steps although the desired speeds are uniform on V (faster cars queue behind
slower ones and leave the range of detection; Krauss dawdling), so with v_min = 71 km/h the ego mostly closes on a
slow car: the exit times of this model are far below the dissertation's.

One pair of speeds is never observed: both cars at 98 km/h (w = 24), and no observed pair ever moves into it. An
earlier rule let such a pair stay (w' = w), which made it absorbing: an ego at 98 km/h keeping its gap behind two
98 km/h cars then leaves G only through a cut-in. Its exit time was of the order of 1e6 s, so value iteration
(k = 1) did not converge there. Measured with that rule, without the lane-change limit on the 8^2 x 4 grid: after
200,000 sweeps the 232 states in G with w = 24 still grew by 0.945 a sweep, while every other state had e = 0
exactly. With the lane-change limit, the 2^3 grid needed 5565 sweeps. The present rule (each car by its own chain)
gives 733 and 424 sweeps. Runs that start from an observed pair are the same under both rules.

Readings: the time gaps use the state at t (T_g = s / v_m of (4.50)); s_o has no lower clamp in (4.53), so the DP
grid's s_o axis [-d, s_max] clamps successors below it; a lane change (l = 1) is always allowed by U and excluded by
G through L >= 0 (it needs L >= L_max - 1).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from ..disturbances import MarkovChain, ModeModel
from ..grid import Grid, gd
from ..problem import StochasticProblem
from ..sets import FiniteControls, Polytope
from ..validation import check_number

__all__ = ["DrivingCalibration", "driving_problem", "driving_grid", "driving_x0", "driving_w0", "SPEEDS", "GAPS",
           "ACCELERATIONS", "CALIBRATION_FILE", "load_calibration"]

SPEEDS = np.array([62.0, 71.0, 80.0, 89.0, 98.0]) / 3.6
GAPS = np.array([0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
ACCELERATIONS = np.array([-2.5, 0.0, 2.5])
DT, S_MAX, CAR_LENGTH, L_MAX = 1.0, 90.0, 6.0, 10.0
V_MIN, V_MAX = SPEEDS[1], SPEEDS[4]
N_THETA = 7
CALIBRATION_FILE = "driving_calibration.json"
_INIT_C_MODES, _INIT_O_MODES = (3, 4, 7), (2, 3, 5)


def _own_speed_chain(counts) -> np.ndarray:
    """One car's speed chain from its counted transitions (pooled over theta and the other car's speed); a speed
    never observed stays."""
    rows = counts.sum(axis=-1, keepdims=True)
    return np.where(rows > 0, counts / np.where(rows > 0, rows, 1.0), np.eye(len(counts)))


def nn_index(values, support) -> np.ndarray:
    """Index of the nearest point of the sorted 1-d ``support`` (4.55), ties to the lower one."""
    values = np.asarray(values, dtype=float)
    j = np.clip(np.searchsorted(support, values), 1, len(support) - 1)
    lo, hi = support[j - 1], support[j]
    return np.where(values - lo <= hi - values, j - 1, j)


def speed_pair_index(v_c, v_o) -> np.ndarray:
    """Index i_c * |V| + i_o of the pair of binned speeds (nn onto V)."""
    return nn_index(v_c, SPEEDS) * len(SPEEDS) + nn_index(v_o, SPEEDS)


@dataclass
class DrivingCalibration:
    """Counts of observed events, and the tables derived from them under the module's empty-cell rules.

    theta_counts (|T|, |T|, 2, 7): theta given nn(T_g,c), nn(T_g,o), l.  w_counts (7, |W|, |W|): w -> w' given theta.
    init_c_sum, init_o_sum, init_c_count, init_o_count (|T|, |T|, 7): the new gaps after theta.
    source: how the counts were made (the command that regenerates them).
    """

    theta_counts: np.ndarray
    w_counts: np.ndarray
    init_c_sum: np.ndarray
    init_c_count: np.ndarray
    init_o_sum: np.ndarray
    init_o_count: np.ndarray
    source: dict = field(default_factory=dict)

    def __post_init__(self):
        nT, nW = len(GAPS), len(SPEEDS) ** 2
        shapes = {"theta_counts": (nT, nT, 2, N_THETA), "w_counts": (N_THETA, nW, nW), "init_c_sum": (nT, nT, N_THETA),
                  "init_c_count": (nT, nT, N_THETA), "init_o_sum": (nT, nT, N_THETA),
                  "init_o_count": (nT, nT, N_THETA)}
        for name, shape in shapes.items():
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
            if not np.isfinite(a).all() or (name.endswith("count") or name.endswith("counts")) and (a < 0).any():
                raise ValueError(f"{name} must hold finite counts >= 0")
            setattr(self, name, a)

    # -- derived tables -----------------------------------------------------------------------------------------
    def p_theta(self) -> np.ndarray:
        """P_theta(p | T_i, T_j, l), shape (|T|, |T|, 2, 7), rows summing to 1."""
        C = self.theta_counts.copy()
        pooled = C.sum(axis=2)
        nT = len(GAPS)
        for i in range(nT):
            for j in range(nT):
                for l in range(2):
                    if C[i, j, l].sum() == 0 and pooled[i, j].sum() > 0:
                        C[i, j, l] = pooled[i, j]
        filled = C.sum(axis=-1) > 0
        out = C.copy()
        ii, jj = np.meshgrid(GAPS, GAPS, indexing="ij")
        for l in range(2):
            if not filled[..., l].any():
                raise ValueError(f"no theta observations with l = {l}")
            src = np.argwhere(filled[..., l])
            for i, j in np.argwhere(~filled[..., l]):
                d = (ii[src[:, 0], src[:, 1]] - GAPS[i]) ** 2 + (jj[src[:, 0], src[:, 1]] - GAPS[j]) ** 2
                k = src[int(np.argmin(d))]
                out[i, j, l] = C[k[0], k[1], l]
        return out / out.sum(axis=-1, keepdims=True)

    def p_w(self) -> np.ndarray:
        """P_W(w' | w, p), shape (7, |W|, |W|), rows summing to 1."""
        C = self.w_counts.copy()
        pooled = C.sum(axis=0)
        nV = len(SPEEDS)
        pairs = pooled.reshape(nV, nV, nV, nV)          # (i_c, i_o, i_c', i_o')
        car_c, car_o = _own_speed_chain(pairs.sum(axis=(1, 3))), _own_speed_chain(pairs.sum(axis=(0, 2)))
        for w in np.flatnonzero(pooled.sum(axis=-1) == 0):
            pooled[w] = np.outer(car_c[w // nV], car_o[w % nV]).ravel()
        for p in range(N_THETA):
            for w in range(C.shape[1]):
                if C[p, w].sum() == 0:
                    C[p, w] = pooled[w]
        return C / C.sum(axis=-1, keepdims=True)

    @staticmethod
    def _means(total, count) -> np.ndarray:
        out = np.full(total.shape, S_MAX)
        for p in range(N_THETA):
            n = count[..., p].sum()
            fallback = total[..., p].sum() / n if n > 0 else S_MAX
            out[..., p] = np.where(count[..., p] > 0, total[..., p] / np.maximum(count[..., p], 1), fallback)
        return out

    def init_c(self) -> np.ndarray:
        """init_c(T_i, T_j, p) (4.56), shape (|T|, |T|, 7) (used for theta in {3, 4, 7})."""
        return self._means(self.init_c_sum, self.init_c_count)

    def init_o(self) -> np.ndarray:
        """init_o(T_i, T_j, p) (4.57), shape (|T|, |T|, 7) (used for theta in {2, 3, 5})."""
        return self._means(self.init_o_sum, self.init_o_count)

    def coverage(self) -> dict:
        """Counts per cell: the smallest and the number of empty (T_g,c, T_g,o, l) cells, events per theta."""
        cells = self.theta_counts.sum(axis=-1)
        return {"transitions": int(self.theta_counts.sum()), "empty_theta_cells": int((cells == 0).sum()),
                "fewest_in_a_theta_cell": int(cells.min()),
                "per_theta": self.theta_counts.sum(axis=(0, 1, 2)).astype(int).tolist(),
                "empty_w_rows": int((self.w_counts.sum(axis=-1) == 0).sum()),
                "lane_change_commands": int(self.theta_counts[:, :, 1].sum())}

    # -- storage ------------------------------------------------------------------------------------------------
    def to_json(self) -> str:
        """A deterministic JSON text (sorted keys; integer counts as integers)."""
        def enc(a):
            a = np.asarray(a)
            return a.astype(np.int64).tolist() if np.all(a == np.round(a)) else a.tolist()

        doc = {"format": "dcoc.driving_calibration/1", "source": self.source,
               "gaps_s": GAPS.tolist(), "speeds_mps": SPEEDS.tolist()}
        for name in ("theta_counts", "w_counts", "init_c_sum", "init_c_count", "init_o_sum", "init_o_count"):
            doc[name] = enc(getattr(self, name))
        return json.dumps(doc, sort_keys=True, separators=(",", ":")) + "\n"

    @classmethod
    def from_json(cls, text: str) -> "DrivingCalibration":
        doc = json.loads(text)
        if doc.get("format") != "dcoc.driving_calibration/1":
            raise ValueError(f"not a dcoc driving calibration (format {doc.get('format')!r})")
        if not (np.allclose(doc["gaps_s"], GAPS) and np.allclose(doc["speeds_mps"], SPEEDS)):
            raise ValueError("the calibration was made on other sets T or V")
        return cls(**{k: np.asarray(doc[k], dtype=float) for k in ("theta_counts", "w_counts", "init_c_sum",
                                                                    "init_c_count", "init_o_sum", "init_o_count")},
                   source=doc.get("source", {}))


def load_calibration(path=None) -> DrivingCalibration:
    """The shipped calibration (``path=None``) or one written by ``dcoc calibrate-traffic``."""
    if path is None:
        with resources.files("dcoc.models.data").joinpath(CALIBRATION_FILE).open() as fh:
            return DrivingCalibration.from_json(fh.read())
    with open(path) as fh:
        return DrivingCalibration.from_json(fh.read())


def driving_G(v_min: float = V_MIN, v_max: float = V_MAX, lane_limit: bool = True) -> Polytope:
    """(4.66) as C x <= b: 0.5 v_m - s_c <= 0, -L <= 0, -v_m <= -v_min, v_m <= v_max (a 1e-9 tolerance for the
    speeds, which move in steps of 2.5 m/s on V)."""
    rows = [[-1.0, 0.0, 0.5], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]
    b = [0.0, -float(v_min), float(v_max)]
    if lane_limit:
        rows = [r + [0.0] for r in rows] + [[0.0, 0.0, 0.0, -1.0]]
        b = b + [0.0]
    return Polytope(rows, b, atol=1e-9)


def driving_problem(calibration: DrivingCalibration | None = None, *, v_min: float = V_MIN, v_max: float = V_MAX,
                    L_max: float = L_MAX, lane_limit: bool = True) -> StochasticProblem:
    """The stochastic hybrid problem (4.58) of Section 4.5.4; ``lane_limit=False`` drops L (x = [s_c, s_o, v_m])."""
    cal = load_calibration() if calibration is None else calibration
    if not isinstance(cal, DrivingCalibration):
        raise TypeError(f"calibration must be a DrivingCalibration or None, got {type(cal).__name__}")
    v_min, v_max = check_number(v_min, "v_min", 0.0, low_inclusive=False), check_number(v_max, "v_max", v_min)
    L_max = check_number(L_max, "L_max", 1.0)
    P_theta, P_W, init_c, init_o = cal.p_theta(), cal.p_w(), cal.init_c(), cal.init_o()

    def dynamics(x, u, w, theta):
        sc, so, vm = x[..., 0], x[..., 1], x[..., 2]
        i, j = nn_index(sc / vm, GAPS), nn_index(so / vm, GAPS)
        p = np.asarray(theta) + 1
        keep_c = np.minimum(S_MAX, sc + DT * (w[..., 0] - vm))
        keep_o = np.minimum(S_MAX, so + DT * (w[..., 1] - vm))
        new_c, new_o = init_c[i, j, p - 1], init_o[i, j, p - 1]
        sc1 = np.where(p <= 2, keep_c, np.where((p == 5) | (p == 6), keep_o, new_c))
        so1 = np.where((p == 1) | (p == 4), keep_o, np.where(p >= 6, keep_c, new_o))
        out = [sc1, so1, vm + DT * u[..., 0]]
        if lane_limit:
            out.append(np.minimum(L_max, x[..., 3] + DT) - L_max * u[..., 1])
        return np.stack(out, axis=-1)

    def probabilities(x, u, w):
        i, j = nn_index(x[:, 0] / x[:, 2], GAPS), nn_index(x[:, 1] / x[:, 2], GAPS)
        return P_theta[i, j, np.round(u[:, 1]).astype(np.int64)]

    values = np.array([[vc, vo] for vc in SPEEDS for vo in SPEEDS])
    pooled = P_W.mean(axis=0)
    modes = ModeModel(N_THETA, probabilities, P_W, names=[f"theta = {p}" for p in range(1, N_THETA + 1)])
    U = FiniteControls([[a, l] for l in (0.0, 1.0) for a in ACCELERATIONS])
    names = ["s_c", "s_o", "v_m", "L"] if lane_limit else ["s_c", "s_o", "v_m"]
    return StochasticProblem(dynamics, driving_G(v_min, v_max, lane_limit), U, MarkovChain(values, pooled),
                             modes=modes, name="driving" if lane_limit else "driving (no lane-change limit)",
                             state_names=names, dt=DT)


def driving_grid(n: int, n_vm: int = 4, *, v_min: float = V_MIN, v_max: float = V_MAX, L_max: float = L_MAX,
                 lane_limit: bool = True) -> Grid:
    """The grid of Table 4.3: n points of s_c on [0.5 v_min, s_max], n of s_o on [-d, s_max], n_vm of v_m on
    [v_min, v_max] (4: the speeds of V that G admits, which a_m keeps on the grid) and n of L on [0, L_max]."""
    axes = [gd(0.5 * v_min, S_MAX, n), gd(-CAR_LENGTH, S_MAX, n), gd(v_min, v_max, n_vm)]
    if lane_limit:
        axes.append(gd(0.0, L_max, n))
    return Grid(axes)


def driving_x0(L_max: float = L_MAX, lane_limit: bool = True) -> np.ndarray:
    """s_c,0 = 90 m, s_o,0 = 50 m, v_m,0 = 80 km/h, L_0 = L_max (Section 4.5.4)."""
    x = [S_MAX, 50.0, SPEEDS[2]]
    return np.array(x + [L_max] if lane_limit else x)


def driving_w0() -> int:
    """v_c,0 = 80 km/h, v_o,0 = 71 km/h: the chain index."""
    return int(speed_pair_index(SPEEDS[2], SPEEDS[1]))
