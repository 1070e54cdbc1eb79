"""Study ``driving-dp``: driving policies by conventional DP (k = 1 in (4.35)) on the hybrid driving model of
Section 4.5, Table 4.3 (grids n_sc x n_so x n_L = n^3, n_vm = 4, n_vc = n_vo = 5) and Figure 4.4, with the model
calibrated in SUMO traffic (:mod:`dcoc.traffic`, shipped counts in dcoc/models/data/driving_calibration.json), and
the n = 8 policy also driven in SUMO itself (the model error, measured)."""

from __future__ import annotations

import time

from ..dp.stochastic import stochastic_value_iteration
from ..models import driving
from ..montecarlo import monte_carlo
from ..stochastic_operator import StochasticOperator
from ._base import Study, StudyRun, register
from ._driving import lane_change_period, sample_figure, sumo_metrics
from ._stochastic import mc_metrics

REFERENCE = {
    "mean_exit_s_n2": 472.9, "mean_exit_s_n3": 545.4, "mean_exit_s_n4": 709, "mean_exit_s_n5": 779.7,
    "mean_exit_s_n6": 825.2, "mean_exit_s_n7": 857.5, "mean_exit_s_n8": 879.4, "iterations_n8": 3126,
    "tcomp_s_n8": 988.1, "sumo_mean_exit_s_n8": None,
}
MODES = {
    "full": {"grids": [2, 3, 4, 5, 6, 7, 8], "max_iter": 200_000, "mc_runs": 10_000, "mc_max_steps": 200_000,
             "sumo_episodes": 100, "sumo_max_steps": 3000},
    "quick": {"grids": [2, 3, 4, 5, 6, 7, 8], "max_iter": 10, "mc_runs": 10, "mc_max_steps": 100,
              "sumo_episodes": 2, "sumo_max_steps": 60},
}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    cal = driving.load_calibration()
    problem = driving.driving_problem(cal)
    x0, w0 = driving.driving_x0(), driving.driving_w0()
    ctx.settings.update(calibration=cal.source, calibration_coverage=cal.coverage(), eps=0.01, gain=1.0,
                        initial=0.0, sweep="jacobi", x0=x0.tolist(), w0=problem.disturbance.values[w0].tolist(),
                        v_min=driving.V_MIN, v_max=driving.V_MAX, L_max=driving.L_MAX, mc_seed=1)
    ctx.note("the model is calibrated in SUMO traffic (Krauss car following, LC2013 lane changes, speeds observed "
             "and binned to V), not in the dissertation's simulator; exit times and iteration counts are this "
             "model's (see dcoc.models.driving for the empty-cell rules)")
    if ctx.quick:
        ctx.note(f"quick: VI stops after {cfg['max_iter']} sweeps (not converged); the exit times are those of "
                 "that policy")
    last = max(cfg["grids"]) if cfg["grids"] else None
    for n in cfg["grids"]:  # each grid kept by --checkpoint once done (its VI resumable within)
        ctx.part(f"grids:{n}", _grid, ctx, problem, x0, w0, n, n == last)


def _grid(ctx, problem, x0, w0, n: int, last: bool) -> None:
    """Table 4.3's row of grid n: conventional VI and the Monte Carlo of its policy; for the finest grid also
    Figure 4.4, the lane-change period and the policy in SUMO."""
    cfg = ctx.config
    grid = driving.driving_grid(n)
    t0 = time.perf_counter()
    op = StochasticOperator(problem, grid)
    sol = stochastic_value_iteration(problem, grid, operator=op, gain=1.0, eps=0.01, initial=0.0, sweep="jacobi",
                                     max_iter=cfg["max_iter"], **ctx.solve_options(f"values_n{n}"))
    tcomp = time.perf_counter() - t0
    ctx.metric(f"iterations_n{n}", sol.iterations if sol.success else None)
    ctx.metric(f"sweeps_n{n}", sol.nit)
    ctx.metric(f"status_n{n}", sol.status)
    ctx.metric(f"tcomp_s_n{n}", round(tcomp, 2))
    ctx.metric(f"max_value_s_n{n}", round(float(sol.values.max()) * problem.dt, 1))
    policy = sol.policy()
    mc = monte_carlo(problem, policy, x0, w0, runs=cfg["mc_runs"], seed=1, max_steps=cfg["mc_max_steps"],
                     record=min(100, cfg["mc_runs"]) if last else 1, progress=ctx.progress)
    mc_metrics(ctx, mc, "mean_exit", dt=problem.dt, unit=f"_s_n{n}", tag=f"_n{n}")
    if not last:
        return
    ctx.metric(f"lane_change_period_s_n{n}", lane_change_period(mc.trajectories, problem.dt))
    sample_figure(ctx, mc.trajectories[0], f"Figure 4.4 (conventional DP, n = {n}, sample run)", "figure_4_4")
    ep = sumo_metrics(ctx, problem, policy, episodes=cfg["sumo_episodes"], max_steps=cfg["sumo_max_steps"],
                      suffix=f"_n{n}", progress=ctx.progress)
    ctx.metric("sumo_step_mean_ms", round(1e3 * float(ep.step_times.mean()), 3) if ep.step_times.size else None)
    ctx.settings.update(sumo_episodes=cfg["sumo_episodes"], sumo_max_steps=cfg["sumo_max_steps"], sumo_L0="L_max")


register(Study("driving-dp", "4.5.4", "autonomous driving, stochastic hybrid DP on a SUMO-calibrated model",
               REFERENCE, run, MODES, parts=("grids",)))
