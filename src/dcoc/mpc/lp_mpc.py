"""LP-based MPC, Algorithm 3.3: LP (3.19) on the tightened set G~ (3.18) inside the iterative horizon procedure of
Algorithm 3.1 with the bound N_ub and the warm start tau_lb,0 (Step 18), the recovery LP (3.20) over N_recover
steps where x is outside G~ (Step 6), and the feasibility recovery of Steps 10-12. The first control is applied to
the plant (the model itself by default, or any ``plant(x, u, t)``) until the plant's state leaves G.

Model reuse (``reuse=True``): one HiGHS model of LP (3.19) with a horizon cap is kept between steps and
between the LPs of a step; only bounds and costs change (x0 and d_t in the dynamics rows, tau_lb and N through
the bounds and costs of e_t and the rows of G), and HiGHS warm-starts from its last basis. The cap doubles
when N outgrows it. It needs A_t, B_t, G and U constant in t (d_t may vary); otherwise every LP is rebuilt.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..mathprog.linear_model import LinearDCOC
from ..mathprog.open_loop import E_ZERO, step4_tau, zero_control_exit_time
from ..mathprog.programs import build_program
from ..mathprog.solver import INF, HighsSolver

__all__ = ["lp_mpc", "MPCResult"]


@dataclass
class MPCResult:
    exit_time: int
    censored: bool
    states: np.ndarray
    controls: np.ndarray
    step_times: np.ndarray  # wall time of Steps 3-19 per step
    lps_per_step: np.ndarray
    recovery_steps: int
    infeasible_recoveries: int
    reuse: bool
    reuse_fallbacks: int = 0  # reused models that HiGHS could not solve, solved again from a fresh model

    @property
    def mean_step_time(self) -> float:
        return float(self.step_times.mean()) if self.step_times.size else float("nan")

    @property
    def max_step_time(self) -> float:
        return float(self.step_times.max()) if self.step_times.size else float("nan")

    def __repr__(self) -> str:
        return (f"MPCResult(exit_time={self.exit_time}{' (censored)' if self.censored else ''}, mean step "
                f"{1e3 * self.mean_step_time:.2f} ms, worst {1e3 * self.max_step_time:.2f} ms, reuse={self.reuse})")


class _ReusedLP:
    """LP (3.19) for horizons up to a cap, kept in one HiGHS model."""

    def __init__(self, model: LinearDCOC, x0, t0: int, cap: int, weight: float, time_limit):
        self.model, self.weight, self.cap = model, weight, cap
        self.prog = build_program(model, x0, cap, 1, "lp", t0=t0, weight=weight)
        self.solver = HighsSolver(time_limit=time_limit)
        self.solver.load(self.prog)
        p = self.prog
        self.e0 = p.e_slice().start
        s = model.step_data(0)
        self.bs = s.bs
        self.m = s.Cs.shape[0]

    def solve(self, x0, t0: int, N: int, tau_lb: int):
        p, h, model = self.prog, self.solver.h, self.model
        xh = model.normalize(x0)
        rhs = np.stack([model.step_data(t0 + t).d for t in range(self.cap)])
        rhs[0] += model.step_data(t0).A @ xh
        idx = p.dyn_rows.reshape(-1).astype(np.int32)
        h.changeRowsBounds(idx.size, idx, rhs.reshape(-1), rhs.reshape(-1))
        t = np.arange(1, self.cap + 1)
        lo = np.zeros(self.cap)
        hi = np.where(t < tau_lb, 0.0, INF)
        cost = np.where((t >= tau_lb) & (t <= N), 1.0, 0.0)
        cols = (self.e0 + np.arange(self.cap)).astype(np.int32)
        h.changeColsBounds(self.cap, cols, lo, hi)
        h.changeColsCost(self.cap, cols, cost)
        inside = t <= N
        srows = (p.state_rows[:-1, None] + np.arange(self.m)[None, :]).reshape(-1).astype(np.int32)
        up = np.where(np.repeat(inside, self.m), np.tile(self.bs, self.cap), INF)
        h.changeRowsBounds(srows.size, srows, np.full(srows.size, -INF), up)
        if p.mono_start >= 0:
            mrows = (p.mono_start + np.arange(self.cap - 1)).astype(np.int32)
            mup = np.where(t[1:] <= N, 0.0, INF)
            h.changeRowsBounds(mrows.size, mrows, np.full(mrows.size, -INF), mup)
        out = self.solver.resolve()
        if not out.has_solution:
            return out, None, None
        e = out.x[self.e0:self.e0 + self.cap][:N]
        return out, p.controls(out.x)[:N], (step4_tau(e, tau_lb), e[N - 1])


def _rebuilt_lp(model, x0, t0, N, tau_lb, weight, solver):
    prog = build_program(model, x0, N, tau_lb, "lp", t0=t0, weight=weight)
    out = solver.solve(prog)
    if not out.has_solution:
        return out, None, None
    e = prog.exit_indicator(out.x)
    return out, prog.controls(out.x), (step4_tau(e, tau_lb), e[N - 1])


def lp_mpc(model: LinearDCOC, x0, alpha_lp: int, *, G_tight=None, N_recover: int = 10, N_ub: float = np.inf,
           tau_lb0: int | None = None, weight: float = 0.0, plant=None, plant_in_G=None, max_steps: int = 100_000,
           reuse: bool = True, time_limit: float | None = None, progress: bool = False) -> MPCResult:
    """Run Algorithm 3.3 from x0 until the plant leaves G (or ``max_steps``).

    model : the linear model of the controller, (3.7).
    G_tight : the tightened set G~ of (3.18) (Box, Polytope or (C, b)); default G (no tightening).
    plant, plant_in_G : the simulated system x_{t+1} = plant(x, u, t) and its G test; default: the model.
    weight : w of (3.35a)/(3.50) (auxiliary variables zeta >= |u|); the recovery LP uses it as in (3.35b).
    reuse : keep one HiGHS model between steps (see the module docstring).
    """
    if int(alpha_lp) != alpha_lp or alpha_lp < 1:
        raise ValueError(f"alpha_lp must be a positive integer, got {alpha_lp}")
    if int(N_recover) != N_recover or N_recover < 1:
        raise ValueError(f"N_recover must be a positive integer, got {N_recover}")
    x = model.check_x0(x0)
    ctrl = model if G_tight is None else model.with_G(G_tight)
    plant = plant or (lambda x, u, t: model.step(x, u, t))
    plant_in_G = plant_in_G or (lambda x, t: model.in_G(x, t))
    reuse = bool(reuse) and ctrl.constant_structure
    solver = HighsSolver(time_limit=time_limit)
    if tau_lb0 is None:
        tau_lb0 = zero_control_exit_time(ctrl, x) if ctrl.in_G(x) else 1
    tau_lb0 = int(min(max(tau_lb0, 1), N_ub))
    reused = None
    states, controls, times, nlps = [x.copy()], [], [], []
    recoveries = infeasible = fallbacks = 0
    bar = None
    if progress:
        from ..progress import iteration_bar

        bar = iteration_bar(max_steps, desc="LP-MPC steps")
    t_sys = 0
    censored = True
    try:
        while t_sys < max_steps:
            t_step = time.perf_counter()
            count = 0
            if not ctrl.in_G(x, t_sys):  # Step 6: recovery LP (3.20)
                prog = build_program(ctrl, x, int(N_recover), 1, "recovery", t0=t_sys, weight=weight)
                out = solver.solve(prog)
                count += 1
                recoveries += 1
                if not out.has_solution:
                    raise RuntimeError(f"recovery LP (3.20) failed at t = {t_sys}: {out.message}")
                u0 = prog.controls(out.x)[0]
            else:
                tau_lb = tau_lb0
                while True:  # Steps 9-17
                    N = int(tau_lb + alpha_lp)
                    if reuse:
                        if reused is None or N > reused.cap:
                            reused = _ReusedLP(ctrl, x, t_sys, N + 2 * int(alpha_lp), weight, time_limit)
                        out, U, info = reused.solve(x, t_sys, N, tau_lb)
                        if U is None and out.status != "infeasible":  # numerical trouble: solve afresh
                            fallbacks += 1
                            reused = None
                            out, U, info = _rebuilt_lp(ctrl, x, t_sys, N, tau_lb, weight, solver)
                    else:
                        out, U, info = _rebuilt_lp(ctrl, x, t_sys, N, tau_lb, weight, solver)
                    count += 1
                    if U is None:  # Steps 10-12
                        if out.status != "infeasible":
                            raise RuntimeError(f"LP (3.19) failed at t = {t_sys}: {out.message}")
                        infeasible += 1
                        new = int(min(zero_control_exit_time(ctrl, x, t_sys), N_ub))
                        if new >= tau_lb:
                            new = max(1, tau_lb - 1)
                        tau_lb = max(1, new)
                        continue
                    tau, eN = info
                    if eN <= E_ZERO and N < N_ub:  # Steps 15-16
                        tau_lb = tau
                        continue
                    tau_lb0 = int(max(1, min(tau - 1, N_ub)))  # Step 18
                    break
                u0 = U[0]
            times.append(time.perf_counter() - t_step)
            nlps.append(count)
            controls.append(u0)
            x = plant(x, u0, t_sys)
            states.append(np.asarray(x, dtype=float).copy())
            t_sys += 1
            if bar is not None:
                bar.update(1)
            if not plant_in_G(x, t_sys):
                censored = False
                break
    finally:
        if bar is not None:
            bar.close()
    return MPCResult(t_sys, censored, np.array(states), np.array(controls).reshape(-1, model.p), np.array(times),
                     np.array(nlps), recoveries, infeasible, reuse, fallbacks)
