"""Study ``acc-smpc``: adaptive cruise control by tree-based SMPC, Section 5.5.2: N = 100, the control-penalty
sweep of Table 5.1, Figure 5.5, beside the DP policy of Section 4.6.3 evaluated on the same plant in this run.
The SMPC's model is linear and ignores the cut-in; the plant has it (the hybrid model of ``acc-dp``) and the
same reconstructed lead-vehicle chain."""

from __future__ import annotations

import numpy as np

from ..dp.stochastic import stochastic_value_iteration
from ..models import acc
from ..montecarlo import monte_carlo
from ..smpc import SMPCController
from ._acc import acc_sample_figure
from ._base import Study, StudyRun, register
from ._stochastic import mc_metrics

REFERENCE = {"smpc_mean_exit_s_N100": 3120.7, "dp_mean_exit_s": 2591, "smpc_mean_exit_s_beta_0.01": 1662,
             "smpc_mean_exit_s_beta_0.05": 1074.1, "smpc_mean_exit_s_beta_0.1": 46.1,
             "smpc_mean_step_ms_N100": 5, "smpc_worst_step_ms_N100": 60}
W0 = int(np.argmin(np.abs(acc.LEAD_SPEEDS - acc.CUT_IN_SPEED)))
MODES = {"full": {"smpc_runs": 10, "smpc_cap_steps": 6000, "dp_runs": 1000, "dp_max_iter": 50_000,
                  "dp_max_steps": 200_000},
         "quick": {"smpc_runs": 1, "smpc_cap_steps": 60, "dp_runs": 20, "dp_max_iter": 300, "dp_max_steps": 300}}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    N = 100
    runs, cap, dp_runs = cfg["smpc_runs"], cfg["smpc_cap_steps"], cfg["dp_runs"]
    plant, x0 = acc.acc_problem(), acc.acc_x0()
    ctx.settings.update(N=N, smpc_runs_per_beta=runs, max_steps=cap, dp_runs=dp_runs, seed=6, t_max_s=10.0,
                        normalized_leaf_probabilities=True, x0=x0.tolist(), w0=float(acc.LEAD_SPEEDS[W0]),
                        lead_speed_chain=acc.CHAIN_FILE)
    dp = stochastic_value_iteration(plant, acc.acc_grid(), sweep="jacobi", max_iter=cfg["dp_max_iter"])
    mc = monte_carlo(plant, dp.policy(), x0, W0, runs=dp_runs, seed=6, max_steps=cfg["dp_max_steps"],
                     progress=ctx.progress)
    mc_metrics(ctx, mc, "dp_mean_exit", dt=acc.DT, unit="_s")
    from ..smpc import build_tree

    depth = int(build_tree(acc.lead_speed_chain(), W0, N).depth.max())
    ctx.metric(f"tree_depth_N{N}", depth)
    ctx.note(f"with the reconstructed chain (largest transition probability {acc.lead_speed_matrix().max():.2f}) the "
             f"most likely {N + 1} nodes reach only {depth} steps ahead: the MILP sees exits only that far")
    samples = {}
    for beta in (0.0, 0.01, 0.05, 0.1):
        ctl = SMPCController(acc.acc_linear_model(), acc.lead_speed_chain(), N, t_max=10.0, E=acc.ACC_E, beta=beta,
                             normalize_leaves=True)
        res = monte_carlo(plant, ctl, x0, W0, runs=runs, seed=6, max_steps=cap, record=1, progress=ctx.progress)
        key = f"smpc_mean_exit_s_N{N}" if beta == 0 else f"smpc_mean_exit_s_beta_{beta:g}"
        s = res.summary(acc.DT)
        ctx.metric(key, round(s["mean"], 1))
        ctx.metric(f"{key}_ci95", [round(v, 1) for v in s["ci95"]])
        ctx.metric(f"{key}_runs", s["runs"])
        ctx.metric(f"{key}_censored", s["censored"])
        tm = ctl.timing()
        tag = f"N{N}" if beta == 0 else f"beta_{beta:g}"
        ctx.metric(f"smpc_mean_step_ms_{tag}", round(tm["mean_ms"], 2))
        ctx.metric(f"smpc_worst_step_ms_{tag}", round(tm["worst_ms"], 2))
        ctx.metric(f"smpc_lp_fallbacks_{tag}", tm["lp_fallbacks"])
        ctx.metric(f"mean_abs_accel_{tag}", round(float(np.mean(np.abs(res.trajectories[0].controls[:-1]))), 4))
        if s["censored"]:
            ctx.note(f"{key}: {s['censored']} of {s['runs']} runs still in G at {cap} s (censored); the mean "
                     "counts them at the cap and is a lower bound")
        samples[beta] = res.trajectories[0]
    ctx.note(f"SMPC means over {runs} runs per beta (the dissertation: 1000), to fit the MILP solves into a run "
             "here; the lead-vehicle chain is reconstructed, so the numbers are not comparable one for one")
    acc_sample_figure(ctx, samples[0.01], "Figure 5.5 (SMPC, beta_a = 0.01)", "figure_5_5")


register(Study("acc-smpc", "5.5.2", "adaptive cruise control by tree-based SMPC", REFERENCE, run, MODES))
