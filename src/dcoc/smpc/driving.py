"""Tree-based SMPC for the driving problem of Section 5.5.3: Algorithm 5.3 (the lane-change MILP (5.51), the
one-lane LP (5.52) when the time limit is hit) and the hybrid SMPC of Algorithm 5.4 (ACC-MILP (5.55) or the
cruise controller (5.62) for each lane, then the lane-choice MILP (5.60)).

Both are controllers of :mod:`dcoc.closed_loop` on the driving plant of :mod:`dcoc.models.driving` (x = [s_c, s_o,
v_m(, L)], w the index of the pair [v_c, v_o] on V x V, u = [a_m, l_m]), so the Monte Carlo of the calibrated
hybrid model and the SUMO closed loop of :mod:`dcoc.traffic` run them unchanged. The root of every tree is the
current state: car 1 is the closest car ahead in the current lane (s_1 = s_m = s_c), car 2 the one in the other
lane (s_2 = s_o), w_eta0 = [v_c, v_o]; the tree T_N(w) of Algorithm 5.1 on the chain (5.44) is built once per w.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..mathprog.solver import HighsSolver
from ..models.driving import V_MAX, V_MIN, DrivingCalibration
from ..models.driving_smpc import (A_MAX, A_MIN, gap_bound, lane_change_model, lane_choice_model,
                                   lane_following_model, lane_state_model, smpc_chain)
from ..validation import check_int, check_number
from .controller import StepRecord, TreeControllerLoop
from .programs import TemplateCache, solve_from_zero
from .tree import ScenarioTree, TreeCache

__all__ = ["LaneChangeSMPC", "HybridLaneSMPC", "cruise_acceleration", "cruise_tree_accelerations"]


def cruise_acceleration(v_m, v_cruise: float, K_p: float = 0.25, a_min: float = A_MIN, a_max: float = A_MAX):
    """p_v(v_m, v_cruise) of (5.62): K_p (v_cruise - v_m) saturated to [a_min, a_max]."""
    return np.clip(K_p * (v_cruise - np.asarray(v_m, dtype=float)), a_min, a_max)


def cruise_tree_accelerations(tree: ScenarioTree, v_m0: float, v_cruise: float, K_p: float = 0.25,
                              dt: float = 1.0) -> np.ndarray:
    """Steps 8-12 of Algorithm 5.4: a_eta = p_v(v_m,eta, v_cruise) at every inner node, v_m,xi = v_m,eta + dt a_eta
    for its successors (children come after their parents). Returns a per inner node (the order of
    ``TreeProgram.inner``)."""
    v = np.empty(tree.N + 1)
    a = np.zeros(tree.N + 1)
    v[0] = v_m0
    a[0] = cruise_acceleration(v[0], v_cruise, K_p)
    for k in range(1, tree.N + 1):
        v[k] = v[tree.parent[k]] + dt * a[tree.parent[k]]
        a[k] = cruise_acceleration(v[k], v_cruise, K_p)
    return a[~tree.is_leaf]


def _root(x):
    x = np.asarray(x, dtype=float)
    return float(x[0]), float(x[1]), float(x[2])


@dataclass
class _DrivingSMPCBase(TreeControllerLoop):
    N: int
    t_max: float = 1.0
    beta_a: float = 0.01
    calibration: DrivingCalibration | None = None
    v_min: float | None = None
    v_max: float | None = None
    records: list = field(default_factory=list)

    def _setup(self, milp_options=None):
        self.N = check_int(self.N, "N", 1)
        self.t_max = check_number(self.t_max, "t_max (seconds)", 0.0, low_inclusive=False)
        self.beta_a = check_number(self.beta_a, "beta_a", 0.0)
        self.v_min = V_MIN if self.v_min is None else self.v_min
        self.v_max = V_MAX if self.v_max is None else self.v_max
        self.chain = smpc_chain(self.calibration)
        self.trees = TreeCache(self.chain, self.N)
        self.milp = HighsSolver(time_limit=self.t_max, options=milp_options)  # under t_max
        self.exact = HighsSolver()
        # the one-lane MILPs (2 states): HiGHS's presolve and restarts cost up to 1.4 s on them, 20-40 ms without
        self.small = HighsSolver(options={"presolve": "off"})
        self._models = {}
        self.templates = TemplateCache()  # the programs' x0-free parts, per model and tree

    def _with_big(self, factory, tree: ScenarioTree, gaps, vm):
        """The model of ``factory`` with M = gap_bound for this root (cached per M)."""
        big = gap_bound(gaps, vm, int(tree.depth.max()))
        key = (factory, big)
        if key not in self._models:
            self._models[key] = factory(self.v_min, self.v_max, big=big)
        return self._models[key]

    def _solve(self, m, tree, x0, kind, solver):
        prog = self.templates(m.model, tree, self.chain.values, kind=kind, E=m.E, beta=m.weights(self.beta_a),
                              links=m.links, big_m=100.0).program(x0)
        return prog, solve_from_zero(prog, solver)


def _lane_state_root(sc, so, vm):
    return [sc, so, vm, 0.0]  # lambda_0 = 0: the ego in car 1's lane


def _printed_root(sc, so, vm):
    return [sc, so, sc, vm]  # s_m,0 = s_1,0


#: the two forms of MILP (5.51): the model, its root state from (s_c, s_o, v_m), HiGHS's options
LANE_CHANGE_FORMS = {"lane-state": (lane_state_model, _lane_state_root, {"presolve": "off"}),
                     "printed": (lane_change_model, _printed_root, {})}


@dataclass
class LaneChangeSMPC(_DrivingSMPCBase):
    """Algorithm 5.3: MILP (5.51) on T_N(w) under the time limit ``t_max``; when it is hit (or no solution), LP
    (5.52) for the current lane and no lane change. N = 50, t_max = 1 s, beta_a = 0.01 in Section 5.5.3.2.

    form : ``"lane-state"`` (default): (5.51) with the lane as a state (:func:`lane_state_model`, the same optimum,
        solved without presolve); ``"printed"``: with z_1, z_2 and s_m as printed (:func:`lane_change_model`)."""

    N: int = 50
    form: str = "lane-state"

    def __post_init__(self):
        if self.form not in LANE_CHANGE_FORMS:
            raise ValueError(f"form must be one of {sorted(LANE_CHANGE_FORMS)}, got {self.form!r}")
        self._factory, self._root_state, options = LANE_CHANGE_FORMS[self.form]
        self._setup(milp_options=options)
        self.current_lane = lane_following_model(1, self.v_min, self.v_max)

    def plant_control(self, x, w: int, t: int = 0) -> np.ndarray:
        t_start = time.perf_counter()
        sc, so, vm = _root(x)
        tree = self.trees(int(w))
        model = self._with_big(self._factory, tree, (sc, so), vm)
        prog, out = self._solve(model, tree, self._root_state(sc, so, vm), "milp", self.milp)
        if out.status == "time_limit" or not out.has_solution:  # Steps 7-8 and 14-15
            prog, lp = self._solve(self.current_lane, tree, [sc, vm], "lp", self.exact)
            if not lp.has_solution:
                raise RuntimeError(f"both MILP (5.51) ({out.message}) and LP (5.52) ({lp.message}) failed at t = {t}")
            u, used = np.array([prog.root_control(lp.x)[0], 0.0]), "lp"
        else:
            r = prog.root_control(out.x)
            u, used = np.array([r[0], float(round(r[1]))]), "milp"
        self.records.append(StepRecord(time.perf_counter() - t_start, used, str(out.status)))
        return u


@dataclass
class HybridLaneSMPC(_DrivingSMPCBase):
    """Algorithm 5.4: for each lane j the accelerations of ACC-MILP (5.55) on T_N(w), or of the cruise controller
    (5.62) when s_j / v_m > 3 s; then MILP (5.60) (beta_l on lane changes) under ``t_max`` for l, and the chosen
    lane's root acceleration. When the time limit is hit: lane 1's acceleration, no lane change. N = 35, t_max = 1
    s, beta_a = 0.01, beta_l = 1, K_p = 0.25, v_cruise = v_min in Section 5.5.3.3."""

    N: int = 35
    beta_l: float = 1.0
    v_cruise: float | None = None
    K_p: float = 0.25
    max_gap: float = 3.0

    def __post_init__(self):
        self._setup()
        self.beta_l = check_number(self.beta_l, "beta_l", 0.0)
        self.K_p = check_number(self.K_p, "K_p", 0.0, low_inclusive=False)
        self.v_cruise = self.v_min if self.v_cruise is None else check_number(self.v_cruise, "v_cruise", 0.0)
        self.follow = [lane_following_model(j, self.v_min, self.v_max, max_gap=self.max_gap) for j in (1, 2)]

    def lane_accelerations(self, tree: ScenarioTree, s: float, vm: float, lane: int) -> np.ndarray:
        """Steps 6-15 for lane ``lane`` (1 or 2): a_m,j at every inner node."""
        if s / vm > self.max_gap:
            return cruise_tree_accelerations(tree, vm, self.v_cruise, self.K_p)
        prog, out = self._solve(self.follow[lane - 1], tree, [s, vm], "milp", self.small)
        if not out.has_solution:
            raise RuntimeError(f"ACC-MILP (5.55) for lane {lane} failed: {out.message}")
        return prog.node_controls(out.x)[:, 0].copy()

    def plant_control(self, x, w: int, t: int = 0) -> np.ndarray:
        t_start = time.perf_counter()
        sc, so, vm = _root(x)
        tree = self.trees(int(w))
        a1 = self.lane_accelerations(tree, sc, vm, 1)
        a2 = self.lane_accelerations(tree, so, vm, 2)
        fixed = np.full((a1.size, 7), np.nan)
        fixed[:, 0], fixed[:, 1] = a1, a2
        choice = self._with_big(lane_choice_model, tree, (sc, so), vm)
        prog = self.templates(choice.model, tree, self.chain.values, kind="milp", E=choice.E, links=choice.links,
                              penalty=choice.penalty(self.beta_l), big_m=100.0).program([sc, so, sc, vm, 0.0], fixed)
        out = solve_from_zero(prog, self.milp)
        if out.status == "time_limit" or not out.has_solution:  # Steps 19-21
            u, used = np.array([a1[0], 0.0]), "lane-1"
        else:
            lane = float(round(prog.root_control(out.x)[2]))
            u, used = np.array([a2[0] if lane else a1[0], lane]), "milp"
        self.records.append(StepRecord(time.perf_counter() - t_start, used, str(out.status)))
        return u
