"""Study ``vdp-linear``: the linearized van der Pol oscillator of Section 3.4.1.1, (3.21)-(3.22), by MILP, LP and
LP-based MPC: Table 3.1 and Figure 3.2."""

from __future__ import annotations

import numpy as np

from ..models.vdp_linear import X0, vdp_linear_model
from ._base import Study, StudyRun, register
from ._linear import mpc_runs, open_loop_table

REFERENCE = {"zero_control_exit": 15, "milp_direct_N45_exit": 44, "milp_iter_exit": 44, "lp_direct_N75_exit": 41,
             "mpc_exit": 44, "milp_direct_N55_exit": 44, "milp_direct_N75_exit": 44, "milp_iter_alpha5_exit": 44,
             "milp_iter_alpha10_exit": 44, "milp_iter_alpha15_exit": 44, "lp_direct_N45_exit": 44,
             "lp_direct_N55_exit": 44, "lp_iter_alpha5_exit": 44, "lp_iter_alpha15_exit": 44,
             "lp_iter_alpha25_exit": 43, "mpc_mean_step_ms": 2, "mpc_worst_step_ms": 7}

MODES = {"full": {"timing_repeats": 100, "mpc_runs": 100}, "quick": {"timing_repeats": 3, "mpc_runs": 3}}


def run(ctx: StudyRun) -> None:
    model = vdp_linear_model()
    repeats = ctx.config["timing_repeats"]
    ctx.settings.update(x0=X0.tolist(), big_m=100, q=1, feasibility_tol=model.feasibility_tol, solver="HiGHS",
                        repeats_for_times=repeats, mpc_alpha_lp=25, N_ub="inf",
                        times="worst and median wall time of each whole procedure over the repeats")
    best = open_loop_table(ctx, model, X0, milp_N=(45, 55, 75), lp_N=(45, 55, 75), milp_alphas=(5, 10, 15),
                           alpha_lp_for_milp=25, lp_alphas=(5, 15, 25), repeats=repeats, time_limit=60)
    mpc = mpc_runs(ctx, model, X0, 25, runs=ctx.config["mpc_runs"], extra_alphas=(5, 15, 35))
    if ctx.metrics["mpc_exit"] != 44:
        ctx.note("LP (3.19) has many optimal solutions; which one HiGHS returns decides the MPC's exit time "
                 f"({ctx.metrics['mpc_exit']} with alpha_LP = 25; see mpc_exit_alpha* for other alpha_LP)")
    _figure(ctx, model, best, mpc)


def _figure(ctx, model, best, mpc):
    ctx.figure("figure_3_2", draw_figure_3_2, milp_states=model.trajectory(X0, best.controls[:best.exit_time]),
               milp_controls=best.controls[:best.exit_time, 0], milp_exit=best.exit_time, mpc_states=mpc.states,
               mpc_controls=mpc.controls[:-1, 0], mpc_exit=mpc.exit_time)


def draw_figure_3_2(d):
    from ._plot import finish_phase_plane, mark_bounds, plt

    traj, mpc = np.asarray(d["milp_states"], dtype=float), np.asarray(d["mpc_states"], dtype=float)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(5.5, 6.5))
    a1.plot(traj[:, 0], traj[:, 1], "b.-", label=f"MILP-iter (tau = {d['milp_exit']})")
    a1.plot(mpc[:, 0], mpc[:, 1], "r.--", label=f"MPC (tau = {d['mpc_exit']})")
    finish_phase_plane(a1, (1, 1), (2, 3), "k--")
    a2.step(np.arange(len(d["milp_controls"])), d["milp_controls"], "b", where="post", label="MILP-iter")
    a2.step(np.arange(len(d["mpc_controls"])), d["mpc_controls"], "r--", where="post", label="MPC")
    mark_bounds(a2, (-12, 12), label="bounds of U", color="k", ls=":")
    a2.set_xlabel("t [steps]")
    a2.set_ylabel("u")
    a2.legend(fontsize=8)
    a1.set_title("Figure 3.2 (VDP, linear model)")
    return fig


register(Study("vdp-linear", "3.4.1.1", "van der Pol, linear model: MILP, LP and LP-based MPC", REFERENCE, run, MODES))
