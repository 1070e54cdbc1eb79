"""What the driving studies share: the metrics of a driving policy on the calibrated model (exit time with its 95 %
interval, lane-change period, mean |a|, controller step times) and in SUMO, and the sample-run figure."""

from __future__ import annotations

import numpy as np

from ..models import driving
from ..montecarlo import monte_carlo

__all__ = ["model_metrics", "dp_policy", "step_metrics", "sumo_metrics", "lane_change_period", "policy_row",
           "sample_figure"]


def lane_change_period(trajectories, dt: float = driving.DT) -> float | None:
    """Seconds of driving per lane change over recorded runs (None without any change)."""
    changes = sum(int(np.round(t.controls[:-1, 1]).sum()) for t in trajectories)
    driven = sum(t.exit_time for t in trajectories) * dt
    return round(driven / changes, 2) if changes else None


def mean_abs_accel(trajectories) -> float | None:
    """Mean |a_m| over the steps of recorded runs (None without any step)."""
    acc = np.concatenate([np.abs(t.controls[:-1, 0]) for t in trajectories])
    return round(float(acc.mean()), 4) if acc.size else None


def model_metrics(ctx, problem, controller, x0, w0, *, runs: int, seed: int, max_steps: int, prefix: str = "",
                  suffix: str = "", progress: bool = False):
    """Monte Carlo of ``controller`` on the calibrated hybrid model, every run recorded: mean_exit_s, its 95 %
    interval, runs, censored, lane_change_period_s and mean_abs_accel (keys between ``prefix`` and ``suffix``).
    Returns the result."""
    def key(name):
        return f"{prefix}{name}{suffix}"

    mc = monte_carlo(problem, controller, x0, w0, runs=runs, seed=seed, max_steps=max_steps, record=runs,
                     progress=progress, **ctx.checkpoint_options(f"monte_carlo_{key('runs')}"))
    s = mc.summary(problem.dt)

    ctx.metric(key("mean_exit_s"), round(s["mean"], 2))
    ctx.metric(key("mean_exit_ci95_s"), [round(v, 2) for v in s["ci95"]])
    ctx.metric(key("runs"), s["runs"])
    ctx.metric(key("censored"), s["censored"])
    ctx.metric(key("lane_change_period_s"), lane_change_period(mc.trajectories, problem.dt))
    ctx.metric(key("mean_abs_accel"), mean_abs_accel(mc.trajectories))
    if s["censored"]:
        ctx.note(f"{key('mean_exit_s')}: {s['censored']} of {s['runs']} runs still in G at {max_steps} s "
                 "(censored); the mean counts them at the cap and is a lower bound")
    return mc


def dp_policy(problem, n: int, max_iter: int, progress: bool = False, **checkpoint):
    """Conventional DP (k = 1, Jacobi, V_0 = 0, eps = 0.01, as ``driving-dp``) on the grid n x n (x n_L) x 4 of the
    driving problem (with or without the lane-change limit, as ``problem``); ``checkpoint``: the solve's checkpoint
    keywords (:meth:`StudyRun.checkpoint_options`)."""
    from ..dp.stochastic import stochastic_value_iteration

    grid = driving.driving_grid(n, lane_limit=problem.n == 4)
    return stochastic_value_iteration(problem, grid, gain=1.0, eps=0.01, initial=0.0, sweep="jacobi",
                                      max_iter=max_iter, progress=progress, **checkpoint)


def step_metrics(ctx, controller, suffix: str = "") -> dict:
    """step_mean_ms, step_worst_ms and the fallback count of a tree controller's records."""
    tm = controller.timing()
    ctx.metric(f"step_mean_ms{suffix}", None if tm["mean_ms"] is None else round(tm["mean_ms"], 2))
    ctx.metric(f"step_worst_ms{suffix}", None if tm["worst_ms"] is None else round(tm["worst_ms"], 2))
    ctx.metric(f"fallbacks{suffix}", tm["fallbacks"])
    ctx.metric(f"steps_timed{suffix}", tm["steps"])
    return tm


def sumo_metrics(ctx, problem, controller, *, episodes: int, max_steps: int, suffix: str = "",
                 progress: bool = False):
    """``controller`` in SUMO traffic (:func:`dcoc.traffic.sumo_closed_loop`, seeds 1000, 1001, ...):
    sumo_mean_exit_s, its interval, censored, lane-change period, mean |a|, exit reasons, and for a tree SMPC the
    steps answered by a fallback in these episodes (a MILP cut by its time limit: the episodes then depend on the
    machine's load) (keys with ``suffix``)."""
    from ..traffic import sumo_closed_loop

    ep = sumo_closed_loop(problem, controller, episodes=episodes, seed=1000, max_steps=max_steps, progress=progress,
                          **ctx.checkpoint_options(f"sumo_episodes{suffix}"))
    ctx.metric(f"sumo_fallbacks{suffix}", ep.total_fallbacks)
    ctx.metric(f"sumo_mean_exit_s{suffix}", round(ep.mean, 2))
    ctx.metric(f"sumo_mean_exit_ci95_s{suffix}", [round(v, 2) for v in ep.ci95()])
    ctx.metric(f"sumo_censored{suffix}", int(ep.censored.sum()))
    ctx.metric(f"sumo_lane_change_period_s{suffix}", None if ep.lane_change_period is None
               else round(ep.lane_change_period, 2))
    ctx.metric(f"sumo_mean_abs_accel{suffix}", round(float(ep.mean_abs_accel.mean()), 3))
    ctx.metric(f"sumo_exit_reasons{suffix}", {r: ep.exit_reasons.count(r) for r in sorted(set(ep.exit_reasons))})
    ctx.settings.update(sumo_seed=1000, sumo_x0="the scene SUMO gives after 30 s of warm-up at 80 km/h")
    return ep


def policy_row(mc, ep, step_ms, dt: float = driving.DT) -> dict:
    """One row of the table of driving policies: model and SUMO exit time, lane changes per minute, mean |a|, the
    mean controller step time [ms]."""
    def per_min(period):
        return None if period is None else round(60.0 / period, 3)

    return {"model_mean_exit_s": round(float(mc.exit_times.mean()) * dt, 2),
            "model_lane_changes_per_min": per_min(lane_change_period(mc.trajectories, dt)),
            "model_mean_abs_accel": mean_abs_accel(mc.trajectories),
            "sumo_mean_exit_s": round(ep.mean, 2), "sumo_lane_changes_per_min": per_min(ep.lane_change_period),
            "sumo_mean_abs_accel": round(float(ep.mean_abs_accel.mean()), 3),
            "step_mean_ms": None if step_ms is None else round(float(step_ms), 3)}


def sample_figure(ctx, tr, title: str, name: str) -> None:
    ctx.figure(name, draw_driving_sample, states=tr.states, controls=tr.controls[:-1], exit_time=tr.exit_time,
               title=title)


def draw_driving_sample(d):
    from ._plot import mark_bounds, plt

    x = np.asarray(d["states"], dtype=float)
    u = np.asarray(d["controls"], dtype=float).reshape(-1, 2)
    t = np.arange(x.shape[0]) * driving.DT
    fig, ax = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
    ax[0, 0].plot(t, x[:, 0] / x[:, 2], lw=0.6, label="ego car")
    mark_bounds(ax[0, 0], [0.5], label="bound of G (0.5 s)")
    ax[0, 0].set_ylabel("T_g,c [s]")
    ax[0, 1].plot(t, x[:, 1] / x[:, 2], lw=0.6)
    ax[0, 1].set_ylabel("T_g,o [s]")
    ax[1, 0].plot(t, x[:, 2], lw=0.6, label="ego car")
    mark_bounds(ax[1, 0], (driving.V_MIN, driving.V_MAX), label="bounds of G")
    ax[1, 0].set_ylabel("v_m [m/s]")
    ax[1, 1].step(t[:-1], u[:, 1], where="post", lw=0.6)
    ax[1, 1].set_ylabel("l_m (1: change lane)")
    for a in (ax[0, 0], ax[1, 0]):
        a.legend(fontsize=8, loc="best")
    for a in ax[1]:
        a.set_xlabel("t [s]")
    fig.suptitle(f"{d['title']}: exit at {d['exit_time'] * driving.DT:.0f} s")
    fig.tight_layout()
    return fig
