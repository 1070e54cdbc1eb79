"""Study ``glider``: glider flight management, Section 4.6.2, (4.68), with state-dependent transition matrices:
conventional VI in both sweep orders, Figure 4.8 (iterations against delta for zeta = 0.95 and 0.93 with
k0 = 1.9, Jacobi sweeps; sample trajectories), and the printed reading of (4.68) shown to violate Assumption 4.1
(see :mod:`dcoc.models.glider`)."""

from __future__ import annotations

import numpy as np

from ..dp.stochastic import stochastic_value_iteration
from ..models.glider import glider_grid, glider_problem
from ..montecarlo import monte_carlo
from ..stochastic_operator import StochasticOperator
from ._base import Study, StudyRun, register
from ._stochastic import best, delta_curve, first_failure, mc_metrics, plot_curves

REFERENCE = {"iterations_vi": 205, "iterations_best_zeta_0.95": 53, "iterations_best_zeta_0.93": 53,
             "iterations_vi_inplace": None}
X0 = np.array([2000.0, 2.5, 1.0])
W0 = 2  # w_th = 0, w_d = 0
# quick: no state-order and printed-reading runs (each a few hundred sweeps; the printed reading is unit-tested)
MODES = {"full": {"delta_step": 0.0005, "printed_max_iter": 2000, "mc_runs": 1000, "max_iter": 100_000,
                  "curve_max_iter": 5000, "mc_max_steps": 100_000, "readings": True},
         "quick": {"delta_step": 0.015, "printed_max_iter": 200, "mc_runs": 20, "max_iter": 300,
                   "curve_max_iter": 60, "mc_max_steps": 300, "readings": False}}
K0 = 1.9


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    problem, grid = glider_problem(), glider_grid()
    op = StochasticOperator(problem, grid)
    deltas = np.round(np.arange(0.0, 0.0301, cfg["delta_step"]), 6)
    ctx.settings.update(grid=list(grid.shape), controls=len(problem.U), n_disturbances=len(problem.disturbance),
                        eps=0.01, initial=1.0, k0=K0, deltas=deltas.tolist(), sweep_named="jacobi",
                        reading="tau = 1 acts as tau = 0 when w_th = 0")
    for sweep, sfx in (("jacobi", ""), ("inplace", "_inplace")):
        conv = stochastic_value_iteration(problem, grid, sweep=sweep, operator=op, max_iter=cfg["max_iter"])
        ctx.metric(f"iterations_vi{sfx}", conv.iterations if conv.success else None)
        und = stochastic_value_iteration(problem, grid, sweep=sweep, gain=K0, max_iter=cfg["curve_max_iter"],
                                         operator=op)
        ctx.metric(f"status_undamped_k0_1.9{sfx}", und.status)
        curves = {}
        for zeta in (0.95, 0.93):
            it, _ = delta_curve(problem, grid, op, deltas, zeta, gain=K0, sweep=sweep, max_iter=cfg["curve_max_iter"],
                                progress=ctx.progress)
            curves[f"zeta = {zeta:g}"] = it
            n, d = best(deltas, it)
            ctx.metric(f"iterations_best_zeta_{zeta:g}{sfx}", n)
            ctx.metric(f"best_delta_zeta_{zeta:g}{sfx}", d)
            ctx.metric(f"fails_from_delta_zeta_{zeta:g}{sfx}", first_failure(deltas, it))
            ctx.metric(f"iterations_vs_delta_zeta_{zeta:g}{sfx}", it)
        plot_curves(ctx, deltas, curves, f"Figure 4.8 top (glider, k0 = 1.9, {sweep} sweeps)",
                    f"figure_4_8_iterations{sfx}")
        if sweep == "jacobi":
            solution = conv
    if cfg["readings"]:
        _readings(ctx, cfg, grid)
    runs = cfg["mc_runs"]
    mc = monte_carlo(problem, solution.policy(), X0, W0, runs=runs, seed=3, max_steps=cfg["mc_max_steps"], record=3,
                     progress=ctx.progress)
    mc_metrics(ctx, mc, "mc_mean_exit_time", dt=problem.dt / 60.0, unit="_min")
    ctx.metric("dp_value_at_x0_min", round(float(solution.policy().value(X0[None])[0, W0]) * problem.dt / 60, 2))
    ctx.settings.update(mc_runs=runs, mc_seed=3, x0=X0.tolist(), w0=problem.disturbance.values[W0].tolist())
    _figure_4_8(ctx, mc.trajectories, problem.dt)


def _readings(ctx, cfg, grid):
    """In-place sweeps in another state order, and VI on the printed (4.68)."""
    dhs = stochastic_value_iteration(glider_problem(d_first=True), glider_grid(d_first=True), sweep="inplace",
                                     max_iter=cfg["max_iter"])
    ctx.metric("iterations_vi_inplace_order_d_h_s", dhs.iterations if dhs.success else None)
    ctx.note("in-place sweeps depend on the state order: (h, s, d, w) takes "
             f"{ctx.metrics['iterations_vi_inplace']}, (d, h, s, w) {dhs.iterations} sweeps")
    printed = stochastic_value_iteration(glider_problem(printed=True), grid, sweep="jacobi",
                                         max_iter=cfg["printed_max_iter"])
    ctx.metric("printed_reading_status", printed.status)
    ctx.metric("printed_reading_max_value", round(float(printed.values.max()), 1))
    ctx.note(f"printed (4.68) (climbing a zero thermal holds h): VI {printed.status} after {printed.iterations} "
             f"sweeps, values grow by 1 per sweep (max {printed.values.max():.0f}); the reading tau = 0 when "
             "w_th = 0 is used")


def _figure_4_8(ctx, trajs, dt):
    ctx.figure("figure_4_8_trajectories", draw_figure_4_8, runs=[tr.states[:, :2] for tr in trajs], dt=dt)


def draw_figure_4_8(d):
    from ._plot import mark_bounds, plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for k, states in enumerate(d["runs"]):
        states = np.asarray(states, dtype=float)
        t = np.arange(states.shape[0]) * d["dt"] / 60.0
        a1.plot(t, states[:, 0], lw=0.8, label=f"run {k + 1}")
        a2.plot(t, states[:, 1], lw=0.8)
    for a, lo, hi, name in ((a1, 1000, 3000, "h [ft]"), (a2, 0, 5, "s [miles]")):
        mark_bounds(a, (lo, hi), label="bounds of G")
        a.set_ylabel(name)
    a1.legend(fontsize=7, loc="best")
    a2.set_xlabel("t [min]")
    a1.set_title("Figure 4.8 middle and bottom (glider sample trajectories)")
    return fig


register(Study("glider", "4.6.2", "glider flight management, state-dependent chain", REFERENCE, run, MODES))
