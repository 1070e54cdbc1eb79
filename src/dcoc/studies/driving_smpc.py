"""Study ``driving-smpc``: the driving problem of Section 4.5 by tree-based SMPC, Algorithm 5.3 (Section 5.5.3.2):
MILP (5.51) (with the lane as a state, an exact reformulation; ``--set form=printed`` for the z form) on the
N = 50 most likely nodes of the chain (5.44) under t_max = 1 s, LP (5.52) when the limit is hit,
beta_a = 0.01, no lane-change limit (G of (5.53)); the mean first exit time over Monte-Carlo runs of the
SUMO-calibrated hybrid model, the controller's step times and lane-change period, Figure 5.6, the same controller
in SUMO, and beside it the conventional DP policy without the lane-change limit on the same runs.

Algorithm 5.3 switches to the LP when the MILP runs past t_max, so what it applies depends on the machine's speed:
two runs on different machines (or with other load) may differ; the fallbacks are counted."""

from __future__ import annotations

from ..models import driving
from ..smpc.driving import LaneChangeSMPC
from ._base import Study, StudyRun, register
from ._driving import dp_policy, model_metrics, sample_figure, step_metrics, sumo_metrics

REFERENCE = {"mean_exit_s": 912, "step_mean_ms": 81, "step_worst_ms": 1030, "lane_change_period_s": 144.2,
             "sumo_mean_exit_s": None, "dp_mean_exit_s_no_lane_limit": 1703.8,
             "dp_lane_change_period_s_no_lane_limit": 2.9}
MODES = {
    "full": {"N": 50, "form": "lane-state", "runs": 1000, "max_steps": 20_000, "sumo_episodes": 100,
             "sumo_max_steps": 3000, "dp_grid": 8, "dp_max_iter": 200_000, "dp_runs": 1000},
    "quick": {"N": 50, "form": "lane-state", "runs": 2, "max_steps": 8, "sumo_episodes": 1, "sumo_max_steps": 8,
              "dp_grid": 3, "dp_max_iter": 10, "dp_runs": 10},
}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    problem = driving.driving_problem(lane_limit=False)
    x0, w0 = driving.driving_x0(lane_limit=False), driving.driving_w0()
    ctl = LaneChangeSMPC(N=cfg["N"], t_max=1.0, beta_a=0.01, form=cfg["form"])
    ctx.settings.update(N=cfg["N"], t_max_s=1.0, beta_a=0.01, chain="P_W(. | ., theta = 1) of the calibration (5.44)",
                        runs=cfg["runs"], max_steps=cfg["max_steps"], seed=1, x0=x0.tolist(),
                        w0=problem.disturbance.values[w0].tolist(), lane_limit=False,
                        calibration=driving.load_calibration().source.get("command"),
                        form=ctl.form, solver="HiGHS (highspy), MIP start at zero controls, mip_rel_gap 1e-9"
                        + ("; no presolve (the lane-state form)" if ctl.form == "lane-state" else ""))
    ctx.note("the plant is the SUMO-calibrated hybrid model (not the dissertation's simulator); the SMPC's model "
             "keeps only theta = 1 (the closest cars stay the closest cars)")
    ctx.part("smpc_model", _smpc_model, ctx, problem, ctl, x0, w0)
    ctx.part("smpc_sumo", _smpc_sumo, ctx, problem, ctl)
    ctx.part("dp", _dp_beside, ctx, problem, x0, w0)
    if ctx.quick:
        ctx.note(f"quick: {cfg['runs']} runs of at most {cfg['max_steps']} steps, DP stopped after "
                 f"{cfg['dp_max_iter']} sweeps")


def _smpc_model(ctx, problem, ctl, x0, w0):
    """Algorithm 5.3's Monte Carlo on the calibrated model, its step times, Figure 5.6."""
    cfg = ctx.config
    mc = model_metrics(ctx, problem, ctl, x0, w0, runs=cfg["runs"], seed=1, max_steps=cfg["max_steps"],
                       progress=ctx.progress)
    step_metrics(ctx, ctl)
    ctx.metric("lp_fallbacks", ctl.timing()["lp_fallbacks"])
    sample_figure(ctx, max(mc.trajectories, key=lambda t: t.exit_time), "Figure 5.6 (SMPC, Algorithm 5.3, the "
                  "longest run)", "figure_5_6")


def _smpc_sumo(ctx, problem, ctl):
    """Algorithm 5.3 inside SUMO (beyond the dissertation)."""
    cfg = ctx.config
    sumo_metrics(ctx, problem, ctl, episodes=cfg["sumo_episodes"], max_steps=cfg["sumo_max_steps"],
                 progress=ctx.progress)
    ctx.settings.update(sumo_episodes=cfg["sumo_episodes"], sumo_max_steps=cfg["sumo_max_steps"])


def _dp_beside(ctx, problem, x0, w0):
    """Beside it: conventional DP without the lane-change limit (the dissertation quotes its ADP, "similar for
    DP")."""
    cfg = ctx.config
    sol = dp_policy(problem, cfg["dp_grid"], cfg["dp_max_iter"], progress=ctx.progress,
                    **ctx.checkpoint_options(f"values_dp_n{cfg['dp_grid']}"))
    ctx.metric("dp_iterations_no_lane_limit", sol.iterations if sol.success else None)
    ctx.metric("dp_status_no_lane_limit", sol.status)
    model_metrics(ctx, problem, sol.policy(), x0, w0, runs=cfg["dp_runs"], seed=1, max_steps=cfg["max_steps"],
                  prefix="dp_", suffix="_no_lane_limit", progress=ctx.progress)
    ctx.settings.update(dp_grid=f"{cfg['dp_grid']}^2 x 4 (s_c, s_o, v_m) x 25 w", dp_runs=cfg["dp_runs"])


register(Study("driving-smpc", "5.5.3.2", "autonomous driving by tree-based SMPC (Algorithm 5.3)", REFERENCE, run,
               MODES, parts=("smpc_model", "smpc_sumo", "dp")))
