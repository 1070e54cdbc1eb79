"""LP-based MPC, Algorithm 3.3: LP (3.19) on the tightened set G~ (3.18) inside the iterative horizon procedure of
Algorithm 3.1 with the bound N_ub and the warm start tau_lb,0 (Step 18), the recovery LP (3.20) over N_recover
steps where x is outside G~ (Step 6), and the feasibility recovery of Steps 10-12. Reading of Step 11: where
tau_lb = min{tau~(x0, {0}), N_ub} is not below the tau_lb just found infeasible, the printed algorithm would pose
the same LP again without end (it happens where x lies on the boundary of G~, inside only within the membership
tolerance, e.g. with all fuel spent); that step then takes the recovery LP (3.20) of Step 6. So does a step whose
LP (3.19) HiGHS cannot solve (status unknown), also on a fresh model; such steps are listed in
``MPCResult.lp_failures``. The first control is applied to
the plant (the model itself by default, or any ``plant(x, u, t)``) until the plant's state leaves G.

Model reuse (``reuse=True``): one HiGHS model of LP (3.19) with a horizon cap is kept between steps and
between the LPs of a step; only bounds and costs change (x0 and d_t in the dynamics rows, tau_lb and N through
the bounds and costs of e_t and the rows of G), and HiGHS warm-starts from its last basis. The cap doubles
when N outgrows it. It needs A_t, B_t, G and U constant in t (d_t may vary); otherwise every LP is rebuilt.
A kept solve that fails (not optimal, or past ``reuse_time_limit``) is solved again on a fresh model, and the next
steps build their LPs afresh before the kept model is tried again: 1 step after one failure, then 2, 4, ... up to
:data:`MAX_FRESH_STEPS` while its tries keep failing (until one of its warm-started solves succeeds; a rebuilt
kept model's first, cold solve does not count). HiGHS can stall on the kept model for a whole regime of a
run (the GEO year with all fuel spent, where LP (3.19) is degenerate: a stall at every step, measured), and the
fresh model solves the same LPs in seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..closed_loop import FunctionPlant, StatefulController, Trajectory, run_closed_loop
from ..mathprog.linear_model import LinearDCOC
from ..mathprog.open_loop import E_ZERO, step4_tau, zero_control_exit_time
from ..mathprog.programs import build_program
from ..mathprog.solver import INF, HighsSolver
from ..result import Status
from ..validation import check_int

__all__ = ["lp_mpc", "LPMPCController", "MPCResult", "MAX_FRESH_STEPS"]

MAX_FRESH_STEPS = 256  # the longest run of steps solved on fresh models after the kept model failed


@dataclass(kw_only=True, repr=False)
class MPCResult(Trajectory):
    """A closed-loop run of the LP-based MPC (a :class:`dcoc.Trajectory` with the time of each step's Steps 3-19
    in ``step_times``) and what the controller counted: LPs per step, recovery steps, infeasible LPs,
    reused models that HiGHS could not solve and that were solved again from a fresh model, and the steps
    ``lp_failures`` [(t, HiGHS's message)] where LP (3.19) failed numerically on a fresh model too and the
    recovery LP (3.20) gave the control."""

    lps_per_step: np.ndarray
    recovery_steps: int = 0
    infeasible_recoveries: int = 0
    reuse: bool = True
    reuse_fallbacks: int = 0
    lp_failures: list = field(default_factory=list)

    def _extra_repr(self) -> str:
        return (f"exit_time={self.exit_time}, mean step {1e3 * self.mean_step_time:.2f} ms, worst "
                f"{1e3 * self.max_step_time:.2f} ms, reuse={self.reuse}")


class _ReusedLP:
    """LP (3.19) for horizons up to a cap, kept in one HiGHS model; only bounds and costs change."""

    def __init__(self, model: LinearDCOC, x0, t0: int, cap: int, weight: float, cold_limit, warm_limit):
        self.model, self.weight, self.cap = model, weight, cap
        self.prog = build_program(model, x0, cap, 1, "lp", t0=t0, weight=weight)
        self.limits = (cold_limit, warm_limit)  # the first solve is cold (a fresh LP's limit), the later ones warm
        self.solver = HighsSolver(time_limit=cold_limit)
        self.solver.load(self.prog)
        self.solves = 0  # the first is a cold solve; the later ones warm-start from the last basis
        p = self.prog
        self.e0 = p.e_slice().start
        s = model.step_data(0)
        self.bs = s.bs
        self.m = s.Cs.shape[0]

    def solve(self, x0, t0: int, N: int, tau_lb: int):
        p, sol, model = self.prog, self.solver, self.model
        xh = model.normalize(x0)
        rhs = np.stack([model.step_data(t0 + t).d for t in range(self.cap)])
        rhs[0] += model.step_data(t0).A @ xh
        sol.change_row_bounds(p.dyn_rows.reshape(-1), rhs.reshape(-1), rhs.reshape(-1))
        t = np.arange(1, self.cap + 1)
        cols = self.e0 + np.arange(self.cap)
        sol.change_col_bounds(cols, 0.0, np.where(t < tau_lb, 0.0, INF))
        sol.change_col_costs(cols, np.where((t >= tau_lb) & (t <= N), 1.0, 0.0))
        srows = (p.state_rows[:-1, None] + np.arange(self.m)[None, :]).reshape(-1)
        sol.change_row_bounds(srows, -INF, np.where(np.repeat(t <= N, self.m), np.tile(self.bs, self.cap), INF))
        if p.mono_start >= 0:
            sol.change_row_bounds(p.mono_start + np.arange(self.cap - 1), -INF, np.where(t[1:] <= N, 0.0, INF))
        sol.time_limit = self.limits[self.solves > 0]
        out = sol.resolve()
        self.solves += 1
        if not out.has_solution or out.status != Status.OPTIMAL:  # a time limit's feasible point included: solve
            return out, None, None                                  # afresh (the caller's fallback)
        e = out.x[self.e0:self.e0 + self.cap][:N]
        return out, p.controls(out.x)[:N], (step4_tau(e, tau_lb), e[N - 1])


def _rebuilt_lp(model, x0, t0, N, tau_lb, weight, solver):
    prog = build_program(model, x0, N, tau_lb, "lp", t0=t0, weight=weight)
    out = solver.solve(prog)
    if not out.has_solution:
        return out, None, None
    e = prog.exit_indicator(out.x)
    return out, prog.controls(out.x), (step4_tau(e, tau_lb), e[N - 1])


class LPMPCController(StatefulController):
    """Algorithm 3.3 as a controller of :mod:`dcoc.closed_loop`: ``u = controller(x, t)`` solves Steps 3-19 for the
    state x at step t and returns the first control. It keeps the warm start tau_lb,0 (Step 18) and, with
    ``reuse``, one HiGHS model between steps, so it sees one run at a time (``vectorized = False``).

    model : the linear model of the controller, (3.7).
    G_tight : the tightened set G~ of (3.18) (Box, Polytope or (C, b)); default G (no tightening).
    weight : w of (3.35a)/(3.50) (auxiliary variables zeta >= |u|); the recovery LP uses it as in (3.35b).
    reuse : keep one HiGHS model between steps (see the module docstring).
    time_limit : HiGHS's limit in seconds on each LP built afresh (None: none); past it the step takes the recovery
        LP (3.20), counted in ``failures``.
    reuse_time_limit : the limit on each warm-started solve of the kept model (default ``time_limit``; its first,
        cold solve has ``time_limit``): a warm-started solve takes a fraction of a fresh one, so a kept model that
        runs past a short limit has stalled and is replaced by a fresh one (counted in ``fallbacks``).
    """


    def __init__(self, model: LinearDCOC, alpha_lp: int, *, G_tight=None, N_recover: int = 10,
                 N_ub: float = np.inf, tau_lb0: int | None = None, weight: float = 0.0, reuse: bool = True,
                 time_limit: float | None = None, reuse_time_limit: float | None = None):
        alpha_lp = check_int(alpha_lp, "alpha_lp", 1)
        N_recover = check_int(N_recover, "N_recover", 1)
        self.model, self.alpha, self.N_recover, self.N_ub = model, int(alpha_lp), int(N_recover), N_ub
        self.ctrl = model if G_tight is None else model.with_G(G_tight)
        self.weight, self.time_limit, self.first_tau_lb0 = weight, time_limit, tau_lb0
        self.reuse_time_limit = time_limit if reuse_time_limit is None else reuse_time_limit
        self.reuse = bool(reuse) and self.ctrl.constant_structure
        self.solver = HighsSolver(time_limit=time_limit)
        self.reset()

    def reset(self, x0=None, w0=None, t0: int = 0) -> None:
        """Start a run from x0 (the first tau_lb,0 is tau(x0, {0}) unless given)."""
        self.reused = None
        self.fresh_until, self.fresh_steps = 0, 0  # steps before t = fresh_until build their LPs afresh
        self.lps, self.recoveries, self.infeasible, self.fallbacks = [], 0, 0, 0
        self.failures: list[tuple[int, str]] = []
        self.tau_lb0 = None
        if x0 is not None:
            x = self.model.check_x0(np.asarray(x0, dtype=float).reshape(-1)[:self.model.n])
            tau = self.first_tau_lb0
            if tau is None:
                tau = zero_control_exit_time(self.ctrl, x) if self.ctrl.in_G(x) else 1
            self.tau_lb0 = int(min(max(tau, 1), self.N_ub))

    def checkpoint_state(self) -> dict:
        """The run's state for a closed-loop checkpoint (:mod:`dcoc.closed_loop_checkpoint`): the warm start
        tau_lb,0 and the counters. The kept HiGHS model is not in it: a resumed run builds it afresh."""
        return {"tau_lb0": self.tau_lb0, "lps": [int(c) for c in self.lps], "recoveries": self.recoveries,
                "infeasible": self.infeasible, "fallbacks": self.fallbacks, "fresh_until": self.fresh_until,
                "fresh_steps": self.fresh_steps, "failures": [[int(t), str(m)] for t, m in self.failures]}

    def restore_state(self, state: dict) -> None:
        """Continue from :meth:`checkpoint_state`'s data (with a fresh kept model)."""
        self.reused = None
        self.tau_lb0 = None if state["tau_lb0"] is None else int(state["tau_lb0"])
        self.lps = [int(c) for c in state["lps"]]
        self.recoveries, self.infeasible = int(state["recoveries"]), int(state["infeasible"])
        self.fallbacks = int(state["fallbacks"])
        self.fresh_until, self.fresh_steps = int(state.get("fresh_until", 0)), int(state.get("fresh_steps", 0))
        self.failures = [(int(t), str(m)) for t, m in state["failures"]]


    def control(self, x, t: int) -> np.ndarray:
        """Steps 3-19 of Algorithm 3.3 at state x and step t."""
        if self.tau_lb0 is None:
            self.reset(x)
        ctrl = self.ctrl
        count = 0
        if not ctrl.in_G(x, t):  # Step 6: recovery LP (3.20)
            return self._recover(x, t, 0)
        tau_lb = self.tau_lb0
        while True:  # Steps 9-17
            N = int(tau_lb + self.alpha)
            out, U, info = self._solve(x, t, N, tau_lb)
            count += 1
            if U is None:  # Steps 10-12
                if out.status != Status.INFEASIBLE:  # a numerical failure, also on a fresh model: recover
                    self.failures.append((t, out.message))  # as in Step 6 and count it
                    return self._recover(x, t, count)
                self.infeasible += 1
                new = int(min(zero_control_exit_time(ctrl, x, t, max_steps=int(min(self.N_ub, 10**6))),
                              self.N_ub))
                if new >= tau_lb:  # Step 11 would pose the same infeasible LP again: x is in G~ only within the
                    return self._recover(x, t, count)  # membership tolerance, so recover as in Step 6
                tau_lb = max(1, new)
                continue
            tau, eN = info
            if eN <= E_ZERO and N < self.N_ub:  # Steps 15-16
                tau_lb = tau
                continue
            self.tau_lb0 = int(max(1, min(tau - 1, self.N_ub)))  # Step 18
            self.lps.append(count)
            return U[0]

    def _recover(self, x, t: int, count: int) -> np.ndarray:
        """The first control of the recovery LP (3.20) (Step 6)."""
        prog = build_program(self.ctrl, x, self.N_recover, 1, "recovery", t0=t, weight=self.weight)
        out = self.solver.solve(prog)
        self.recoveries += 1
        self.lps.append(count + 1)
        if not out.has_solution:
            raise RuntimeError(f"recovery LP (3.20) failed at t = {t}: {out.message}")
        return prog.controls(out.x)[0]

    def _solve(self, x, t, N, tau_lb):
        if not self.reuse or t < self.fresh_until:
            return _rebuilt_lp(self.ctrl, x, t, N, tau_lb, self.weight, self.solver)
        if self.reused is None or N > self.reused.cap:
            self.reused = _ReusedLP(self.ctrl, x, t, N + 2 * self.alpha, self.weight, self.time_limit,
                                    self.reuse_time_limit)
        out, U, info = self.reused.solve(x, t, N, tau_lb)
        if U is None and out.status != Status.INFEASIBLE:  # numerical trouble or a stall: solve afresh, and the
            self.fallbacks += 1                            # next steps too (module docstring)
            self.reused = None
            self.fresh_steps = min(2 * self.fresh_steps, MAX_FRESH_STEPS) if self.fresh_steps else 1
            self.fresh_until = t + 1 + self.fresh_steps
            return _rebuilt_lp(self.ctrl, x, t, N, tau_lb, self.weight, self.solver)
        if self.reused.solves > 1:  # a warm-started solve went through (the stalls come there, not in the first)
            self.fresh_steps = 0
        return out, U, info


def lp_mpc(model: LinearDCOC, x0, alpha_lp: int, *, G_tight=None, N_recover: int = 10, N_ub: float = np.inf,
           tau_lb0: int | None = None, weight: float = 0.0, plant=None, plant_in_G=None, max_steps: int = 100_000,
           reuse: bool = True, time_limit: float | None = None, reuse_time_limit: float | None = None,
           progress: bool = False, checkpoint=None, checkpoint_every: float = 60.0,
           resume: bool = False) -> MPCResult:
    """Run Algorithm 3.3 (:class:`LPMPCController`) from x0 in the closed-loop engine until the plant leaves G (or
    ``max_steps``). plant, plant_in_G : the simulated system x_{t+1} = plant(x, u, t) and its G test; default: the
    model. checkpoint, checkpoint_every, resume : the run's checkpoint, as in :func:`dcoc.run_closed_loop`. The
    other arguments are the controller's."""
    x = model.check_x0(x0)
    # a horizon beyond the steps left cannot change the run; with N_ub = inf and a state that can be held in G for
    # ever, Steps 15-16 would lengthen N without end
    ctl = LPMPCController(model, alpha_lp, G_tight=G_tight, N_recover=N_recover, N_ub=min(N_ub, max_steps),
                          tau_lb0=tau_lb0, weight=weight, reuse=reuse, time_limit=time_limit,
                          reuse_time_limit=reuse_time_limit)
    fp = FunctionPlant(plant or (lambda x, u, t: model.step(x, u, t)),
                       plant_in_G or (lambda x, t: model.in_G(x, t)), model.n, model.p)
    *_, trajs, wall = run_closed_loop(fp, ctl, x[None], max_steps=int(max_steps), progress=progress,
                                      desc="LP-MPC", time_steps=True, initial_check=False, checkpoint=checkpoint,
                                      checkpoint_every=checkpoint_every, resume=resume)
    tr = trajs[0]
    return MPCResult(t=tr.t, states=tr.states, controls=tr.controls, exit_time=tr.exit_time, status=tr.status,
                     total_yield=tr.total_yield, step_times=tr.step_times, wall_time=wall, nit=tr.exit_time,
                     lps_per_step=np.array(ctl.lps), recovery_steps=ctl.recoveries,
                     infeasible_recoveries=ctl.infeasible, reuse=ctl.reuse, reuse_fallbacks=ctl.fallbacks,
                     lp_failures=list(ctl.failures),
                     message=f"{'censored at' if tr.censored else 'left G after'} {tr.exit_time} steps")
