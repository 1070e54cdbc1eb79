"""Open-loop DCOC for linear systems, Section 3.2.1: the direct programs (MILP (3.14), LP (3.15)) with a fixed N
and the iterative horizon procedures Algorithm 3.1 (LP-iter) and Algorithm 3.2 (MILP-iter).

The exit time reported for a control sequence is always simulated from it on the model (with u = 0 after the
sequence ends) and tested with the model's feasibility tolerance; the program's own estimate
max{t <= N : e_t = 0} + 1 (Step 4 of the algorithms) is kept beside it as ``tau_program``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..result import SolveResult, Status
from ..validation import check_int
from .linear_model import LinearDCOC
from .programs import build_program
from .solver import HighsSolver

__all__ = ["OpenLoopResult", "solve_direct", "lp_iter", "milp_iter", "zero_control_exit_time"]

E_ZERO = 1e-7  # e_t below this counts as 0 in Step 4 (normalized units)


@dataclass(kw_only=True, repr=False)
class OpenLoopResult(SolveResult):
    """An open-loop control sequence of a direct program or of Algorithms 3.1-3.2: the controls, the exit time
    simulated from them, the program's own estimate ``tau_program``, the last horizon N and tau_lb; ``nit`` is the
    number of programs solved (``history`` one record each), ``solve_time`` the time spent in the solver."""

    method: str
    controls: np.ndarray
    exit_time: int
    tau_program: int
    N: int
    tau_lb: int
    solve_time: float
    history: list = field(default_factory=list)

    @property
    def programs_solved(self) -> int:
        return self.nit

    def _extra_repr(self) -> str:
        return f"{self.method}: exit_time={self.exit_time}, N={self.N}, tau_lb={self.tau_lb}"


def zero_control_exit_time(model: LinearDCOC, x0, t0: int = 0, max_steps: int = 1_000_000) -> int:
    """tau(x0, {0}), Step 1 of Algorithm 3.1 (needs 0 in U)."""
    if not model.zero_control_admissible:
        raise ValueError("u = 0 is not in U: give tau_lb explicitly (the exit time of an admissible sequence)")
    return model.exit_time(x0, np.zeros((0, model.p)), t0, max_steps=max_steps)


def step4_tau(e, tau_lb: int, zero_tol: float = E_ZERO) -> int:
    """Step 4 of Algorithms 3.1-3.3: max{t <= N : e_t = 0} + 1 for e = (e_1, .., e_N), e_t = 0 for t < tau_lb."""
    t = np.arange(1, len(e) + 1)
    zero = t[(np.asarray(e) <= zero_tol) | (t < tau_lb)]
    return int(zero.max()) + 1 if zero.size else 1


def _tau(prog, sol) -> int:
    return step4_tau(prog.exit_indicator(sol), prog.tau_lb, 0.5 if prog.kind == "milp" else E_ZERO)


def _solve_once(model, x0, N, tau_lb, kind, solver, t0, big_m, q, weight):
    prog = build_program(model, x0, N, tau_lb, kind, t0=t0, big_m=big_m, q=q, weight=weight)
    out = solver.solve(prog)
    return prog, out


def solve_direct(model: LinearDCOC, x0, N: int, kind: str = "milp", *, tau_lb: int | None = None, t0: int = 0,
                 big_m: float = 100.0, q=None, weight: float = 0.0, time_limit: float | None = None) -> OpenLoopResult:
    """MILP-direct / LP-direct: one program with horizon N and tau_lb (default tau(x0, {0}), capped at N)."""
    t_start = time.perf_counter()
    x0 = model.check_x0(x0, t0)
    if kind not in ("milp", "lp"):
        raise ValueError(f"kind must be 'milp' or 'lp', got {kind!r}")
    if tau_lb is None:
        tau_lb = min(zero_control_exit_time(model, x0, t0), N)
    solver = HighsSolver(time_limit=time_limit)
    prog, out = _solve_once(model, x0, N, tau_lb, kind, solver, t0, big_m, q, weight)
    return _result(f"{kind}-direct", model, x0, t0, prog, out, 1, out.solve_time, t_start,
                   [{"N": N, "tau_lb": tau_lb, "status": out.status, "solve_time": out.solve_time}])


def _result(method, model, x0, t0, prog, out, count, solve_time, t_start, history):
    common = dict(method=method, status=out.status, message=out.message, N=prog.N, tau_lb=prog.tau_lb, nit=count,
                  solve_time=solve_time, history=history)
    if not out.has_solution:
        return OpenLoopResult(controls=np.zeros((0, model.p)), exit_time=0, tau_program=0,
                              wall_time=time.perf_counter() - t_start, **common)
    U = prog.controls(out.x)
    return OpenLoopResult(controls=U, exit_time=model.exit_time(x0, U, t0), tau_program=_tau(prog, out.x),
                          wall_time=time.perf_counter() - t_start, **common)


def _iterate(kind, model, x0, alpha, tau_lb, t0, big_m, q, weight, time_limit, max_programs, method):
    """Steps 2-8 of Algorithms 3.1 / 3.2: N = tau_lb + alpha, solve, tau_lb = tau while e_N = 0."""
    alpha = check_int(alpha, "alpha", 1)
    max_programs = check_int(max_programs, "max_programs", 1)
    t_start = time.perf_counter()
    solver = HighsSolver(time_limit=time_limit)
    history, total = [], 0.0
    for count in range(1, max_programs + 1):
        N = tau_lb + alpha
        prog, out = _solve_once(model, x0, N, tau_lb, kind, solver, t0, big_m, q, weight)
        total += out.solve_time
        rec = {"N": N, "tau_lb": tau_lb, "status": out.status, "solve_time": out.solve_time}
        history.append(rec)
        if not out.has_solution:
            return _result(method, model, x0, t0, prog, out, count, total, t_start, history)
        tau = _tau(prog, out.x)
        rec["tau"] = tau
        if tau <= N:  # e_N > 0: the solution exits within the horizon (Step 5 fails)
            return _result(method, model, x0, t0, prog, out, count, total, t_start, history)
        tau_lb = tau
    res = _result(method, model, x0, t0, prog, out, max_programs, total, t_start, history)
    res.status, res.message = Status.MAX_ITER, f"still inside G after {max_programs} programs (N = {N})"
    return res


def lp_iter(model: LinearDCOC, x0, alpha_lp: int, *, tau_lb: int | None = None, t0: int = 0, q=None,
            weight: float = 0.0, time_limit: float | None = None, max_programs: int = 10_000) -> OpenLoopResult:
    """Algorithm 3.1: LP (3.15) over growing horizons N = tau_lb + alpha_LP."""
    x0 = model.check_x0(x0, t0)
    if tau_lb is None:
        tau_lb = zero_control_exit_time(model, x0, t0)
    return _iterate("lp", model, x0, alpha_lp, tau_lb, t0, 100.0, q, weight, time_limit, max_programs, "lp-iter")


def _admissible_lower_bound(model: LinearDCOC, x0, t0: int, lp: OpenLoopResult) -> int:
    """tau_lb for the MILP phase of Algorithm 3.2: the exit time of a sequence admissible for the MILP. With
    continuous controls the LP-iter sequence is admissible. With ``integer_controls`` it is not (a relaxed control
    such as u = 0.5 in U = {0, 1} can hold the state in G far longer than any integer one), so the bound is the best
    of the rounded LP sequence (where it lies in U) and u = 0 (where 0 is in U), and 1 without either."""
    if not model.integer_controls:
        if lp.exit_time < 1:
            raise RuntimeError(f"Algorithm 3.1 found no admissible sequence: {lp.message}")
        return lp.exit_time
    candidates = [1]
    if model.zero_control_admissible:
        candidates.append(zero_control_exit_time(model, x0, t0))
    U = np.where(model.integer_mask, np.round(lp.controls), lp.controls)
    if U.size and all(model.check_control(u, t0 + t) for t, u in enumerate(U)):
        tau = model.exit_time(x0, U, t0)  # u = 0 after the sequence: admissible only where 0 is in U
        if tau <= len(U) or model.zero_control_admissible:
            candidates.append(tau)
    return max(1, min(max(candidates), 10 ** 9))


def milp_iter(model: LinearDCOC, x0, alpha_milp: int, *, alpha_lp: int = 25, t0: int = 0, big_m: float = 100.0,
              weight: float = 0.0, time_limit: float | None = None, max_programs: int = 10_000) -> OpenLoopResult:
    """Algorithm 3.2: tau_lb from Algorithm 3.1 (LP-iter with alpha_LP), then MILP (3.14) over N = tau_lb +
    alpha_MILP. The exit time of the LP-iter solution is the lower bound where it is admissible (continuous
    controls); for integer controls see :func:`_admissible_lower_bound`."""
    t_start = time.perf_counter()
    x0 = model.check_x0(x0, t0)
    lp = lp_iter(model, x0, alpha_lp, t0=t0, weight=weight, time_limit=time_limit, max_programs=max_programs)
    tau_lb = _admissible_lower_bound(model, x0, t0, lp)
    res = _iterate("milp", model, x0, alpha_milp, tau_lb, t0, big_m, None, weight, time_limit, max_programs,
                   "milp-iter")
    res.history = [dict(h, program="lp") for h in lp.history] + [dict(h, program="milp") for h in res.history]
    res.solve_time += lp.solve_time
    res.nit += lp.nit
    res.wall_time = time.perf_counter() - t_start
    return res
