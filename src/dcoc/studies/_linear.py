"""What the Chapter-3 studies share: the open-loop table (MILP-direct, MILP-iter, LP-direct, LP-iter) with worst
and median solve times over repeated solves, and the LP-based MPC with and without model reuse."""

from __future__ import annotations

import numpy as np

from ..mathprog.open_loop import lp_iter, milp_iter, solve_direct, zero_control_exit_time
from ..mpc import lp_mpc


def _timed(fn, repeats):
    times, res = [], None
    for _ in range(repeats):
        res = fn()
        times.append(res.wall_time)
    return res, float(np.max(times)), float(np.median(times))


def open_loop_table(ctx, model, x0, *, milp_N, lp_N, milp_alphas, alpha_lp_for_milp, lp_alphas, repeats,
                    time_limit, suffix=""):
    """Table 3.1 / 3.2 for ``model``; returns the MILP-iter result (for the figures)."""
    ctx.metric(f"zero_control_exit{suffix}", zero_control_exit_time(model, x0))
    rows = []
    for N in milp_N:
        r, worst, med = _timed(lambda: solve_direct(model, x0, N, "milp", time_limit=time_limit), repeats)
        ctx.metric(f"milp_direct_N{N}_exit{suffix}", r.exit_time)
        ctx.metric(f"milp_direct_N{N}_status{suffix}", r.status)
        rows.append((f"milp_direct_N{N}", worst, med))
    best = None
    for a in milp_alphas:
        r, worst, med = _timed(lambda: milp_iter(model, x0, a, alpha_lp=alpha_lp_for_milp, time_limit=time_limit),
                               repeats)
        ctx.metric(f"milp_iter_alpha{a}_exit{suffix}", r.exit_time)
        rows.append((f"milp_iter_alpha{a}", worst, med))
        if best is None:
            best = r
            ctx.metric(f"milp_iter_exit{suffix}", r.exit_time)
            ctx.metric(f"milp_iter_status{suffix}", r.status)
    for N in lp_N:
        r, worst, med = _timed(lambda: solve_direct(model, x0, N, "lp", time_limit=time_limit), repeats)
        ctx.metric(f"lp_direct_N{N}_exit{suffix}", r.exit_time)
        rows.append((f"lp_direct_N{N}", worst, med))
    for a in lp_alphas:
        r, worst, med = _timed(lambda: lp_iter(model, x0, a, time_limit=time_limit), repeats)
        ctx.metric(f"lp_iter_alpha{a}_exit{suffix}", r.exit_time)
        rows.append((f"lp_iter_alpha{a}", worst, med))
    for name, worst, med in rows:
        ctx.metric(f"{name}_worst_ms{suffix}", round(1e3 * worst, 2))
        ctx.metric(f"{name}_median_ms{suffix}", round(1e3 * med, 2))
    return best


def mpc_runs(ctx, model, x0, alpha, *, runs, suffix="", extra_alphas=(), rebuild=True):
    """Algorithm 3.3 with N_ub = inf and tau_lb,0 = tau(x0, {0}): exit time and per-step times, with model reuse
    (the default) and, where ``rebuild``, rebuilt LPs (``_rebuild``), each over ``runs`` repetitions (times pooled
    over all steps)."""
    out = {}
    for reuse, tag in ((True, ""), (False, "_rebuild"))[:2 if rebuild else 1]:
        steps, res = [], None
        for _ in range(runs):
            res = lp_mpc(model, x0, alpha, reuse=reuse)
            steps.append(res.step_times)
        st = np.concatenate(steps)
        ctx.metric(f"mpc_exit{tag}{suffix}", res.exit_time)
        ctx.metric(f"mpc_mean_step_ms{tag}{suffix}", round(1e3 * float(st.mean()), 3))
        ctx.metric(f"mpc_worst_step_ms{tag}{suffix}", round(1e3 * float(st.max()), 3))
        out[tag] = res
    for a in extra_alphas:
        ctx.metric(f"mpc_exit_alpha{a}{suffix}", lp_mpc(model, x0, a).exit_time)
    return out[""]
