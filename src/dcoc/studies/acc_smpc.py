"""Study ``acc-smpc``: adaptive cruise control by tree-based SMPC, Section 5.5.2: N = 100, the control-penalty
sweep of Table 5.1, Figure 5.5, beside the DP policy of Section 4.6.3 evaluated on the same plant in this run.
The SMPC's model is linear and ignores the cut-in; the plant has it (the hybrid model of ``acc-dp``) and the
same reconstructed lead-vehicle chain. Beside it, the same DP and SMPC on other lead-speed chains (the chain counted
in SUMO traffic and the reconstruction made more persistent), which shows where the tree SMPC overtakes DP.

With beta = 0 the MILP (5.27) has many optima wherever no node of the tree leaves G (they all cost 0), and the
dissertation does not say which one Algorithm 5.2 applies. HiGHS from scratch returns a vertex, the acceleration at
its bound, which matches the frequent velocity changes that Section 5.5.2 describes for beta = 0; that is the
study's SMPC. The same MILPs solved from the zero controls (:class:`dcoc.smpc.SMPCController`, ``zero_start``)
apply a = 0 among equal optima, and that closed loop is reported beside it (``smpc_mean_exit_s_N100_zero_start``).
Measured at 96f1558 and 291e756 (10 runs each, reconstructed chain): 31.3 s from scratch (mean |a| 0.247 m/s^2,
the bound is 0.25), 242.7 s from the zero controls (mean |a| 0.018)."""

from __future__ import annotations

import numpy as np

from ..dp.stochastic import stochastic_value_iteration
from ..models import acc
from ..montecarlo import monte_carlo
from ..smpc import SMPCController
from ._acc import acc_sample_figure
from ._base import Study, StudyRun, register
from ._stochastic import mc_metrics, note_unconverged

REFERENCE = {"smpc_mean_exit_s_N100": 3120.7, "dp_mean_exit_s": 2591, "smpc_mean_exit_s_beta_0.01": 1662,
             "smpc_mean_exit_s_beta_0.05": 1074.1, "smpc_mean_exit_s_beta_0.1": 46.1,
             "smpc_mean_step_ms_N100": 5, "smpc_worst_step_ms_N100": 60}
W0 = int(np.argmin(np.abs(acc.LEAD_SPEEDS - acc.CUT_IN_SPEED)))
# chains: the lead-speed chains run beside the reconstruction (DP and SMPC N = 100 on each; see dcoc.models.acc).
# dp_max_iter: Jacobi VI (k = 1, eps = 0.01) converges after 8022 sweeps on the reconstructed chain, 61,294 on the
# SUMO chain (max V 13,199 s: its lead stays in the lowest bin with probability 0.90) and 179,892 on persistent-0.95
# (measured at 291e756; the earlier limit of 50,000 left the last two unconverged)
MODES = {"full": {"smpc_runs": 10, "smpc_cap_steps": 6000, "dp_runs": 1000, "dp_max_iter": 500_000,
                  "dp_max_steps": 200_000,
                  "chains": ["sumo", "persistent-0.5", "persistent-0.8", "persistent-0.95"]},
         "quick": {"smpc_runs": 1, "smpc_cap_steps": 60, "dp_runs": 20, "dp_max_iter": 300, "dp_max_steps": 300,
                   "chains": ["sumo"]}}
N = 100


def _dp_mean(ctx, cfg, plant, x0, key):
    """The DP policy of ``plant`` (Jacobi VI) in the Monte Carlo of the same plant; returns the mean [s]."""
    dp = stochastic_value_iteration(plant, acc.acc_grid(), sweep="jacobi", max_iter=cfg["dp_max_iter"])
    ctx.metric(f"{key}_vi_status", dp.status)
    ctx.metric(f"{key}_vi_sweeps", dp.nit)
    note_unconverged(ctx, key, dp)
    mc = monte_carlo(plant, dp.policy(), x0, W0, runs=cfg["dp_runs"], seed=6, max_steps=cfg["dp_max_steps"],
                     progress=ctx.progress, **ctx.checkpoint_options(f"monte_carlo_{key}"))
    mc_metrics(ctx, mc, key, dt=acc.DT, unit="_s")
    return mc.summary(acc.DT)["mean"]


def _smpc_mean(ctx, cfg, plant, x0, chain, beta, key, tag, zero_start=False):
    """Algorithm 5.2 with N = 100 on ``plant`` (the tree from ``chain``; ``zero_start``: see
    :class:`dcoc.smpc.SMPCController`); returns the first run and the mean [s]."""
    runs, cap = cfg["smpc_runs"], cfg["smpc_cap_steps"]
    ctl = SMPCController(acc.acc_linear_model(), acc.lead_speed_chain(chain), N, t_max=10.0, E=acc.ACC_E,
                         beta=beta, normalize_leaves=True, zero_start=zero_start)
    res = monte_carlo(plant, ctl, x0, W0, runs=runs, seed=6, max_steps=cap, record=1, progress=ctx.progress,
                      **ctx.checkpoint_options(f"monte_carlo_{key}"))
    s = res.summary(acc.DT)
    ctx.metric(key, round(s["mean"], 1))
    ctx.metric(f"{key}_ci95", [round(v, 1) for v in s["ci95"]])
    ctx.metric(f"{key}_runs", s["runs"])
    ctx.metric(f"{key}_censored", s["censored"])
    tm = ctl.timing()
    ctx.metric(f"smpc_mean_step_ms_{tag}", round(tm["mean_ms"], 2))
    ctx.metric(f"smpc_worst_step_ms_{tag}", round(tm["worst_ms"], 2))
    ctx.metric(f"smpc_lp_fallbacks_{tag}", tm["lp_fallbacks"])
    ctx.metric(f"mean_abs_accel_{tag}", round(float(np.mean(np.abs(res.trajectories[0].controls[:-1]))), 4))
    if s["censored"]:
        ctx.note(f"{key}: {s['censored']} of {s['runs']} runs still in G at {cap} s (censored); the mean "
                 "counts them at the cap and is a lower bound")
    return res.trajectories[0], s["mean"]


def _tree_depth(chain):
    from ..smpc import build_tree

    return int(build_tree(acc.lead_speed_chain(chain), W0, N).depth.max())


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    plant, x0 = acc.acc_problem(), acc.acc_x0()
    ctx.settings.update(N=N, smpc_runs_per_beta=cfg["smpc_runs"], max_steps=cfg["smpc_cap_steps"],
                        dp_runs=cfg["dp_runs"], seed=6, t_max_s=10.0, normalized_leaf_probabilities=True,
                        x0=x0.tolist(), w0=float(acc.LEAD_SPEEDS[W0]), lead_speed_chain=acc.CHAIN_FILE,
                        other_chains=list(cfg["chains"]))
    ctx.part("reconstructed", _reconstructed, ctx, cfg, plant, x0)
    ratios = {}
    for chain in cfg["chains"]:  # each chain kept by --checkpoint once done
        ctx.part(f"other_chains:{chain}", _other_chain, ctx, cfg, x0, chain)
        key = f"smpc_over_dp_{chain.replace('-', '_')}"
        if key in ctx.metrics:  # not where the part was left out
            ratios[chain] = ctx.metrics[key]
    if ratios:
        over = [c for c, r in ratios.items() if r is not None and r > 1]
        ctx.note("SMPC (N = 100) against DP on each lead-speed chain: " + ", ".join(
            f"{c} {r:.2f}" if r is not None else f"{c} -" for c, r in ratios.items())
            + ("; the SMPC lives longer than DP on " + ", ".join(over) if over else "; DP lives longer on every chain"))


def _reconstructed(ctx, cfg, plant, x0):
    """DP and the beta sweep of Table 5.1 on the reconstructed chain; Figure 5.5."""
    _dp_mean(ctx, cfg, plant, x0, "dp_mean_exit")
    depth = _tree_depth("reconstructed")
    ctx.metric(f"tree_depth_N{N}", depth)
    ctx.note(f"with the reconstructed chain (largest transition probability {acc.lead_speed_matrix().max():.2f}) the "
             f"most likely {N + 1} nodes reach only {depth} steps ahead: the MILP sees exits only that far")
    samples = {}
    for beta in (0.0, 0.01, 0.05, 0.1):
        key = f"smpc_mean_exit_s_N{N}" if beta == 0 else f"smpc_mean_exit_s_beta_{beta:g}"
        tag = f"N{N}" if beta == 0 else f"beta_{beta:g}"
        samples[beta], _ = _smpc_mean(ctx, cfg, plant, x0, "reconstructed", beta, key, tag)
    # the tie among optimal plans: the same MILPs solved from the zero controls (beta = 0, where most plans tie)
    _, zero = _smpc_mean(ctx, cfg, plant, x0, "reconstructed", 0.0, f"smpc_mean_exit_s_N{N}_zero_start",
                         f"N{N}_zero_start", zero_start=True)
    ctx.note(f"beta = 0: every plan whose tree has no exit costs 0, so the MILP has many optima; HiGHS from scratch "
             f"returns a vertex (the acceleration at its bound); solved from the zero controls, the SMPC applies "
             f"a = 0 among them and the closed loop lives {zero:.1f} s on average (smpc_mean_exit_s_N{N}_zero_start)")
    ctx.note(f"SMPC means over {cfg['smpc_runs']} runs per beta (the dissertation: 1000), to fit the MILP solves "
             "into a run here; the lead-vehicle chain is reconstructed, so the numbers are not comparable one for one")
    acc_sample_figure(ctx, samples[0.01], "Figure 5.5 (SMPC, beta_a = 0.01)", "figure_5_5")


def _other_chain(ctx, cfg, x0, chain):
    """Issue of the unprinted chain: DP and SMPC (N = 100, beta = 0) on the plant with another lead-speed chain
    (the SUMO counts; the reconstruction made persistent, (1 - B) P + B I), the SMPC's tree from the same chain."""
    plant = acc.acc_problem(chain=chain)
    tag = chain.replace("-", "_")
    dp = _dp_mean(ctx, cfg, plant, x0, f"dp_mean_exit_{tag}")
    _, smpc = _smpc_mean(ctx, cfg, plant, x0, chain, 0.0, f"smpc_mean_exit_s_N{N}_{tag}", f"N{N}_{tag}")
    ctx.metric(f"tree_depth_N{N}_{tag}", _tree_depth(chain))
    ctx.metric(f"smpc_over_dp_{tag}", None if dp <= 0 else round(smpc / dp, 3))


register(Study("acc-smpc", "5.5.2", "adaptive cruise control by tree-based SMPC", REFERENCE, run, MODES,
               parts=("reconstructed", "other_chains")))
