"""HiGHS (through highspy) for the LPs and MILPs of Chapters 3 and 5, with a time limit and an honest status:
'optimal', 'time_limit' (with or without an incumbent: ``has_solution``), 'infeasible', 'unbounded' or 'error'."""

from __future__ import annotations

import time
from dataclasses import dataclass

import highspy
import numpy as np

from ..result import SolveResult, Status
from .programs import Program
from .quiet import c_stdout_silenced

__all__ = ["SolveOutcome", "HighsSolver"]

INF = highspy.kHighsInf
_STATUS = {
    highspy.HighsModelStatus.kOptimal: "optimal",
    highspy.HighsModelStatus.kTimeLimit: "time_limit",
    highspy.HighsModelStatus.kInfeasible: "infeasible",
    highspy.HighsModelStatus.kUnbounded: "unbounded",
    highspy.HighsModelStatus.kUnboundedOrInfeasible: "infeasible",
    highspy.HighsModelStatus.kIterationLimit: "iteration_limit",
    highspy.HighsModelStatus.kSolutionLimit: "time_limit",
    highspy.HighsModelStatus.kInterrupt: "time_limit",
}


@dataclass(kw_only=True, repr=False)
class SolveOutcome(SolveResult):
    """One HiGHS solve: status 'optimal', 'time_limit' (with or without an incumbent: ``has_solution``),
    'infeasible', 'unbounded', 'iteration_limit' or 'error'; the solution ``x`` where there is one."""

    has_solution: bool = False
    x: np.ndarray | None = None
    objective: float = float("nan")
    mip_gap: float | None = None

    @property
    def solve_time(self) -> float:
        return self.wall_time

    def _extra_repr(self) -> str:
        return f"objective={self.objective:.6g}"


_banner_done = False


def _new_highs():
    """A HiGHS instance. HiGHS 1.16 writes its version banner to the C-level stdout when the first instance of a
    process is made, before any option can be set; with output_flag off for every solve here, that one write is
    sent to /dev/null too."""
    global _banner_done
    if _banner_done:
        return highspy.Highs()
    _banner_done = True
    with c_stdout_silenced():
        return highspy.Highs()


def _clip_inf(a):
    a = np.asarray(a, dtype=np.float64).copy()
    a[a == np.inf] = INF
    a[a == -np.inf] = -INF
    return a


class HighsSolver:
    """Solve :class:`Program` s with HiGHS. ``time_limit`` in seconds (None: none); ``primal_tol`` is HiGHS's
    primal feasibility tolerance, kept well below the models' feasibility tolerance (see
    :mod:`dcoc.mathprog.linear_model`); ``options`` more HiGHS options by name (e.g. ``{"presolve": "off"}``)."""

    def __init__(self, time_limit: float | None = None, mip_rel_gap: float = 1e-9, primal_tol: float = 1e-9,
                 threads: int | None = None, mip_abs_gap: float | None = None, options: dict | None = None):
        if time_limit is not None and not time_limit > 0:
            raise ValueError(f"time_limit must be > 0 seconds or None, got {time_limit}")
        self.time_limit, self.mip_rel_gap, self.primal_tol, self.threads = time_limit, mip_rel_gap, primal_tol, threads
        self.mip_abs_gap = mip_abs_gap
        self.options = dict(options or {})
        self.h = None
        self.prog = None

    def __getstate__(self) -> dict:
        """A copy (pickled to a Dask worker) carries the settings, not the loaded model: a HiGHS instance cannot be
        pickled, so the copy loads or solves a program before it resolves one."""
        state = dict(self.__dict__)
        state["h"], state["prog"] = None, None
        return state

    def _new(self):
        h = _new_highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("primal_feasibility_tolerance", self.primal_tol)
        h.setOptionValue("mip_feasibility_tolerance", self.primal_tol)
        h.setOptionValue("mip_rel_gap", self.mip_rel_gap)
        if self.mip_abs_gap is not None:
            h.setOptionValue("mip_abs_gap", float(self.mip_abs_gap))
        if self.time_limit is not None:
            h.setOptionValue("time_limit", float(self.time_limit))
        if self.threads is not None:
            h.setOptionValue("threads", int(self.threads))
        for name, value in self.options.items():
            if h.setOptionValue(name, value) != highspy.HighsStatus.kOk:
                raise ValueError(f"options: HiGHS refused {name} = {value!r}")
        return h

    def load(self, prog: Program) -> None:
        """Pass ``prog`` to a new HiGHS model (kept for :meth:`resolve`)."""
        h = self._new()
        A = prog.A.tocsc()
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = prog.n_vars, A.shape[0]
        lp.col_cost_ = np.asarray(prog.c, dtype=np.float64)
        lp.col_lower_, lp.col_upper_ = _clip_inf(prog.col_lower), _clip_inf(prog.col_upper)
        lp.row_lower_, lp.row_upper_ = _clip_inf(prog.row_lower), _clip_inf(prog.row_upper)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = A.indptr.astype(np.int32)
        lp.a_matrix_.index_ = A.indices.astype(np.int32)
        lp.a_matrix_.value_ = A.data.astype(np.float64)
        lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = prog.n_vars, A.shape[0]
        if prog.integrality.any():
            lp.integrality_ = [highspy.HighsVarType.kInteger if b else highspy.HighsVarType.kContinuous
                               for b in prog.integrality]
        h.passModel(lp)
        self.h, self.prog = h, prog

    def solve(self, prog: Program, start=None) -> SolveOutcome:
        """Build a fresh model for ``prog`` and solve it (from the feasible point ``start``, a MIP start, if given).
        A MILP whose objective takes integer values only (integer costs on integer variables, none on continuous
        ones) stops once the incumbent is within 1 of the bound, which proves it optimal (unless ``mip_abs_gap`` was
        given)."""
        t0 = time.perf_counter()
        self.load(prog)
        if start is not None:
            sol = highspy.HighsSolution()
            sol.col_value = np.asarray(start, dtype=np.float64).tolist()
            self.h.setSolution(sol)
        if self.mip_abs_gap is None and prog.integrality.any():
            c = prog.c
            integral = np.all(c[~prog.integrality] == 0) and np.all(c == np.round(c))
            self.h.setOptionValue("mip_abs_gap", 1.0 - 1e-6 if integral else 1e-6)
        return self._run(t0)

    def resolve(self) -> SolveOutcome:
        """Solve the loaded model again after bound/cost changes (HiGHS warm-starts from its last basis)."""
        return self._run(time.perf_counter())

    def _run(self, t0) -> SolveOutcome:
        h = self.h
        if self.time_limit is not None:  # HiGHS (< 2.0) holds its time limit against the run time of all the runs of
            # one model, so a model solved again and again would hit it at once: the limit is made this run's
            h.setOptionValue("time_limit", h.getRunTime() + float(self.time_limit))
        h.run()
        ms = h.getModelStatus()
        status = _STATUS.get(ms, "error")
        info = h.getInfo()
        has = (status == "optimal" or info.primal_solution_status == highspy.SolutionStatus.kSolutionStatusFeasible)
        x = np.array(h.getSolution().col_value) if has else None
        gap = float(info.mip_gap) if self.prog is not None and self.prog.integrality.any() and has else None
        obj = float(info.objective_function_value) if has else float("nan")
        msg = h.modelStatusToString(ms)
        if status == "time_limit":
            msg += " (incumbent kept)" if has else " (no feasible point found)"
        return SolveOutcome(status=Status(status), has_solution=bool(has), x=x, objective=obj,
                            wall_time=time.perf_counter() - t0, message=msg, mip_gap=gap)

    # -- changes to the loaded model (HiGHS warm-starts the next resolve from its last basis) -------------------
    def change_row_bounds(self, rows, lower, upper) -> None:
        """Set the bounds lower <= a_r x <= upper of the rows ``rows`` of the loaded model (inf for none)."""
        rows = np.asarray(rows, dtype=np.int32)
        self._loaded().changeRowsBounds(rows.size, rows, _clip_inf(np.broadcast_to(lower, rows.shape)),
                                        _clip_inf(np.broadcast_to(upper, rows.shape)))

    def change_col_bounds(self, cols, lower, upper) -> None:
        """Set the bounds of the variables ``cols`` of the loaded model."""
        cols = np.asarray(cols, dtype=np.int32)
        self._loaded().changeColsBounds(cols.size, cols, _clip_inf(np.broadcast_to(lower, cols.shape)),
                                        _clip_inf(np.broadcast_to(upper, cols.shape)))

    def change_col_costs(self, cols, costs) -> None:
        """Set the objective coefficients of the variables ``cols`` of the loaded model."""
        cols = np.asarray(cols, dtype=np.int32)
        self._loaded().changeColsCost(cols.size, cols, np.ascontiguousarray(np.broadcast_to(costs, cols.shape),
                                                                            dtype=np.float64))

    def _loaded(self):
        if self.h is None:
            raise RuntimeError("no model is loaded: call load(program) or solve(program) first")
        return self.h
