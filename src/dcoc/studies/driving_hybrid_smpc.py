"""Study ``driving-hybrid-smpc``: the hybrid SMPC of Algorithm 5.4 (Section 5.5.3.3) on the driving problem:
ACC-MILP (5.55) or the cruise controller (5.62) (K_p = 0.25 when the gap exceeds 3 s) for each lane, then the
lane-choice MILP (5.60) with beta_l = 1 under t_max = 1 s; N = 35, beta_a = 0.01, no lane-change limit. The mean
first exit time with v_cruise = v_min, step times and lane-change period, Figure 5.8 (tau-bar against v_cruise),
the sample runs of Figures 5.7 (v_cruise = v_min) and 5.9 (23 m/s), the controller in SUMO, and a table of the
driving policies side by side (DP, ADP, SMPC, hybrid SMPC; the calibrated model and SUMO): exit time, lane changes
per minute, mean |a|, step time (one control per call, timed in the SUMO loop).

Step 19 of Algorithm 5.4 stops the lane-choice MILP at t_max, so what it applies depends on the machine's speed;
the fallbacks are counted."""

from __future__ import annotations

from ..models import driving
from ..smpc.driving import HybridLaneSMPC, LaneChangeSMPC
from ._base import Study, StudyRun, register
from ._driving import dp_policy, model_metrics, policy_row, sample_figure, step_metrics, sumo_metrics

REFERENCE = {"mean_exit_s": 1104.9, "step_mean_ms": 17, "step_worst_ms": 145, "lane_change_period_s": 60.3,
             "sumo_mean_exit_s": None}
HYBRID_ROW = "hybrid SMPC (Algorithm 5.4)"
MODES = {
    "full": {"N": 35, "runs": 1000, "max_steps": 20_000, "sumo_episodes": 100, "sumo_max_steps": 3000,
             "v_cruise": [21.0, 22.0, 23.0, 24.0, 25.0, 26.0, 27.2], "sweep_runs": 200,
             "table_runs": 200, "table_sumo_episodes": 30, "dp_grid": 8, "dp_max_iter": 200_000,
             "adp": {"n_train": 2500, "sets": 1, "max_iter": 1000}},
    "quick": {"N": 35, "runs": 2, "max_steps": 8, "sumo_episodes": 1, "sumo_max_steps": 8,
              "v_cruise": [23.0], "sweep_runs": 1, "table_runs": 1, "table_sumo_episodes": 1, "dp_grid": 3,
              "dp_max_iter": 10, "adp": {"n_train": 250, "sets": 1, "max_iter": 2}},
}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    problem = driving.driving_problem(lane_limit=False)
    x0, w0 = driving.driving_x0(lane_limit=False), driving.driving_w0()
    v_min = driving.V_MIN

    def controller(v_cruise=v_min):
        return HybridLaneSMPC(N=cfg["N"], t_max=1.0, beta_a=0.01, beta_l=1.0, v_cruise=v_cruise, K_p=0.25)

    ctx.settings.update(N=cfg["N"], t_max_s=1.0, beta_a=0.01, beta_l=1.0, K_p=0.25, follow_gap_max_s=3.0,
                        v_cruise=v_min, runs=cfg["runs"], max_steps=cfg["max_steps"], seed=1, x0=x0.tolist(),
                        w0=problem.disturbance.values[w0].tolist(), lane_limit=False,
                        chain="P_W(. | ., theta = 1) of the calibration (5.44)",
                        calibration=driving.load_calibration().source.get("command"),
                        solver="HiGHS (highspy); the one-lane MILPs without presolve; MIP start at zero controls")
    ctx.note("the plant is the SUMO-calibrated hybrid model (not the dissertation's simulator); the SMPC's model "
             "keeps only theta = 1")
    hybrid = ctx.part("hybrid", _hybrid, ctx, problem, x0, w0, controller())
    sweep = ctx.part("cruise_sweep", _cruise_sweep, ctx, problem, x0, w0, controller)
    rows = ctx.part("policy_table", policy_table, ctx, cfg, problem, x0, w0)
    if sweep is not None:  # Figure 5.8: tau-bar against v_cruise, v_min's from the main runs
        first = ([round(v_min, 3)], [hybrid["tau"]]) if hybrid is not None else ([], [])
        ctx.figure("figure_5_8", draw_cruise_curve, speeds=first[0] + sweep["speeds"], taus=first[1] + sweep["taus"],
                   published_v_min=REFERENCE["mean_exit_s"], v_min=round(v_min, 3))
    if rows is not None:  # the hybrid SMPC's row is the main runs'
        ctx.metric("policy_table", {**rows, HYBRID_ROW: None if hybrid is None else hybrid["row"]})


def _hybrid(ctx, problem, x0, w0, ctl) -> dict:
    """The main runs with v_cruise = v_min on the model and in SUMO, Figure 5.7; returns tau-bar [s] and the hybrid
    SMPC's row of the policy table."""
    cfg = ctx.config
    mc = model_metrics(ctx, problem, ctl, x0, w0, runs=cfg["runs"], seed=1, max_steps=cfg["max_steps"],
                       progress=ctx.progress)
    step_metrics(ctx, ctl)
    sample_figure(ctx, max(mc.trajectories, key=lambda t: t.exit_time),
                  "Figure 5.7 (hybrid SMPC, v_cruise = v_min, the longest run)", "figure_5_7")
    ep = sumo_metrics(ctx, problem, ctl, episodes=cfg["sumo_episodes"], max_steps=cfg["sumo_max_steps"],
                      progress=ctx.progress)
    ctx.settings.update(sumo_episodes=cfg["sumo_episodes"], sumo_max_steps=cfg["sumo_max_steps"])
    return {"tau": round(float(mc.exit_times.mean()) * problem.dt, 2),
            "row": policy_row(mc, ep, ctl.timing()["mean_ms"])}


def _cruise_sweep(ctx, problem, x0, w0, controller) -> dict:
    """The runs of Figure 5.8 at each v_cruise of the settings, and Figure 5.9 (23 m/s); returns the speeds and
    their tau-bar [s]."""
    cfg = ctx.config
    speeds, taus = [], []
    for v in cfg["v_cruise"]:
        m = model_metrics(ctx, problem, controller(v), x0, w0, runs=cfg["sweep_runs"], seed=2,
                          max_steps=cfg["max_steps"], suffix=f"_vcruise_{v:g}", progress=ctx.progress)
        speeds.append(v)
        taus.append(round(float(m.exit_times.mean()) * problem.dt, 2))
        if abs(v - 23.0) < 1e-9:
            sample_figure(ctx, max(m.trajectories, key=lambda t: t.exit_time),
                          "Figure 5.9 (hybrid SMPC, v_cruise = 23 m/s, the longest run)", "figure_5_9")
    ctx.settings.update(sweep_runs=cfg["sweep_runs"], sweep_seed=2)
    return {"speeds": speeds, "taus": taus}


def policy_table(ctx, cfg, problem, x0, w0) -> dict:
    """DP, ADP and SMPC without the lane-change limit, each on the model (``table_runs`` runs, seed 3) and in SUMO
    (``table_sumo_episodes``); returns their rows of the table (the hybrid SMPC's comes from the part "hybrid")."""
    from ..traffic import sumo_closed_loop
    from ..montecarlo import monte_carlo
    from .driving_adp import adp_policies

    rows = {}
    runs, eps = cfg["table_runs"], cfg["table_sumo_episodes"]

    def add(name, policy):
        mc = monte_carlo(problem, policy, x0, w0, runs=runs, seed=3, max_steps=cfg["max_steps"], record=runs,
                         progress=ctx.progress, **ctx.checkpoint_options(f"monte_carlo_table_{name}"))
        ep = sumo_closed_loop(problem, policy, episodes=eps, seed=1000, max_steps=cfg["sumo_max_steps"],
                              progress=ctx.progress, **ctx.checkpoint_options(f"sumo_table_{name}"))
        rows[name] = policy_row(mc, ep, 1e3 * float(ep.step_times.mean()) if ep.step_times.size else None)

    sol = dp_policy(problem, cfg["dp_grid"], cfg["dp_max_iter"], progress=ctx.progress,
                    **ctx.checkpoint_options(f"values_dp_n{cfg['dp_grid']}"))
    add(f"DP (n = {cfg['dp_grid']})", sol.policy())
    adp_cfg = dict(cfg["adp"])
    (res, _), = adp_policies(problem, adp_cfg, (18, 12, 6), sets=1, lane_limit=False, progress=ctx.progress)
    add("ADP (18-12-6-1L)", res.policy())
    add("SMPC (Algorithm 5.3)", LaneChangeSMPC(N=50, t_max=1.0, beta_a=0.01))
    ctx.settings.update(table_runs=runs, table_seed=3, table_sumo_episodes=eps, table_dp_grid=cfg["dp_grid"],
                        table_adp=adp_cfg)
    ctx.note("policy_table: the hybrid SMPC's row is from the main runs (its step time over all of them); the others "
             f"from {runs} model runs (seed 3) and {eps} SUMO episodes, their step time the mean controller call in "
             "SUMO; no lane-change limit for any")
    return rows


def draw_cruise_curve(d):
    from ._plot import plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(d["speeds"], d["taus"], "o-", label="ours")
    if d.get("published_v_min") is not None:  # the dissertation's figure at v_cruise = v_min (Section 5.5.3.3)
        ax.plot([d.get("v_min", d["speeds"][0])], [d["published_v_min"]], "rs", label="dissertation, v_cruise = v_min")
    ax.legend(fontsize=8)
    ax.set_xlabel("v_cruise [m/s]")
    ax.set_ylabel("mean first exit time [s]")
    ax.set_title("Figure 5.8 (hybrid SMPC)")
    return fig


register(Study("driving-hybrid-smpc", "5.5.3.3", "autonomous driving by the hybrid SMPC (Algorithm 5.4)", REFERENCE,
               run, MODES, parts=("hybrid", "cruise_sweep", "policy_table")))
