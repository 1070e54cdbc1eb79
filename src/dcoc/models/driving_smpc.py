"""The SMPC's linear models of the driving problem, Section 5.5.3: the disturbance chain (5.44), the lane-change
model (5.45)-(5.48) of MILP (5.51), the one-lane car-following model of LP (5.52) and ACC-MILP (5.55), and the
lane-choice model of MILP (5.60), each a :class:`dcoc.mathprog.LinearDCOC` that the tree-program builder of
:mod:`dcoc.smpc` takes, with the matrix E of the disturbance w = [v_1, v_2] and the extra rows of the program.

Car 1 is the closest car ahead in the ego's current lane at the root, car 2 the one in the other lane; the lane
indicator l_eta (binary) says in which of the two lanes the ego is at the next step (0: car 1's, 1: car 2's), so
l_eta0 = 1 is a lane change now and a later l_eta = 1 keeps the ego in car 2's lane.

Readings: (5.60l)-(5.60m) are printed with l_pre(eta) for eta in T_N \\ S_N (the root has no predecessor); read as
l_eta, the same node's indicator, as in (5.60j)-(5.60k) and in the z rows (5.51f)-(5.51i): y_i = l a_m,i. The
lane-change penalty (5.60q)-(5.60r) is sum beta_l |l_eta - l_pre(eta)| with l_pre(eta0) = 0; the previous node's
indicator is carried as a fifth state l_p (l_p' = l, l_p,0 = 0). M_i = -m_i = ``big``: the controllers pass
:func:`gap_bound`, a bound of |s_1|, |s_2| at every node that admissible accelerations can reach (an exact
reformulation of (5.48), and far tighter than a fixed large M, which leaves the LP relaxation loose). The rows of G
are tightened by ``margin`` (1e-6) so that a solution on the boundary, within HiGHS's tolerance, is still in the
plant's G.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..disturbances import MarkovChain
from ..mathprog.linear_model import LinearDCOC
from ..sets import Polytope
from ..validation import check_number
from .driving import ACCELERATIONS, DT, S_MAX, SPEEDS, V_MAX, V_MIN, DrivingCalibration, load_calibration

__all__ = ["SMPCDrivingModel", "smpc_chain", "lane_change_model", "lane_state_model", "lane_following_model",
           "lane_choice_model", "gap_bound", "A_MIN", "A_MAX"]

A_MIN, A_MAX = float(ACCELERATIONS.min()), float(ACCELERATIONS.max())
_S_SCALE = (0.0, S_MAX)


@dataclass(frozen=True)
class SMPCDrivingModel:
    """A linear model of the driving SMPC with what the tree program needs beside it: E (n, 2) maps w = [v_1, v_2]
    into the state; ``links`` the rows D_x x_eta + D_u u_pre(eta) <= h; ``beta`` the weight per control of
    gamma >= |u| (filled by :meth:`weights`); ``penalty_rows`` (P_x, P_u) of the lane-change penalty."""

    model: LinearDCOC
    E: np.ndarray
    links: tuple | None = None
    accel_index: int = 0
    penalty_rows: tuple | None = None

    def weights(self, beta_a: float) -> np.ndarray:
        """beta per control: beta_a on the acceleration (5.51m), (5.52f), (5.55g); 0 elsewhere."""
        b = np.zeros(self.model.p)
        b[self.accel_index] = beta_a
        return b

    def penalty(self, beta_l: float):
        """(P_x, P_u, weights) of beta_l |l_eta - l_pre(eta)| (5.60q)-(5.60r), or None."""
        if self.penalty_rows is None:
            return None
        return self.penalty_rows[0], self.penalty_rows[1], np.array([float(beta_l)])


def smpc_chain(calibration: DrivingCalibration | None = None) -> MarkovChain:
    """P_W,SMPC(w_i | w_j) = P_W(v_1^i, v_2^i | v_1^j, v_2^j, theta = 1) (5.44) on W = V x V (index i_1 |V| + i_2)."""
    cal = load_calibration() if calibration is None else calibration
    values = np.array([[v1, v2] for v1 in SPEEDS for v2 in SPEEDS])
    return MarkovChain(values, cal.p_w()[0])


def gap_bound(gaps, v_m0: float, depth: int, step: float = 50.0) -> float:
    """An upper bound of |s_i| over every node up to ``depth`` steps ahead of the gaps ``gaps`` (5.46), with car
    speeds in V and ego accelerations in [a_min, a_max] (v_m,k in [v_m0 + k dt a_min, v_m0 + k dt a_max]), plus 1 m,
    rounded up to a multiple of ``step`` (so that few distinct models are built)."""
    k = np.arange(depth + 1)
    ego_hi = np.concatenate([[0.0], np.cumsum(v_m0 + k[:-1] * DT * A_MAX)]) * DT
    ego_lo = np.concatenate([[0.0], np.cumsum(v_m0 + k[:-1] * DT * A_MIN)]) * DT
    out = 0.0
    for s0 in np.ravel(gaps):
        lo = s0 + k * DT * SPEEDS.min() - ego_hi
        hi = s0 + k * DT * SPEEDS.max() - ego_lo
        out = max(out, float(np.max(np.abs(lo))), float(np.max(np.abs(hi))))
    return float(step * np.ceil((out + 1.0) / step))


def _speed_rows(v_min, v_max, margin, n, iv):
    rows, b = [], []
    for sign, bound in ((1.0, v_max), (-1.0, -v_min)):
        r = np.zeros(n)
        r[iv] = sign
        rows.append(r)
        b.append(bound - margin)
    return rows, b


def _gap_row(n, i_s, iv, gap, sign=1.0):
    """sign (gap v_m - s) <= 0: s / v_m >= gap (sign 1) or s / v_m <= gap (sign -1)."""
    r = np.zeros(n)
    r[i_s], r[iv] = -sign, sign * gap
    return r


def _z_rows(p, il, iz, big):
    """(5.51f)-(5.51g): z_i - M l <= 0, -z_i + m l <= 0 (m = -M), for the z columns ``iz``."""
    rows = []
    for j in iz:
        for sign in (1.0, -1.0):
            r = np.zeros(p)
            r[j], r[il] = sign, -big
            rows.append(r)
    return rows, [0.0] * len(rows)


def _z_links(n, p, i_s, il, iz, big):
    """(5.51h)-(5.51i) for i = 1, 2 with m = -M: z_i,pre - s_i,eta + M l_pre <= M and -z_i,pre + s_i,eta + M l_pre
    <= M."""
    Dx, Du, h = [], [], []
    for s_col, z_col in zip(i_s, iz):
        for sign in (1.0, -1.0):
            dx, du = np.zeros(n), np.zeros(p)
            dx[s_col], du[z_col], du[il] = -sign, sign, big
            Dx.append(dx)
            Du.append(du)
            h.append(big)
    return np.array(Dx), np.array(Du), np.array(h)


def _check(v_min, v_max, big, margin):
    v_min = check_number(v_min, "v_min", 0.0, low_inclusive=False)
    v_max = check_number(v_max, "v_max", v_min, low_inclusive=False)
    return v_min, v_max, check_number(big, "big", 1.0), check_number(margin, "margin", 0.0)


def lane_change_model(v_min: float = V_MIN, v_max: float = V_MAX, *, big: float = 2000.0,
                      margin: float = 1e-6, finite_accelerations: bool = False) -> SMPCDrivingModel:
    """The model of MILP (5.51): x = [s_1, s_2, s_m, v_m], u = [a_m, l, z_1, z_2],

        s_i' = s_i + dt (v_i - v_m) (5.46),  s_m' = s_1' - z_1 + z_2 (5.45),  v_m' = v_m + dt a_m (5.47),

    G = {s_m / v_m >= 0.5 s, v_min <= v_m <= v_max} (5.53)-(5.54), U = A x {0, 1} with (5.48). With
    ``finite_accelerations`` the control is a_m / 2.5 in {-1, 0, 1} (the DP's A; for enumeration tests)."""
    v_min, v_max, big, margin = _check(v_min, v_max, big, margin)
    ka = A_MAX if finite_accelerations else 1.0
    A = np.array([[1.0, 0, 0, -DT], [0, 1.0, 0, -DT], [1.0, 0, 0, -DT], [0, 0, 0, 1.0]])
    B = np.array([[0.0, 0, 0, 0], [0, 0, 0, 0], [0, 0, -1.0, 1.0], [DT * ka, 0, 0, 0]])
    rows, b = _speed_rows(v_min, v_max, margin, 4, 3)
    G = Polytope([_gap_row(4, 2, 3, 0.5)] + rows, [-margin] + b)
    zr, zb = _z_rows(4, 1, (2, 3), big)
    U = Polytope([[1.0, 0, 0, 0], [-1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, -1.0, 0, 0]] + zr,
                 [A_MAX / ka, -A_MIN / ka, 1.0, 0.0] + zb)
    model = LinearDCOC(A, B, G, U, scale=([0.0, 0.0, 0.0, v_min], [S_MAX, S_MAX, S_MAX, v_max]),
                       integer_controls=np.array([finite_accelerations, True, False, False]),
                       name="driving SMPC, lane change (5.51)")
    E = DT * np.array([[1.0, 0], [0, 1.0], [1.0, 0], [0, 0]])
    return SMPCDrivingModel(model, E, _z_links(4, 4, (0, 1), 1, (2, 3), big))


def lane_state_model(v_min: float = V_MIN, v_max: float = V_MAX, *, big: float = 2000.0, margin: float = 1e-6,
                     finite_accelerations: bool = False) -> SMPCDrivingModel:
    """An exact reformulation of the model of MILP (5.51) with the ego's lane as a state in place of z_1, z_2 and
    s_m: x = [s_1, s_2, v_m, lambda], u = [a_m, l], lambda' = l (lambda_eta = l_pre(eta), 0: car 1's lane, 1: car
    2's; lambda_0 = 0), s_i' = s_i + dt (v_i - v_m) (5.46), v_m' = v_m + dt a_m (5.47), and the gap of (5.53) on
    the lane the ego is in by two big-M rows,

        s_1 - 0.5 v_m >= -M lambda,   s_2 - 0.5 v_m >= -M (1 - lambda),   M = big + 0.5 v_max + margin,

    with the speed rows (5.54). ``big`` bounds |s_i| at every node (:func:`gap_bound`), so a row is slack in the
    other lane. For lambda in {0, 1}, as l is binary in the MILP, this is the G of s_m = s_1 - z_1 + z_2 with z_i
    = l_pre s_i of (5.45), (5.51f)-(5.51i), and the optimum is (5.51)'s (tested against it and by enumeration). It
    has no z (2 variables fewer per inner node) and no link rows (5.51f)-(5.51i) (4 per node); HiGHS solves it
    faster, most of all without presolve (``benchmarks/bench_driving_smpc.py``). ``finite_accelerations`` as in
    :func:`lane_change_model`."""
    v_min, v_max, big, margin = _check(v_min, v_max, big, margin)
    ka = A_MAX if finite_accelerations else 1.0
    M = big + 0.5 * v_max + margin
    A = np.array([[1.0, 0, -DT, 0], [0, 1.0, -DT, 0], [0, 0, 1.0, 0], [0, 0, 0, 0]])
    B = np.array([[0.0, 0], [0, 0], [DT * ka, 0], [0, 1.0]])
    rows, b = _speed_rows(v_min, v_max, margin, 4, 2)
    gap1, gap2 = _gap_row(4, 0, 2, 0.5), _gap_row(4, 1, 2, 0.5)
    gap1[3], gap2[3] = -M, M
    G = Polytope([gap1, gap2] + rows, [-margin, M - margin] + b)
    U = Polytope([[1.0, 0], [-1.0, 0], [0, 1.0], [0, -1.0]], [A_MAX / ka, -A_MIN / ka, 1.0, 0.0])
    model = LinearDCOC(A, B, G, U, scale=([0.0, 0.0, v_min, 0.0], [S_MAX, S_MAX, v_max, 1.0]),
                       integer_controls=np.array([finite_accelerations, True]),
                       name="driving SMPC, lane change (5.51), lane as a state")
    E = DT * np.array([[1.0, 0], [0, 1.0], [0, 0], [0, 0]])
    return SMPCDrivingModel(model, E)


def lane_following_model(lane: int = 1, v_min: float = V_MIN, v_max: float = V_MAX, *, max_gap: float | None = None,
                         margin: float = 1e-6) -> SMPCDrivingModel:
    """One lane's car following, x = [s_j, v_m], u = [a_m,j], s_j' = s_j + dt (v_j - v_m), v_m' = v_m + dt a_m,j:
    G of (5.54) without the other lane (LP (5.52)), or with ``max_gap`` = 3 s the G of (5.57)-(5.58) (ACC-MILP
    (5.55)). ``lane`` 1 or 2 picks v_1 or v_2 of w."""
    if lane not in (1, 2):
        raise ValueError(f"lane must be 1 (car 1's) or 2 (car 2's), got {lane!r}")
    v_min, v_max, _, margin = _check(v_min, v_max, 1.0, margin)
    rows, b = _speed_rows(v_min, v_max, margin, 2, 1)
    gap_rows, gap_b = [_gap_row(2, 0, 1, 0.5)], [-margin]
    if max_gap is not None:
        gap_rows.append(_gap_row(2, 0, 1, check_number(max_gap, "max_gap", 0.5, low_inclusive=False), sign=-1.0))
        gap_b.append(-margin)
    model = LinearDCOC(np.array([[1.0, -DT], [0.0, 1.0]]), np.array([[0.0], [DT]]), Polytope(gap_rows + rows,
                       gap_b + b), Polytope([[1.0], [-1.0]], [A_MAX, -A_MIN]),
                       scale=([0.0, v_min], [S_MAX, v_max]), name=f"driving SMPC, lane {lane} following")
    E = np.zeros((2, 2))
    E[0, lane - 1] = DT
    return SMPCDrivingModel(model, E)


def lane_choice_model(v_min: float = V_MIN, v_max: float = V_MAX, *, big: float = 2000.0,
                      margin: float = 1e-6) -> SMPCDrivingModel:
    """The model of MILP (5.60): x = [s_1, s_2, s_m, v_m, l_p], u = [a_m,1, a_m,2, l, z_1, z_2, y_1, y_2] (the
    accelerations fixed per node to the lanes' solutions), v_m' = v_m + dt (a_m,1 - y_1 + y_2) (5.60e) with
    y_i = l a_m,i by (5.60j)-(5.60m), l_p' = l; G = {s_m / v_m >= 0.5 s} (5.61)."""
    v_min, v_max, big, margin = _check(v_min, v_max, big, margin)
    A = np.array([[1.0, 0, 0, -DT, 0], [0, 1.0, 0, -DT, 0], [1.0, 0, 0, -DT, 0], [0, 0, 0, 1.0, 0], [0, 0, 0, 0, 0]])
    B = np.zeros((5, 7))
    B[2, 3], B[2, 4] = -1.0, 1.0
    B[3, 0], B[3, 5], B[3, 6] = DT, -DT, DT
    B[4, 2] = 1.0
    G = Polytope([_gap_row(5, 2, 3, 0.5)], [-margin])
    rows, b = [], []
    for j in (0, 1):  # a_m,j in A
        for sign, bound in ((1.0, A_MAX), (-1.0, -A_MIN)):
            r = np.zeros(7)
            r[j] = sign
            rows.append(r)
            b.append(bound)
    rows += [np.eye(7)[2], -np.eye(7)[2]]
    b += [1.0, 0.0]
    zr, zb = _z_rows(7, 2, (3, 4), big)
    rows += zr
    b += zb
    for j, iy in ((0, 5), (1, 6)):  # (5.60j)-(5.60m) with l_eta
        for coef_y, coef_a, coef_l, rhs in ((1.0, 0.0, -A_MAX, 0.0), (-1.0, 0.0, A_MIN, 0.0),
                                            (1.0, -1.0, -A_MIN, -A_MIN), (-1.0, 1.0, A_MAX, A_MAX)):
            r = np.zeros(7)
            r[iy], r[j], r[2] = coef_y, coef_a, coef_l
            rows.append(r)
            b.append(rhs)
    model = LinearDCOC(A, B, G, Polytope(rows, b),
                       scale=([0.0, 0.0, 0.0, v_min, 0.0], [S_MAX, S_MAX, S_MAX, v_max, 1.0]),
                       integer_controls=np.eye(7, dtype=bool)[2], name="driving SMPC, lane choice (5.60)")
    E = DT * np.array([[1.0, 0], [0, 1.0], [1.0, 0], [0, 0], [0, 0]])
    Px, Pu = -np.eye(5)[4:5], np.eye(7)[2:3]
    return SMPCDrivingModel(model, E, _z_links(5, 7, (0, 1), 2, (3, 4), big), accel_index=0, penalty_rows=(Px, Pu))
