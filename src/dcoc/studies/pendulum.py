"""Study ``pendulum``: the stochastic pendulum of Section 4.6.1, (4.67), by adaptive proportional feedback VI with
damping (4.49): Figure 4.6 (iterations against delta for no damping, zeta = 0.95 and 0.75) in both sweep orders,
Figure 4.7 (a closed-loop sample under the DCOC policy)."""

from __future__ import annotations

import numpy as np

from ..dp.stochastic import stochastic_value_iteration
from ..models.pendulum import W, pendulum_grid, pendulum_problem
from ..montecarlo import monte_carlo
from ..stochastic_operator import StochasticOperator
from ._base import Study, StudyRun, register
from ._stochastic import best, delta_curve, first_failure, mc_metrics, plot_curves

REFERENCE = {"iterations_vi": 1690, "iterations_delta_0.00375_zeta_0.95": 488, "iterations_vi_jacobi": None,
             "iterations_delta_0.00375_zeta_0.95_jacobi": None}
X0, W0 = np.array([0.0, 0.0]), int(np.argmin(np.abs(W)))

MODES = {"full": {"delta_step": 0.00025, "mc_runs": 50, "mc_cap_steps": 30_000, "max_iter": 100_000,
                  "curve_max_iter": 20_000},
         "quick": {"delta_step": 0.0025, "mc_runs": 5, "mc_cap_steps": 500, "max_iter": 300, "curve_max_iter": 300}}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    problem, grid = pendulum_problem(), pendulum_grid()
    op = StochasticOperator(problem, grid)
    deltas = np.round(np.arange(0.0, 0.0051, cfg["delta_step"]), 6)
    ctx.settings.update(grid=list(grid.shape), controls=len(problem.U), eps=0.01, initial=1.0, gain=1.0,
                        deltas=deltas.tolist(), sweep_named="inplace (Gauss-Seidel, phi slowest, w fastest)")
    for sweep, sfx in (("inplace", ""), ("jacobi", "_jacobi")):
        conv = stochastic_value_iteration(problem, grid, sweep=sweep, operator=op, max_iter=cfg["max_iter"])
        damped = stochastic_value_iteration(problem, grid, sweep=sweep, learning_rate=0.00375, damping=0.95,
                                            operator=op, max_iter=cfg["max_iter"])
        ctx.metric(f"iterations_vi{sfx}", conv.iterations if conv.success else None)
        ctx.metric(f"iterations_delta_0.00375_zeta_0.95{sfx}", damped.iterations if damped.success else None)
        curves = {}
        for zeta, label in ((None, "no damping"), (0.95, "zeta = 0.95"), (0.75, "zeta = 0.75")):
            it, _ = delta_curve(problem, grid, op, deltas, zeta, sweep=sweep, max_iter=cfg["curve_max_iter"],
                                progress=ctx.progress)
            curves[label] = it
            z = "none" if zeta is None else f"{zeta:g}"
            ctx.metric(f"iterations_vs_delta_zeta_{z}{sfx}", it)
            ctx.metric(f"fails_from_delta_zeta_{z}{sfx}", first_failure(deltas, it))
            n, d = best(deltas, it)
            ctx.metric(f"best_iterations_zeta_{z}{sfx}", n)
            ctx.metric(f"best_delta_zeta_{z}{sfx}", d)
        plot_curves(ctx, deltas, curves, f"Figure 4.6 (pendulum, {sweep} sweeps)", f"figure_4_6{sfx}")
        if sweep == "inplace":
            solution = damped
    gap = np.max(np.abs(solution.values - conv.values)) / np.max(conv.values)
    ctx.metric("value_functions_agree_max_rel", round(float(gap), 6))
    runs, cap = cfg["mc_runs"], cfg["mc_cap_steps"]
    mc = monte_carlo(problem, solution.policy(), X0, W0, runs=runs, seed=2, max_steps=cap, record=1,
                     progress=ctx.progress)
    mc_metrics(ctx, mc, "mc_mean_exit_time", dt=problem.dt, unit="_s")
    ctx.settings.update(mc_runs=runs, mc_max_steps=cap, mc_seed=2, x0=X0.tolist(), w0=float(W[W0]))
    ctx.metric("sample_exit_time_s", round(mc.trajectories[0].exit_time * problem.dt, 1))
    _figure_4_7(ctx, mc.trajectories[0], problem.dt)


def _figure_4_7(ctx, tr, dt):
    shown = int(round(25 / dt))  # the figure shows the controls of the first 25 s
    ctx.figure("figure_4_7", draw_figure_4_7, states=tr.states, controls=tr.controls[:-1, 0][:shown], dt=dt,
               censored=tr.censored, exit_time=tr.exit_time)


def draw_figure_4_7(d):
    from ._plot import mark_bounds, plt

    dt = d["dt"]
    states, controls = np.asarray(d["states"], dtype=float), np.asarray(d["controls"], dtype=float)
    t = np.arange(states.shape[0]) * dt
    fig, ax = plt.subplots(3, 1, figsize=(6, 7.5))
    for a, i, name, lim in ((ax[0], 0, "phi [rad]", 0.4), (ax[1], 1, "omega [rad/s]", 1.2)):
        a.plot(t, states[:, i], lw=0.5, label="sample run")
        mark_bounds(a, (lim, -lim), label="bounds of G", ls="--")
        a.set_ylabel(name)
    k = min(len(controls), int(round(25 / dt)))
    ax[2].step(t[:k], controls[:k], where="post", lw=0.8, label="control (first 25 s)")
    mark_bounds(ax[2], (1, -1), label="bounds of U", ls="--")
    ax[2].set_ylabel("M_u [N m]")
    ax[0].legend(fontsize=8, loc="lower right")
    ax[2].set_ylim(-1.2, 1.7)  # room for the legend above the bounds
    ax[2].legend(fontsize=8, loc="upper right", ncol=2)
    for a in ax:
        a.set_xlabel("t [s]")
    fig.tight_layout()
    state = "censored" if d["censored"] else "exit"
    ax[0].set_title(f"Figure 4.7 (pendulum sample, {state} at {d['exit_time'] * dt:.1f} s)")
    return fig


register(Study("pendulum", "4.6.1", "stochastic pendulum, adaptive VI with damping", REFERENCE, run, MODES))
