"""The SMPC loop of Algorithm 5.2 as a controller: for the current (x, w, t) the tree T_N(w) (cached per w,
Section 5.5), MILP (5.27) under the time limit t_max (from scratch, or from the zero controls as the driving SMPCs),
LP (5.41) when the limit is hit, and the root control u_eta0 applied (5.39). Every call records its wall time
and which program answered."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..disturbances import MarkovChain
from ..mathprog.linear_model import LinearDCOC
from ..mathprog.solver import HighsSolver
from ..validation import check_int
from .programs import TemplateCache, solve_from_zero
from .tree import TreeCache

__all__ = ["SMPCController", "StepRecord", "TreeControllerLoop"]


@dataclass
class StepRecord:
    wall_time: float
    program: str  # "milp", or the fallback that answered: "lp" (Step 13 of Algorithm 5.2 / 14 of 5.3), "lane-1"
    milp_status: str


class TreeControllerLoop:
    """What every tree-based SMPC controller shares: the batch call of the controller protocol (one
    ``plant_control(x, w, t)`` per row), the step records, their timing, and no per-run state to reset."""

    records: list

    def plant_control(self, x, w: int, t: int) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, X, t=None, W=None) -> np.ndarray:
        if W is None:
            raise TypeError(f"{type(self).__name__} needs the disturbance index: call it as controller(x, t, w)")
        X = np.atleast_2d(np.asarray(X, dtype=float))
        T = np.zeros(X.shape[0], dtype=np.int64) if t is None else np.broadcast_to(np.asarray(t), (X.shape[0],))
        W = np.broadcast_to(np.asarray(W), (X.shape[0],))
        return np.stack([np.asarray(self.plant_control(X[i], int(W[i]), int(T[i])), dtype=float)
                         for i in range(X.shape[0])])

    def reset(self, x0=None, w0=None, t0: int = 0) -> None:
        """The trees and the step records are kept across runs (the trees depend only on w)."""

    def checkpoint_state(self) -> dict:
        """The step records, for a closed-loop checkpoint (:mod:`dcoc.closed_loop_checkpoint`): a resumed Monte
        Carlo times every step of its runs."""
        return {"wall_time": [r.wall_time for r in self.records], "program": [r.program for r in self.records],
                "milp_status": [str(r.milp_status) for r in self.records]}

    def restore_state(self, state: dict) -> None:
        self.records[:] = [StepRecord(float(t), str(p), str(s)) for t, p, s in
                           zip(state["wall_time"], state["program"], state["milp_status"], strict=True)]

    def merge(self, other: "TreeControllerLoop") -> None:
        """Append the step records of ``other``, a copy of this controller that ran some of the runs elsewhere
        (a Monte-Carlo batch on a Dask worker), so that :meth:`timing` counts every step."""
        self.records.extend(other.records)

    def timing(self) -> dict:
        """Steps, mean and worst wall time per control [ms], and how often each fallback answered."""
        ts = np.array([r.wall_time for r in self.records])
        lp = sum(r.program == "lp" for r in self.records)
        other = sum(r.program != "milp" for r in self.records)
        return {"steps": int(ts.size), "mean_ms": float(1e3 * ts.mean()) if ts.size else None,
                "worst_ms": float(1e3 * ts.max()) if ts.size else None, "lp_fallbacks": int(lp),
                "fallbacks": int(other)}


@dataclass
class SMPCController(TreeControllerLoop):
    """A controller of :mod:`dcoc.closed_loop`: ``controller(x, t, w)`` on batches (x (k, n) of the plant, w (k,)
    disturbance indices; t is the plant's step, the model's time comes from ``state_map``).

    model : the SMPC's linear model (A_t, B_t, G_t, U_t) of (5.1); ``E`` maps the disturbance values into it.
    state_map : plant state -> (model state, t), default (x, 0) for time-invariant models.
    zero_start : False (default): HiGHS solves each program from scratch. True: from the zero controls, as the
        driving SMPCs do (:func:`dcoc.smpc.programs.solve_from_zero`: a MIP start, and no solve where that plan
        costs 0; about 1.6x faster on deep trees). The optimum is the same. Where several plans reach it (with
        beta = 0, every plan whose tree has no exit costs 0), HiGHS returns a vertex (controls at their bounds)
        and the zero start applies the zero control, so the closed loops differ. The dissertation describes its
        beta = 0 SMPC as making frequent velocity changes (Section 5.5.2), as the vertex does; hence the default.
    """

    model: LinearDCOC
    chain: MarkovChain
    N: int
    t_max: float = 10.0
    E: np.ndarray | None = None
    beta: float = 0.0
    normalize_leaves: bool = False
    big_m: float = 100.0
    state_map: object = None
    zero_start: bool = False
    records: list = field(default_factory=list)

    def __post_init__(self):
        self.N = check_int(self.N, "N", 1)
        if not self.t_max > 0:
            raise ValueError(f"t_max must be > 0 seconds, got {self.t_max}")
        if not isinstance(self.zero_start, (bool, np.bool_)):
            raise TypeError(f"zero_start must be True or False, got {self.zero_start!r}")
        self.trees = TreeCache(self.chain, self.N, self.normalize_leaves)
        self.templates = TemplateCache()  # the programs' x0-free parts, per tree (none kept for a time-varying model)
        self.milp = HighsSolver(time_limit=self.t_max)
        self.lp = HighsSolver()

    def control(self, x, w: int, t: int = 0) -> np.ndarray:
        t_start = time.perf_counter()
        tree = self.trees(int(w))
        args = dict(t0=int(t), E=self.E, big_m=self.big_m, beta=self.beta)
        prog = self.templates(self.model, tree, self.chain.values, kind="milp", **args).program(x)
        out = self._solve(prog, self.milp)
        used = "milp"
        if out.status == "time_limit" or not out.has_solution:  # Steps 7-9 and 13
            prog = self.templates(self.model, tree, self.chain.values, kind="lp", **args).program(x)
            lp = self._solve(prog, self.lp)
            if not lp.has_solution:
                raise RuntimeError(f"both MILP (5.27) ({out.message}) and LP (5.41) ({lp.message}) failed at t = {t}")
            sol, used = lp.x, "lp"
        else:
            sol = out.x
        self.records.append(StepRecord(time.perf_counter() - t_start, used, out.status))
        return prog.root_control(sol).copy()

    def _solve(self, prog, solver):
        return solve_from_zero(prog, solver) if self.zero_start else solver.solve(prog)

    def plant_control(self, x, w: int, t: int) -> np.ndarray:
        xm, tm = (x, 0) if self.state_map is None else self.state_map(x)
        return self.control(xm, w, int(tm))
