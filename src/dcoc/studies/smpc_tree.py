"""Study ``smpc-tree``: the influence of the tree size N on tree-based SMPC, Section 5.5.1, system (5.43):
mean exit time against N (Figure 5.3) beside a DP reference computed here (time-layered stochastic DP on a dense
grid, 21 controls), and the per-step time against N (Figure 5.4); a sample run (Figure 5.2)."""

from __future__ import annotations

import numpy as np

from ..dp.stochastic_backward import stochastic_backward_induction
from ..models import smpc_example as S
from ..montecarlo import monte_carlo
from ..smpc import SMPCController
from ._base import Study, StudyRun, register
from ._stochastic import mc_metrics

REFERENCE = {"dp_reference_mean_exit": 32.41, "smpc_mean_exit_N100": None, "smpc_mean_exit_N300": None,
             "smpc_mean_exit_N500": None}

MODES = {
    "full": {"dp_grid_q": 301, "horizon": 300, "dp_runs": 1000, "t_max_s": 10.0,
             "smpc_runs_per_N": {10: 200, 25: 200, 50: 200, 100: 200, 200: 60, 300: 40, 500: 20}},
    "quick": {"dp_grid_q": 41, "horizon": 120, "dp_runs": 300, "t_max_s": 0.5,
              "smpc_runs_per_N": {10: 2, 100: 1, 300: 1, 500: 1}},
}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    q, horizon, dp_runs = cfg["dp_grid_q"], cfg["horizon"], cfg["dp_runs"]
    plan = cfg["smpc_runs_per_N"]
    t_max = cfg["t_max_s"]
    x0 = np.r_[S.X0, 0.0]
    ctx.settings.update(x0=S.X0.tolist(), w0=-1, dp_grid=[q, q], dp_controls=21, dp_horizon=horizon,
                        smpc_runs_per_N={str(k): v for k, v in plan.items()}, t_max_s=t_max, big_m=100, seed=5,
                        dp_reading="time-layered backward induction V_t = max_u 1 + E V_{t+1}, V_horizon = 0")
    dp = stochastic_backward_induction(S.problem_at, S.dp_grid(q), horizon, progress=ctx.progress)
    policies = {}

    def dp_controller(X, t, W):
        out = np.empty((len(X), 1))
        for tv in np.unique(X[:, 2]):
            m = X[:, 2] == tv
            if tv not in policies:
                policies[tv] = dp.policy(int(tv))
            out[m] = policies[tv](X[m, :2], w=W[m])
        return out

    mc = monte_carlo(S.plant(), dp_controller, x0, S.W0, runs=dp_runs, seed=5, max_steps=horizon,
                     progress=ctx.progress)
    mc_metrics(ctx, mc, "dp_reference_mean_exit")
    ctx.metric("dp_reference_value_at_x0", round(float(dp.value(0)[q // 2, q // 2, S.W0]), 3))
    ctx.metric("dp_grid_points", q * q)
    ctx.metric("dp_solve_s", round(dp.wall_time, 2))
    Ns, means, lo, hi, tmean, tworst = [], [], [], [], [], []
    sample = None
    for N, runs in plan.items():
        ctl = SMPCController(S.linear_model(), S.chain(), N, t_max=t_max, E=S.E, state_map=lambda x: (x[:2], x[2]))
        res = monte_carlo(S.plant(), ctl, x0, S.W0, runs=runs, seed=5, max_steps=horizon, record=1)
        mc_metrics(ctx, res, f"smpc_mean_exit_N{N}")
        tm = ctl.timing()
        ctx.metric(f"smpc_mean_step_ms_N{N}", round(tm["mean_ms"], 2))
        ctx.metric(f"smpc_worst_step_ms_N{N}", round(tm["worst_ms"], 2))
        ctx.metric(f"smpc_lp_fallbacks_N{N}", tm["lp_fallbacks"])
        ctx.metric(f"tree_depth_N{N}", int(ctl.trees(S.W0).depth.max()))
        Ns.append(N)
        means.append(res.mean)
        lo.append(res.ci95[0])
        hi.append(res.ci95[1])
        tmean.append(tm["mean_ms"])
        tworst.append(tm["worst_ms"])
        if N == 100:
            sample = res.trajectories[0]
    ctx.note("the SMPC means use fewer runs than the dissertation's 1000 (see smpc_mean_exit_N*_runs) to fit "
             "the MILP solves into a run on this machine; the 95 % intervals say how far they can be trusted")
    _figures(ctx, Ns, means, lo, hi, tmean, tworst, mc.mean, sample)


def _figures(ctx, Ns, means, lo, hi, tmean, tworst, dp_mean, sample):
    ctx.figure("figure_5_3", draw_figure_5_3, N=Ns, means=means, lo=lo, hi=hi, dp_mean=dp_mean,
               published_dp_mean=REFERENCE["dp_reference_mean_exit"])
    ctx.figure("figure_5_4", draw_figure_5_4, N=Ns, mean_ms=tmean, worst_ms=tworst)
    if sample is not None:
        ctx.figure("figure_5_2", draw_figure_5_2, states=sample.states, controls=sample.controls[:-1, 0],
                   w=S.W_VALUES[sample.disturbances], exit_time=sample.exit_time)


def draw_figure_5_3(d):
    from ._plot import plt

    means = np.asarray(d["means"], dtype=float)
    lo = np.asarray([m if v is None else v for m, v in zip(means, d["lo"])], dtype=float)  # None: a single run
    lo = np.maximum(lo, 0.0)  # an exit time is >= 0: the normal interval is cut there
    hi = np.asarray([m if v is None else v for m, v in zip(means, d["hi"])], dtype=float)
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    ax.errorbar(d["N"], means, yerr=[means - lo, hi - means], fmt="ko",
                capsize=3, label="SMPC (95 % interval)")
    ax.axhline(d["dp_mean"], color="b", ls="--", label=f"DP reference {d['dp_mean']:.2f}")
    if d.get("published_dp_mean") is not None:
        ax.axhline(d["published_dp_mean"], color="r", ls=":", label=f"dissertation's DP {d['published_dp_mean']:.2f}")
    ax.set_xlabel("N")
    ax.set_ylabel("mean first exit time [steps]")
    ax.legend(fontsize=8)
    ax.set_title("Figure 5.3 (mean exit time against the tree size N)")
    return fig


def draw_figure_5_4(d):
    from ._plot import plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    a1.plot(d["N"], d["mean_ms"], "ko-")
    a2.plot(d["N"], d["worst_ms"], "ro-")
    a1.set_ylabel("mean time per step [ms]")
    a2.set_ylabel("worst time per step [ms]")
    for a in (a1, a2):
        a.set_xlabel("N")
        a.set_yscale("log")
    fig.suptitle("Figure 5.4")
    return fig


def draw_figure_5_2(d):
    from ._plot import mark_bounds, plt

    states = np.asarray(d["states"], dtype=float)
    fig, ax = plt.subplots(2, 2, figsize=(9, 5.5), sharex=True)
    t = np.arange(states.shape[0])
    for a, i, name in ((ax[0, 0], 0, "r1"), (ax[0, 1], 1, "r2")):
        a.plot(t, states[:, i], "k.-", label="sample run")
        mark_bounds(a, (2, -2), label="bounds of G", ls="--")
        a.set_ylabel(name)
    ax[0, 0].legend(fontsize=8)
    ax[1, 0].step(t[:-1], d["controls"], where="post")
    ax[1, 0].set_ylabel("u")
    ax[1, 1].step(t, d["w"], where="post")
    ax[1, 1].set_ylabel("w")
    for a in ax[1]:
        a.set_xlabel("t [steps]")
    fig.suptitle(f"Figure 5.2 (SMPC, N = 100, exit at {d['exit_time']})")
    fig.tight_layout()
    return fig


register(Study("smpc-tree", "5.5.1", "tree-based SMPC, influence of the tree size", REFERENCE, run, MODES))
