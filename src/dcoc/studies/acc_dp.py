"""Study ``acc-dp``: adaptive cruise control by stochastic DP, Section 4.6.3, (4.69), with the cut-in event as a
hybrid mode (Section 4.5.2): Figure 4.9 (iterations against delta with and without damping), the mean first exit
time over 1000 closed-loop runs and Figure 4.10. The lead-speed chain is reconstructed (not printed); see
:mod:`dcoc.models.acc`. Beside it, the DP and its Monte Carlo with the chain counted in SUMO traffic."""

from __future__ import annotations

import numpy as np

from ..dp.stochastic import stochastic_value_iteration
from ..models import acc
from ..montecarlo import monte_carlo
from ..stochastic_operator import StochasticOperator
from ._acc import acc_sample_figure
from ._base import Study, StudyRun, register
from ._stochastic import best, delta_curve, first_failure, mc_metrics, note_unconverged, plot_curves

REFERENCE = {"iterations_vi": 6442, "iterations_delta_0.019_zeta_0.95": 2521, "mean_exit_time_s": 2591,
             "iterations_vi_inplace": None}
W0 = int(np.argmin(np.abs(acc.LEAD_SPEEDS - acc.CUT_IN_SPEED)))
MODES = {
    "full": {"deltas": np.round(np.unique(np.concatenate([np.arange(0.0, 0.0301, 0.002), [0.001, 0.019]])),
                                6).tolist(), "mc_runs": 1000, "max_iter": 50_000, "curve_max_iter": 30_000,
             "mc_max_steps": 200_000, "sumo_max_iter": 200_000},
    "quick": {"deltas": [0.0, 0.019], "mc_runs": 20, "max_iter": 300, "curve_max_iter": 300, "mc_max_steps": 300,
              "sumo_max_iter": 300},
}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    problem, grid = acc.acc_problem(), acc.acc_grid()
    op = StochasticOperator(problem, grid)
    deltas = np.array(cfg["deltas"])
    ctx.settings.update(grid=list(grid.shape), controls=len(problem.U), eps=0.01, initial=1.0, gain=1.0,
                        deltas=deltas.tolist(), sweep_named="jacobi",
                        lead_speed_chain=f"dcoc/models/data/{acc.CHAIN_FILE}: discretized mean-reverting random "
                        f"walk, kappa = {acc.KAPPA}, sigma = {acc.SIGMA} m/s, mu = {acc.MU} m/s "
                        "(reconstructed; the dissertation does not print its chain)",
                        cut_in="p = 0.1 if T_g > 2.2 s at nn(x) on the grid; s' = s / 2; v_l' = 28.85 m/s")
    ctx.note("the lead-vehicle chain is this package's reconstruction (dcoc/models/data/"
             f"{acc.CHAIN_FILE}); iteration counts and exit times depend on it")
    for sweep, sfx in (("jacobi", ""), ("inplace", "_inplace")):
        conv = stochastic_value_iteration(problem, grid, sweep=sweep, operator=op, max_iter=cfg["max_iter"])
        ctx.metric(f"iterations_vi{sfx}", conv.iterations if conv.success else None)
        damped = stochastic_value_iteration(problem, grid, sweep=sweep, operator=op, learning_rate=0.019,
                                            damping=0.95, max_iter=cfg["max_iter"])
        ctx.metric(f"iterations_delta_0.019_zeta_0.95{sfx}", damped.iterations if damped.success else None)
        if sweep == "jacobi":
            solution = conv
            curves = {}
            for zeta in (None, 0.95, 0.85):
                it, _ = delta_curve(problem, grid, op, deltas, zeta, sweep=sweep, max_iter=cfg["curve_max_iter"],
                                    progress=ctx.progress)
                z = "none" if zeta is None else f"{zeta:g}"
                curves["no damping" if zeta is None else f"zeta = {z}"] = it
                n, d = best(deltas, it)
                ctx.metric(f"iterations_vs_delta_zeta_{z}", it)
                ctx.metric(f"best_iterations_zeta_{z}", n)
                ctx.metric(f"best_delta_zeta_{z}", d)
                ctx.metric(f"fails_from_delta_zeta_{z}", first_failure(deltas, it))
            plot_curves(ctx, deltas, curves, "Figure 4.9 (ACC, Jacobi sweeps)", "figure_4_9")
            gap = np.max(np.abs(damped.values - conv.values)) / np.max(conv.values)
            ctx.metric("value_functions_agree_max_rel", round(float(gap), 6) if damped.success else None)
    x0 = acc.acc_x0()
    runs = cfg["mc_runs"]
    mc = monte_carlo(problem, solution.policy(), x0, W0, runs=runs, seed=4, max_steps=cfg["mc_max_steps"], record=1,
                     progress=ctx.progress, **ctx.checkpoint_options("monte_carlo_runs"))
    mc_metrics(ctx, mc, "mean_exit_time", dt=problem.dt, unit="_s")
    ctx.metric("dp_value_at_x0_s", round(float(solution.policy().value(x0[None])[0, W0]) * problem.dt, 1))
    ctx.metric("cut_ins_in_sample", int(mc.trajectories[0].modes.sum()))
    ctx.settings.update(mc_runs=runs, mc_seed=4, x0=x0.tolist(), w0=float(acc.LEAD_SPEEDS[W0]),
                        x0_reading="not printed: v_f = v_l = 28.85 m/s, T_g = 1.5 s")
    acc_sample_figure(ctx, mc.trajectories[0], "Figure 4.10 (ACC by DP, sample run)", "figure_4_10")
    _sumo_chain(ctx, cfg, x0)


def _sumo_chain(ctx, cfg, x0):
    """The same DP and Monte Carlo with the lead-speed chain counted in SUMO traffic (dcoc.models.acc)."""
    problem = acc.acc_problem(chain="sumo")
    # conventional VI needs 61,294 sweeps on this chain (max V 13,199 s; measured at 291e756), more than max_iter
    conv = stochastic_value_iteration(problem, acc.acc_grid(), sweep="jacobi", max_iter=cfg["sumo_max_iter"])
    ctx.metric("iterations_vi_sumo_chain", conv.iterations if conv.success else None)
    note_unconverged(ctx, "iterations_vi_sumo_chain", conv)
    mc = monte_carlo(problem, conv.policy(), x0, W0, runs=cfg["mc_runs"], seed=4, max_steps=cfg["mc_max_steps"],
                     progress=ctx.progress, **ctx.checkpoint_options("monte_carlo_runs_sumo_chain"))
    mc_metrics(ctx, mc, "mean_exit_time_sumo_chain", dt=problem.dt, unit="_s")
    src = acc.sumo_lead_speed_file()["source"]
    ctx.note(f"with the chain counted in SUMO traffic ({src['observations']} transitions, "
             f"{100 * src['fraction_outside_W']:.0f} % of the speeds below W and binned to its lowest speed): "
             f"mean exit time {ctx.metrics['mean_exit_time_sumo_chain_s']} s")


register(Study("acc-dp", "4.6.3", "adaptive cruise control, stochastic hybrid DP", REFERENCE, run, MODES))
