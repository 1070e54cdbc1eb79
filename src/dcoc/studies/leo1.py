"""Study ``leo1``: LEO satellite station keeping 1, Section 2.6.1: proportional feedback VI against k
(Figure 2.2), adaptive VI over (k0, delta) (Figure 2.3), closed-loop lifetimes from 300 km and 275 km with cubic
interpolation (Figures 2.4-2.5) beside the uncontrolled ones."""

from __future__ import annotations

import numpy as np

from ..dp import jacobi_gain_limit, value_iteration
from ..interpolation import ValueFunction
from ..models.leo import (ALT_MAX, ALT_MIN, DT, R_E, circular_orbit, drag_compensation_days, leo_grid,
                          leo_problem)
from ..operator import build_operator
from ..policy import GreedyPolicy
from ..problem import Problem
from ..sets import FiniteControls
from ..simulation import delta_v_dis, simulate
from ._base import Study, StudyRun, register

REFERENCE = {
    "iterations_k1": 20524,
    "iterations_k2.75": 8830,
    "iterations_adaptive_k0_2_delta_0.013": 2882,
    "lifetime_300km_days": 339,
    "lifetime_275km_days": 268,
    "uncontrolled_300km_days": 5.5,
    "uncontrolled_275km_minutes": 14,
}
DAY = 86400.0
# The velocities are not bounded by G (2.66), only by the grid. Reading chosen here: the interpolant lives on the
# grid only and is 0 beyond it (MATLAB interpn's extrapolation). Clamping onto the grid instead lets the values grow
# to about 27,700 and conventional VI needs more than 60,000 sweeps; with 'zero' it takes about 19,900, in line with
# the dissertation's 20,524 and an independent implementation's 19,916.
BEYOND_GRID = "zero"


def _key_k(k: float) -> str:
    return f"{k:g}"

MODES = {
    "full": {"grid": [90, 30, 20, 10], "gains": np.arange(0.5, 3.01, 0.25).tolist(),
             "adaptive_k0": [0.5, 1.0, 1.5, 2.0],
             "adaptive_deltas": np.round(np.arange(0.001, 0.0151, 0.001), 3).tolist(), "max_days": 400.0,
             "fuel_per_week": True},
    "quick": {"grid": [16, 8, 6, 5], "gains": [1.0, 2.75, 3.0], "adaptive_k0": [2.0], "adaptive_deltas": [0.013],
              "max_days": 2.0, "fuel_per_week": False},
}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    problem = leo_problem()
    grid = leo_grid(tuple(cfg["grid"]))
    gains = tuple(cfg["gains"])
    k0s = tuple(cfg["adaptive_k0"])
    deltas = tuple(cfg["adaptive_deltas"])
    max_iter = 60_000
    max_days = cfg["max_days"]
    op, op_msg = build_operator(problem, grid, beyond_grid=BEYOND_GRID)
    ctx.settings.update(grid=list(grid.shape), eps=1e-3, initial="exit-sets (V0 = 2 on H, V = 1 held on K0)",
                        sweep="jacobi", gains=[float(k) for k in gains], adaptive_k0=list(k0s),
                        adaptive_delta=list(deltas), max_iter=max_iter, simulation_interpolation="cubic",
                        simulation_cap_days=max_days, operator=op_msg, beyond_grid=BEYOND_GRID)

    def solve(k, delta=0.0, sweep="jacobi"):
        return _solve(k, operator=op, max_iter=max_iter, delta=delta, sweep=sweep, progress=ctx.progress)

    # the gains are independent solves: on the workers of a Dask cluster under `dcoc run --scheduler`
    solved = ctx.map(_solve, [float(k) for k in gains], operator=op, max_iter=max_iter)
    results = {}
    for k, res in zip(gains, solved):
        results[float(k)] = res
        ctx.metric(f"iterations_k{_key_k(k)}", res.iterations if res.success else None)
        ctx.metric(f"status_k{_key_k(k)}", res.status)
        ctx.log(f"  k = {k:g}: {res.status} after {res.iterations} iterations ({res.wall_time:.0f} s)")
    for k in (1.0, 2.75):
        res = solve(k, sweep="inplace")
        ctx.metric(f"iterations_k{_key_k(k)}_inplace", res.iterations if res.success else None)
        ctx.metric(f"status_k{_key_k(k)}_inplace", res.status)
        ctx.log(f"  k = {k:g} in place: {res.status} after {res.iterations} iterations")
    adaptive = {}
    for k0 in k0s:
        for d in deltas:
            res = solve(k0, float(d))
            adaptive[(k0, float(d))] = res
            ctx.metric(f"iterations_adaptive_k0_{_key_k(k0)}_delta_{d:g}", res.iterations if res.success else None)
            ctx.log(f"  adaptive k0 = {k0:g}, delta = {d:g}: {res.status} after {res.iterations} iterations")
    best = results[1.0]
    ctx.metric("sweep_seconds_k1", round(best.wall_time / max(best.iterations, 1), 5))
    best.save(ctx.out / "value_k1.npz")
    k_lim, lam = jacobi_gain_limit(problem, grid, best.values, BEYOND_GRID)
    ctx.metric("jacobi_gain_limit_linearized", round(k_lim, 3))
    ctx.metric("greedy_operator_min_eigenvalue", [round(float(lam[0].real), 5), round(float(lam[0].imag), 5)])
    ctx.note(f"linearized Jacobi VI at the k = 1 solution converges only for k < {k_lim:.3f} (eigenvalue "
             f"{lam[0]:.4f} of the greedy interpolation operator)")

    # closed loop with cubic interpolation, Section 2.6.1.3
    policy = GreedyPolicy(problem, ValueFunction(grid, best.values, problem.G, "cubic", BEYOND_GRID))
    zero = Problem(problem.dynamics, problem.G, FiniteControls([[0.0]]), jit_dynamics=problem.jit_dynamics,
                   name="leo1-uncontrolled")
    zero_policy = GreedyPolicy(zero, ValueFunction(grid, np.zeros(grid.size), problem.G))
    cap = int(max_days * DAY / DT)
    two_weeks = int(14 * DAY / DT)
    runs = {}
    for alt in (300, 275):
        x0 = circular_orbit(alt * 1e3)
        unc = simulate(zero, zero_policy, x0, cap, record_every=60)
        life = simulate(problem, policy, x0, cap, record_every=3600, progress=ctx.progress)
        first = simulate(problem, policy, x0, min(two_weeks, cap), record_every=1)
        runs[alt] = first
        # Section 2.6.1.3 prints 4.4 % of the fuel in week 1 and 2.8 % in week 2
        if alt == 300 and cfg["fuel_per_week"]:
            fuel = x0[3] - 4.0
            week = int(7 * DAY / DT)
            m = first.states[:, 3]
            m1 = m[min(week, len(m) - 1)]
            m2 = m[min(2 * week, len(m) - 1)]
            ctx.metric("fuel_week1_percent", round(100 * (x0[3] - m1) / fuel, 2))
            ctx.metric("fuel_week2_percent", round(100 * (m1 - m2) / fuel, 2))
        ctx.metric(f"lifetime_{alt}km_days", round(life.exit_time * DT / DAY, 2))
        ctx.metric(f"lifetime_{alt}km_censored", life.censored)
        ctx.metric(f"fuel_used_{alt}km_kg", round(float(x0[3] - life.states[-1, 3]), 4))
        ctx.metric(f"drag_compensation_bound_{alt}km_days", round(drag_compensation_days(alt * 1e3), 1))
        ctx.metric(f"delta_v_dis_{alt}km", delta_v_dis(float(policy.value_function(x0)), life.exit_time))
        if alt == 300:
            ctx.metric("uncontrolled_300km_days", round(unc.exit_time * DT / DAY, 2))
        else:
            ctx.metric("uncontrolled_275km_minutes", round(unc.exit_time * DT / 60, 1))
        ctx.log(f"  {alt} km: lifetime {life.exit_time * DT / DAY:.1f} days "
                f"({'censored' if life.censored else 'exited'}), uncontrolled {unc.exit_time * DT / DAY:.3f} days")
    if ctx.quick:
        ctx.note(f"quick mode: coarse grid {grid.shape} and lifetimes capped at {max_days:g} days "
                 "(censored values are lower bounds)")
    _figures(ctx, gains, results, k0s, deltas, adaptive, runs)


def _solve(k, *, operator, max_iter, delta=0.0, sweep="jacobi", progress=False):
    """Proportional-feedback VI with gain k (adaptive with learning rate delta) on the prebuilt operator (Section
    2.6.1's settings)."""
    return value_iteration(operator.problem, operator.grid, gain=k, learning_rate=delta, initial="exit-sets",
                           eps=1e-3, max_iter=max_iter, sweep=sweep, operator=operator, progress=progress)


def _figures(ctx, gains, results, k0s, deltas, adaptive, runs):
    def its(r):
        return r.iterations if r.success else None

    ctx.figure("figure_2_2", draw_figure_2_2, gains=gains, iterations=[its(results[float(k)]) for k in gains],
               delta_v={f"{k:g}": results[k].delta_v[:400] for k in (0.5, 1.0, 2.75) if k in results})
    ctx.figure("figure_2_3", draw_figure_2_3, deltas=deltas,
               iterations={f"{k0:g}": [its(adaptive[(k0, float(d))]) for d in deltas] for k0 in k0s},
               delta_v={f"k0 = {k[0]:g}, delta = {k[1]:g}": adaptive[k].delta_v for k in ((2.0, 0.013), (1.5, 0.005))
                        if k in adaptive} | {"conventional VI": results[1.0].delta_v[:5000]})
    for alt, name in ((300, "figure_2_4"), (275, "figure_2_5")):
        tr = runs[alt]
        step = max(1, tr.t.size // 20000)
        u = np.nan_to_num(tr.controls[:-1, 0])
        ctx.figure(name, draw_lifetime, alt_km=alt, days=tr.t[::step] * DT / DAY,
                   altitude_km=(tr.states[::step, 0] - R_E) / 1e3, day_per_record=(tr.t[1] - tr.t[0]) * DT / DAY,
                   thrust_on=np.nonzero(u)[0], steps=u.size)


def draw_figure_2_2(d):
    from ._plot import plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6))
    a1.plot(d["gains"], np.asarray(d["iterations"], dtype=float), "o-")
    a1.set_xlabel("k")
    a1.set_ylabel("iterations")
    a1.set_title("Figure 2.2: proportional feedback VI")
    for k, dv in d["delta_v"].items():
        a2.plot(np.arange(1, len(dv) + 1), dv, label=f"k = {k}")
    a2.set_xlabel("n")
    a2.set_ylabel("Delta V_n (2.68)")
    a2.legend()
    return fig


def draw_figure_2_3(d):
    from ._plot import plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6))
    for k0, it in d["iterations"].items():
        a1.plot(d["deltas"], np.asarray(it, dtype=float), "o-", label=f"k0 = {k0}")
    a1.set_xlabel("delta")
    a1.set_ylabel("iterations")
    a1.legend()
    a1.set_title("Figure 2.3: adaptive proportional feedback VI")
    for label, dv in d["delta_v"].items():
        a2.plot(np.arange(1, len(dv) + 1), dv, label=label)
    a2.set_xlabel("n")
    a2.set_ylabel("Delta V_n")
    a2.legend(fontsize=8)
    return fig


def draw_lifetime(d):
    """Figures 2.4-2.5: altitude and thrust of a closed-loop run (the thrust is bang-bang: 0 or F_t, stored as the
    recorded steps where it is on)."""
    from ._plot import mark_bounds, plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    a1.plot(d["days"], d["altitude_km"], lw=0.6, label="closed loop")
    mark_bounds(a1, (ALT_MIN / 1e3, ALT_MAX / 1e3), label="bounds of G", color="b", ls="-")
    a1.set_ylabel("altitude (km)")
    a1.legend(fontsize=8, loc="lower left")
    a1.set_title(f"initial circular orbit at {d['alt_km']} km")
    u = np.zeros(d["steps"])
    u[np.asarray(d["thrust_on"], dtype=np.int64)] = 1.0
    a2.plot(np.arange(d["steps"]) * d["day_per_record"], u, lw=0.6)
    a2.set_ylabel("u / F_t")
    a2.set_xlabel("time (days)")
    return fig


register(Study("leo1", "2.6.1", "LEO satellite station keeping 1", REFERENCE, run, MODES))
