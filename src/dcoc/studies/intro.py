"""Study ``intro``: example (1.1) of Section 1.1, optimal exit time 17 from (-3, 1), Figure 1.1."""

from __future__ import annotations

import numpy as np

from ..dp import value_iteration
from ..mathprog import milp_iter
from ..models.intro import X0, intro_grid, intro_linear_model, intro_problem
from ..simulation import exit_time, simulate
from ._base import Study, StudyRun, register


def run(ctx: StudyRun) -> None:
    problem, grid = intro_problem(), intro_grid()
    res = value_iteration(problem, grid, initial=0.0, eps=1e-9, max_iter=1000)
    traj = simulate(problem, res.policy(), X0, 1000)
    ctx.metric("exit_time_optimal", traj.exit_time)
    ctx.metric("value_at_x0", float(res.value_function()(X0)))
    ctx.metric("vi_iterations", res.iterations)
    bang = np.r_[np.zeros(6), np.ones(12)]
    ctx.metric("exit_time_bang_sequence", exit_time(problem, bang[:, None], X0))
    ctx.settings.update(grid=list(grid.shape), controls=len(problem.U), solver=res.settings)
    ctx.note("grid DP is exact here: every successor of a grid point is a grid point")
    milp = milp_iter(intro_linear_model(), X0, 5, alpha_lp=5)
    ctx.metric("exit_time_milp", milp.exit_time)
    ctx.metric("milp_status", milp.status)
    ctx.settings.update(milp="Algorithm 3.2, alpha_MILP = alpha_LP = 5, u in [0, 1] continuous")

    x = X0.copy()
    pts = [x]
    for u in bang:
        x = problem.step(x[None], np.array([[u]]))[0]
        pts.append(x)
        if not problem.in_G(x):
            break
    ctx.figure("figure_1_1", draw_figure_1_1, bang_states=np.array(pts), dp_states=traj.states,
               exit_time=traj.exit_time)


def draw_figure_1_1(d):
    from ._plot import plt

    pts, dp = np.asarray(d["bang_states"], dtype=float), np.asarray(d["dp_states"], dtype=float)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(pts[:, 0], pts[:, 1], "k.-", label="u = 0, ..., 0, 1, ..., 1")
    ax.plot(dp[:, 0], dp[:, 1], "bo--", mfc="none", ms=7, label="greedy DP policy")
    ax.plot([-3, 3, 3, -3, -3], [0, 0, 1, 1, 0], "r--", label="G")
    ax.set_xlabel("r1")
    ax.set_ylabel("r2")
    ax.legend(fontsize=8)
    ax.set_title(f"Example (1.1): exit time {d['exit_time']}")
    return fig


register(Study("intro", "1.1", "example (1.1)", {"exit_time_optimal": 17, "exit_time_milp": 17}, run))
