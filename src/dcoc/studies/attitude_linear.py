"""Study ``attitude-linear``: spacecraft attitude with two reaction wheels, Section 3.4.1.2, by MILP, LP and
LP-based MPC: Table 3.2 and Figure 3.3, for the model linearized from the stated physics (unsuffixed keys) and for
the printed matrices (``_printed``); see :mod:`dcoc.models.attitude` for the reading."""

from __future__ import annotations

import numpy as np

from ..models.attitude import DEG, X0, attitude_linear_model
from ._base import Study, StudyRun, register
from ._linear import mpc_runs, open_loop_table

REFERENCE = {"zero_control_exit": 54, "milp_iter_exit": 172, "lp_direct_N225_exit": 77, "mpc_exit": 172,
             "milp_direct_N175_exit": 172, "milp_direct_N200_exit": 172, "milp_direct_N225_exit": 172,
             "milp_iter_alpha5_exit": 172, "milp_iter_alpha10_exit": 172, "milp_iter_alpha15_exit": 172,
             "lp_direct_N175_exit": 172, "lp_direct_N200_exit": 172, "lp_iter_alpha25_exit": 172,
             "lp_iter_alpha50_exit": 172, "lp_iter_alpha75_exit": 172, "mpc_mean_step_ms": 330,
             "mpc_worst_step_ms": 1140, "milp_direct_N225_worst_ms": 6890, "milp_iter_alpha5_worst_ms": 1390}

MILP_N = (175, 200, 225)
# quick: no printed model, no rebuilt-LP MPC, MILP-direct at N = 175 only (the keys of N = 200, 225 None)
MODES = {"full": {"timing_repeats": 10, "printed": True, "mpc_runs": 3, "mpc_rebuild": True,
                  "milp_direct_N": list(MILP_N)},
         "quick": {"timing_repeats": 1, "printed": False, "mpc_runs": 1, "mpc_rebuild": False,
                   "milp_direct_N": [175]}}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    repeats = cfg["timing_repeats"]
    ctx.settings.update(x0=X0.tolist(), big_m=100, q=1, solver="HiGHS", repeats_for_times=repeats,
                        mpc_alpha_lp=50, N_ub="inf", milp_time_limit_s=120,
                        linearization="Jacobian at omega = 0, wheels (190, -100), Euler angles 0; Euler, dt = 2 s")
    results = {}
    for which, sfx in (("physical", ""), ("printed", "_printed"))[:2 if cfg["printed"] else 1]:
        model = attitude_linear_model(which)
        best = open_loop_table(ctx, model, X0, milp_N=tuple(cfg["milp_direct_N"]), lp_N=MILP_N,
                               milp_alphas=(5, 10, 15), alpha_lp_for_milp=50, lp_alphas=(25, 50, 75),
                               repeats=repeats, time_limit=120, suffix=sfx)
        for N in sorted(set(MILP_N) - set(cfg["milp_direct_N"])):
            for k in ("exit", "status", "worst_ms", "median_ms"):
                ctx.metric(f"milp_direct_N{N}_{k}{sfx}", None)
        mpc = None
        if which == "physical":  # the printed model's 650-step optimum makes every MPC LP four times longer
            mpc = mpc_runs(ctx, model, X0, 50, runs=cfg["mpc_runs"], suffix=sfx, rebuild=cfg["mpc_rebuild"])
        results[which] = (model, best, mpc)
    if cfg["printed"]:
        ctx.note("printed B and d (Section 3.4.1.2) differ from the linearization of the stated physics by a dropped "
                 f"leading digit; with them the optimum is {ctx.metrics['milp_iter_exit_printed']} steps, with the "
                 f"linearization {ctx.metrics['milp_iter_exit']}")
    if ctx.quick:
        ctx.note("quick mode: MILP-direct at N = 175 only (N = 200, 225: None), the MPC without the rebuilt-LP "
                 "variant, the printed matrices not run")
    _figure(ctx, results["physical"])


def _figure(ctx, res):
    model, best, mpc = res
    ctx.figure("figure_3_3", draw_figure_3_3, milp_states=model.trajectory(X0, best.controls[:best.exit_time]),
               milp_controls=best.controls[:best.exit_time], milp_exit=best.exit_time, mpc_states=mpc.states,
               mpc_controls=mpc.controls[:-1], mpc_exit=mpc.exit_time)


def draw_figure_3_3(d):
    from ._plot import mark_bounds, plt

    traj, mpc = np.asarray(d["milp_states"], dtype=float), np.asarray(d["mpc_states"], dtype=float)
    mu, pu = np.asarray(d["milp_controls"], dtype=float), np.asarray(d["mpc_controls"], dtype=float)
    fig, ax = plt.subplots(3, 1, figsize=(6, 7.5), sharex=True)
    ax[0].plot(np.arange(len(traj)), traj[:, 1] / DEG, "b", label=f"MILP-iter (tau = {d['milp_exit']})")
    ax[0].plot(np.arange(len(mpc)), mpc[:, 1] / DEG, "r--", label=f"MPC (tau = {d['mpc_exit']})")
    mark_bounds(ax[0], (44.995, 45.005), label="bounds of G", color="k", ls=":")
    ax[0].set_ylabel("theta [deg]")
    ax[0].legend(fontsize=8)
    for i, a in enumerate(ax[1:]):
        a.step(np.arange(len(mu)), mu[:, i], "b", where="post")
        a.step(np.arange(len(pu)), pu[:, i], "r--", where="post")
        a.set_ylabel(f"alpha_w{2 * i + 1} [rad/s^2]")
    ax[2].set_xlabel("t (steps of 2 s)")
    ax[0].set_title("Figure 3.3 (attitude, linearized model)")
    return fig


register(Study("attitude-linear", "3.4.1.2", "spacecraft attitude, two wheels, linear model: MILP, LP, MPC",
               REFERENCE, run, MODES))
