"""Open-loop nonlinear DCOC, Section 3.2.2: MINLP (3.16) (Bonmin) and its relaxation NLP (3.17) (IPOPT), built
with CasADi from the model code of a :class:`NonlinearDCOC`, and the horizon procedure of the end of Section
3.2.2 (:func:`nlp_iter`).

Both programs are posed in normalized states x_hat = O x + o (multiple shooting: x_hat_1..x_hat_N are variables,
x_hat_{t+1} = O f((x_hat_t - o) / O, u_t, theta_t) + o equality constraints), the rows of G_t normalized as for
the linear programs, and

- ``"nlp"`` (3.17): min sum_{t >= tau_lb} eps_t, 0 <= eps_{t-1} <= eps_t, C x_t <= b (t < tau_lb),
  C x_t <= b + 1 eps_t (t >= tau_lb), u_t in U_t;
- ``"minlp"`` (3.16): the same with binary delta_t and C x_t <= b + 1 M delta_t. M (``big_m``, in normalized units)
  must exceed C x_t - b on every admissible trajectory (Assumption 3.2); it is checked on the solution returned.

The exit time reported is always simulated from the controls on the model (u = 0 after them) with the model's
membership test, beside the program's own max{t : e_t = 0} + 1 (``tau_program``), as for the linear programs.
A solver that stops without a solution (infeasible, failure, time limit without a point) gives a result with
that status and no controls, never a silent answer.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from ..result import Status
from ..symbolic import _casadi
from ..validation import check_choice, check_int, check_number
from .nonlinear_model import NonlinearDCOC
from .open_loop import E_ZERO, OpenLoopResult, lp_iter, step4_tau
from .programs import _bound_rows
from .quiet import c_stdout_silenced

__all__ = ["solve_nonlinear", "nlp_iter", "NONLINEAR_KINDS"]

NONLINEAR_KINDS = ("nlp", "minlp")

# IPOPT's and Bonmin's return statuses that carry a usable point, by our status
_IPOPT_OK = {"Solve_Succeeded": Status.OPTIMAL, "Solved_To_Acceptable_Level": Status.OPTIMAL,
             "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT, "Maximum_WallTime_Exceeded": Status.TIME_LIMIT,
             "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT}
_IPOPT_INFEASIBLE = ("Infeasible_Problem_Detected", "Local_Infeasibility")
_BONMIN_OK = {"SUCCESS": Status.OPTIMAL, "LIMIT_EXCEEDED": Status.TIME_LIMIT, "MINLP_LIMIT_EXCEEDED": Status.TIME_LIMIT}


class NonlinearProgram:
    """NLP (3.17) or MINLP (3.16) for horizon N and tau_lb from x0 at t0, ready for CasADi's nlpsol."""

    def __init__(self, model: NonlinearDCOC, x0, N: int, tau_lb: int, kind: str, t0: int, big_m: float):
        ca = _casadi()
        self.model, self.kind, self.N, self.tau_lb, self.t0, self.big_m = model, kind, N, tau_lb, t0, big_m
        n, p = model.n, model.p
        K = N - tau_lb + 1
        self.K = K
        O, o = model.O, model.o
        F = model.casadi_function()
        Xh = ca.MX.sym("x_hat", n, N)
        U = ca.MX.sym("u", p, N)
        E = ca.MX.sym("e", K)
        theta = np.stack([model.parameters(t0 + t) for t in range(N)], axis=1) if model.n_theta else \
            np.zeros((0, N))
        x0h = model.normalize(x0)
        prev = ca.horzcat(ca.DM(x0h), Xh[:, :N - 1])
        X_prev = (prev - ca.repmat(ca.DM(o), 1, N)) / ca.repmat(ca.DM(O), 1, N)
        nxt = F.map(N)(X_prev, U, ca.DM(theta))
        self.has_zeta = model.B_abs is not None
        Z = ca.MX.sym("zeta", p, N) if self.has_zeta else None
        if self.has_zeta:  # x_{t+1} = f + B_abs zeta_t, zeta_t >= |u_t| (3.32)-(3.34)
            nxt = nxt + ca.mtimes(ca.DM(model.B_abs), Z)
        dyn = Xh - (nxt * ca.repmat(ca.DM(O), 1, N) + ca.repmat(ca.DM(o), 1, N))
        g, lbg, ubg = [ca.vec(dyn)], [np.zeros(n * N)], [np.zeros(n * N)]
        for t in range(1, N + 1):  # the rows of G_t
            Cs, bs = model.normalized_G(t0 + t)
            row = ca.mtimes(ca.DM(Cs), Xh[:, t - 1]) - ca.DM(bs)
            if t >= tau_lb:
                k = t - tau_lb
                row = row - (big_m * E[k] if kind == "minlp" else E[k])
            g.append(row)
            lbg.append(np.full(len(bs), -np.inf))
            ubg.append(np.zeros(len(bs)))
        if K > 1:  # e_{t-1} <= e_t
            g.append(E[:-1] - E[1:])
            lbg.append(np.full(K - 1, -np.inf))
            ubg.append(np.zeros(K - 1))
        ulo, uhi = np.full((p, N), -np.inf), np.full((p, N), np.inf)
        for t in range(N):  # U_t: single-variable rows as bounds, the others as constraints
            Cc, bc = model._U(t0 + t)
            Cc, bc = np.asarray(Cc, float), np.asarray(bc, float)
            lo, hi, rest = _bound_rows(Cc, bc)
            ulo[:, t], uhi[:, t] = lo, hi
            if rest.size:
                g.append(ca.mtimes(ca.DM(Cc[rest]), U[:, t]))
                lbg.append(np.full(rest.size, -np.inf))
                ubg.append(bc[rest])
        if self.has_zeta:
            for sign in (1.0, -1.0):
                g.append(ca.vec(sign * U - Z))
                lbg.append(np.full(p * N, -np.inf))
                ubg.append(np.zeros(p * N))
        self.z = ca.vertcat(ca.vec(Xh), ca.vec(U), E, *([ca.vec(Z)] if self.has_zeta else []))
        self.g = ca.vertcat(*g)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        # z = [vec(x_hat) (x_1, .., x_N), vec(u) (u_0, .., u_{N-1}), e, vec(zeta)]: CasADi's vec is column-major
        nz = p * N if self.has_zeta else 0
        self.lbx = np.concatenate([np.full(n * N, -np.inf), ulo.reshape(-1, order="F"), np.zeros(K), np.zeros(nz)])
        self.ubx = np.concatenate([np.full(n * N, np.inf), uhi.reshape(-1, order="F"),
                                   np.ones(K) if kind == "minlp" else np.full(K, np.inf), np.full(nz, np.inf)])
        self.f = ca.sum1(E)
        self.discrete = [False] * (n * N) + np.tile(model.integer_mask, N).tolist() + [kind == "minlp"] * K + \
            [False] * nz
        self.u_lo, self.u_hi = ulo, uhi

    def pack(self, controls, states_hat, e) -> np.ndarray:
        U = np.asarray(controls, float)
        zeta = [np.abs(U).reshape(-1)] if self.has_zeta else []
        return np.concatenate([np.asarray(states_hat, float).reshape(-1), U.reshape(-1),
                               np.asarray(e, float).reshape(-1), *zeta])

    def unpack(self, z):
        n, p, N = self.model.n, self.model.p, self.N
        z = np.asarray(z, dtype=float).reshape(-1)
        Xh = z[:n * N].reshape(N, n)
        U = z[n * N:n * N + p * N].reshape(N, p)
        return Xh, U, z[n * N + p * N:n * N + p * N + self.K]

    def exit_indicator(self, e) -> np.ndarray:
        out = np.zeros(self.N)
        out[self.tau_lb - 1:] = e
        return out

    def clip_controls(self, U) -> np.ndarray:
        """U (N, p) clipped to the bounds of U_t (IPOPT's iterates may sit a hair outside)."""
        return np.clip(U, np.nan_to_num(self.u_lo.T, neginf=-1e300), np.nan_to_num(self.u_hi.T, posinf=1e300))

    def guess(self, x0, controls) -> np.ndarray:
        """A starting point from a control sequence: its states on the model and the smallest e it needs."""
        model, N = self.model, self.N
        U = np.zeros((N, model.p))
        controls = np.asarray(controls, dtype=float).reshape(-1, model.p)[:N]
        U[:len(controls)] = controls
        U = self.clip_controls(U)
        X = model.trajectory(x0, U, self.t0)[1:]
        Xh = model.normalize(X)
        excess = _row_excess(model, Xh, self.t0)
        e = np.maximum.accumulate(np.maximum(excess[self.tau_lb - 1:], 0.0))
        if self.kind == "minlp":
            e = (e > 0).astype(float)
        else:
            e = e + 1e-6
        return self.pack(U, Xh, e)


def _row_excess(model, Xh, t0) -> np.ndarray:
    """max over the rows of C_hat x_hat_t - b_hat of G_t, t = 1..N, for the normalized states Xh (N, n)."""
    out = np.empty(len(Xh))
    for t in range(1, len(Xh) + 1):
        Cs, bs = model.normalized_G(t0 + t)
        out[t - 1] = np.max(Cs @ Xh[t - 1] - bs)
    return out


def _solver(prog: NonlinearProgram, time_limit, options):
    ca = _casadi()
    nlp = {"x": prog.z, "f": prog.f, "g": prog.g}
    if prog.kind == "nlp":
        opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-9,
                "ipopt.constr_viol_tol": 1e-9, "ipopt.max_iter": 3000}
        if time_limit is not None:
            opts["ipopt.max_wall_time"] = float(time_limit)
        name = "ipopt"
    else:
        opts = {"print_time": False, "discrete": prog.discrete, "bonmin.print_level": 0, "bonmin.bb_log_level": 0,
                "bonmin.nlp_log_level": 0, "bonmin.algorithm": "B-BB", "bonmin.integer_tolerance": 1e-6}
        if time_limit is not None:
            opts["bonmin.time_limit"] = float(time_limit)
        name = "bonmin"
    opts.update(options or {})
    return ca.nlpsol(f"dcoc_{prog.kind}", name, nlp, opts)


def _status(kind, stats) -> tuple[str, bool, str]:
    rs = str(stats.get("return_status", "unknown"))
    table = _IPOPT_OK if kind == "nlp" else _BONMIN_OK
    if rs in table:
        return table[rs], True, rs
    if rs in _IPOPT_INFEASIBLE or "INFEASIBLE" in rs.upper():
        return Status.INFEASIBLE, False, rs
    return Status.ERROR, False, rs


def solve_nonlinear(model: NonlinearDCOC, x0, N: int, tau_lb: int = 1, kind: str = "nlp", *, t0: int = 0,
                    guess=None, big_m: float = 100.0, time_limit: float | None = None,
                    solver_options: dict | None = None) -> OpenLoopResult:
    """NLP (3.17) (``kind="nlp"``, IPOPT) or MINLP (3.16) (``kind="minlp"``, Bonmin) with horizon N and tau_lb.
    guess : a control sequence (N, p) (or shorter; zeros after it) to start from (default u = 0)."""
    t_start = time.perf_counter()
    if not isinstance(model, NonlinearDCOC):
        raise TypeError(f"model must be a NonlinearDCOC, got {type(model).__name__}")
    check_choice(kind, "kind", NONLINEAR_KINDS)
    N = check_int(N, "N (the horizon)", 1)
    tau_lb = check_int(tau_lb, f"tau_lb (with N = {N})", 1, N)
    check_number(big_m, "big_m", low=0.0, low_inclusive=False)
    if time_limit is not None:
        check_number(time_limit, "time_limit", low=0.0, low_inclusive=False)
    x0 = model.check_x0(x0, t0)
    prog = NonlinearProgram(model, x0, N, tau_lb, kind, t0, big_m)
    z0 = prog.guess(x0, np.zeros((0, model.p)) if guess is None else guess)
    solver = _solver(prog, time_limit, solver_options)
    t_solve = time.perf_counter()
    with c_stdout_silenced() if kind == "minlp" else contextlib.nullcontext():  # Bonmin's node log
        sol = solver(x0=z0, lbx=prog.lbx, ubx=prog.ubx, lbg=prog.lbg, ubg=prog.ubg)
    solve_time = time.perf_counter() - t_solve
    status, usable, raw = _status(kind, solver.stats())
    history = [{"N": N, "tau_lb": tau_lb, "status": status, "solver_status": raw, "solve_time": solve_time}]
    common = dict(method=kind, N=N, tau_lb=tau_lb, nit=1, solve_time=solve_time, history=history)
    if not usable:
        return OpenLoopResult(controls=np.zeros((0, model.p)), exit_time=0, tau_program=0, status=status,
                              message=f"{kind.upper()} solver: {raw}", wall_time=time.perf_counter() - t_start,
                              **common)
    Xh, U, e = prog.unpack(sol["x"])
    U = prog.clip_controls(U)
    if model.integer_controls:
        U = np.where(model.integer_mask, np.round(U), U)
    ind = prog.exit_indicator(e)
    tau_prog = step4_tau(ind, tau_lb, 0.5 if kind == "minlp" else E_ZERO)
    message = f"{kind.upper()} solver: {raw}"
    if kind == "minlp":
        excess = float(np.max(_row_excess(model, Xh, t0)))
        if excess >= big_m:
            status = Status.ERROR
            message += f"; big_m = {big_m} is below the largest row excess {excess:.3g} (Assumption 3.2 fails)"
    res = OpenLoopResult(controls=U, exit_time=model.exit_time(x0, U, t0), tau_program=tau_prog, status=status,
                         message=message, wall_time=time.perf_counter() - t_start, **common)
    res.e = ind
    return res


def nlp_iter(model: NonlinearDCOC, x0, linear, alpha: int, *, kind: str = "nlp", t0: int = 0,
             big_m: float = 100.0, time_limit: float | None = None, max_programs: int = 20,
             solver_options: dict | None = None, lp_weight: float = 0.0) -> OpenLoopResult:
    """The procedure at the end of Section 3.2.2. Algorithm 3.1 (LP-iter with ``alpha``) on the linear model
    ``linear`` gives a control sequence, its exit time tau_LP on the linear model, and the initial guess; the first
    program has tau_lb = tau_LP and N = tau_lb + alpha. A program that is infeasible (tau_lb above what the
    nonlinear model allows) is solved again with tau_lb halfway down to a bound known to be feasible (the exit
    time of the LP sequence on the nonlinear model); while the solution does not leave G within N (e_N = 0),
    tau_lb = its exit time, N = tau_lb + alpha, and the program is solved again from the last solution.

    Returns the program solution with the longest simulated exit time; ``history`` has one record per program, the
    LP-iter ones first; ``solve_time`` sums the nonlinear solves; ``lp`` is the LP-iter result."""
    t_start = time.perf_counter()
    alpha = check_int(alpha, "alpha", 1)
    max_programs = check_int(max_programs, "max_programs", 1)
    check_choice(kind, "kind", NONLINEAR_KINDS)
    x0 = model.check_x0(x0, t0)
    lp = lp_iter(linear, x0, alpha, t0=t0, weight=lp_weight)
    if lp.controls.size == 0:
        raise RuntimeError(f"Algorithm 3.1 on the linear model found no control sequence: {lp.message}")
    guess = lp.controls
    feasible = max(1, model.exit_time(x0, guess, t0))  # tau_lb for which the LP sequence is admissible
    tau_lb = max(feasible, lp.exit_time)
    zero_e = 0.5 if kind == "minlp" else E_ZERO
    history, total, best, last = [], 0.0, None, None
    for _ in range(max_programs):
        N = tau_lb + alpha
        res = solve_nonlinear(model, x0, N, tau_lb, kind, t0=t0, guess=guess, big_m=big_m, time_limit=time_limit,
                              solver_options=solver_options)
        total += res.solve_time
        history += res.history
        last = res
        if res.controls.size == 0:
            if res.status == Status.INFEASIBLE and tau_lb > feasible:
                tau_lb = feasible + (tau_lb - feasible) // 2
                continue
            break
        if best is None or res.exit_time > best.exit_time:
            best = res
        feasible = max(feasible, min(res.tau_program, res.exit_time))
        if res.e[-1] > zero_e:
            break
        guess, tau_lb = res.controls, feasible
    else:
        if last.controls.size and last.e[-1] <= zero_e:
            last.status, last.message = Status.MAX_ITER, f"still inside G after {max_programs} programs (N = {N})"
    res = best if best is not None else last
    if best is not None and last is not best and last.controls.size == 0:
        res.message += f" (the last program: {last.message})"
    res.method = f"{kind}-iter"
    res.history = [dict(h, program="lp") for h in lp.history] + [dict(h, program=kind) for h in history]
    res.solve_time, res.nit = total, len(history)
    res.lp = lp
    res.wall_time = time.perf_counter() - t_start
    return res
