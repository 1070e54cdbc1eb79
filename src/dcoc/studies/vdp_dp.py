"""Study ``vdp-dp``: van der Pol oscillator 1 by grid DP, Section 2.6.2.1: Table 2.1, Figure 2.6 (iterations
against k), Figure 2.7 (trajectory); the printed model (mu = 2 in (2.71)) and the variant mu = 1, each beside a
fine time-indexed DP of the same model."""

from __future__ import annotations

import numpy as np

from ..dp import VISettings, backward_induction, jacobi_gain_limit, value_iteration
from ..models.vdp import X0, vdp_fine_grid, vdp_grid, vdp_problem, vdp_time_varying
from ..simulation import delta_v_dis, simulate
from ._base import Study, StudyRun, register

Q0 = (10, 15, 20, 25, 30, 35)
REFERENCE = {f"exit_time_q{q}": v for q, v in zip(Q0, (52, 58, 59, 59, 59, 59))}
REFERENCE["iterations_k1.5_q25"] = 77
REFERENCE.update({f"exit_time_q{q}_mu1": None for q in Q0})
REFERENCE.update(optimum_fine_dp=None, optimum_fine_dp_mu1=None)
# quick: five gains, a coarser fine DP, no eigenvalue estimate of the gain limit (ARPACK, 30 s; its key None)
MODES = {"full": {"gains_q25": np.round(np.arange(0.2, 2.01, 0.05), 2).tolist(), "fine_grid_q": 400,
                  "gain_limit": True},
         "quick": {"gains_q25": [0.5, 1.0, 1.5, 1.9, 1.95], "fine_grid_q": 50, "gain_limit": False}}


VI = VISettings(initial=1.0, eps=0.1, max_iter=3000)  # Section 2.6.2.1: V0 = 1, stop at max |e| <= 0.1


def _solve(problem, q0, gain=1.0):
    return value_iteration(problem, vdp_grid(q0), VI, gain=gain)


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    gains = tuple(cfg["gains_q25"])
    fine_q = cfg["fine_grid_q"]
    horizon = 120
    ctx.settings.update(vi=VI.record(), interpolation="linear", x0=X0.tolist(), gains_q25=list(gains),
                        fine_grid=[fine_q, fine_q], fine_horizon=horizon)
    trajectories = {}
    curves = {}
    for mu, suffix in ((2.0, ""), (1.0, "_mu1")):
        problem = vdp_problem(mu)
        for q0 in Q0:
            res = _solve(problem, q0)
            traj = simulate(problem, res.policy(), X0, 2000)
            ctx.metric(f"exit_time_q{q0}{suffix}", traj.exit_time)
            ctx.metric(f"iterations_k1_q{q0}{suffix}", res.iterations)
            ctx.metric(f"tcomp_s_q{q0}{suffix}", round(res.wall_time, 3))
            if q0 == 25:
                trajectories[mu] = traj
                k_lim = jacobi_gain_limit(problem, res.grid, res.values)[0] if cfg["gain_limit"] else None
                ctx.metric(f"jacobi_gain_limit_linearized_q25{suffix}", None if k_lim is None else round(k_lim, 3))
                ctx.metric(f"delta_v_dis_q25{suffix}",
                           round(delta_v_dis(float(res.value_function()(X0)), traj.exit_time), 4))
        iters, statuses = [], []
        for k in gains:
            res = _solve(problem, 25, gain=k)
            iters.append(res.iterations if res.success else None)
            statuses.append(res.status)
        curves[mu] = iters
        ctx.metric(f"iterations_vs_gain_q25{suffix}", iters)
        ctx.metric(f"status_vs_gain_q25{suffix}", statuses)
        r15 = _solve(problem, 25, gain=1.5)
        ctx.metric(f"iterations_k1.5_q25{suffix}", r15.iterations if r15.success else None)
        ctx.metric(f"status_k1.5_q25{suffix}", r15.status)
        ok = [(n, k) for n, k in zip(iters, gains) if n is not None]
        ctx.metric(f"fastest_gain_q25{suffix}", min(ok)[1] if ok else None)
        ctx.metric(f"iterations_fastest_gain_q25{suffix}", min(ok)[0] if ok else None)
        fail = [k for n, k in zip(iters, gains) if n is None and k > 1]
        ctx.metric(f"first_nonconverging_gain_q25{suffix}", min(fail) if fail else None)
        optimum, value = fine_dp_optimum(mu, fine_q, horizon, ctx.progress)
        ctx.metric(f"optimum_fine_dp{suffix}", optimum)
        ctx.metric(f"value_fine_dp{suffix}", value)
    ctx.note("the printed model (mu = 2) cannot reach Table 2.1: its fine time-indexed optimum is "
             f"{ctx.metrics['optimum_fine_dp']} steps; with mu = 1 the optimum is {ctx.metrics['optimum_fine_dp_mu1']}")
    _figures(ctx, gains, curves, trajectories)


def fine_dp_optimum(mu: float, q: int, horizon: int = 120, progress: bool = False) -> tuple[int, float]:
    """The exit time from x0 of the time-indexed DP of the 2-D time-varying model on a q x q grid (backward
    induction over ``horizon`` steps), and its value at x0: the optimum no policy of this model can beat."""
    fine = backward_induction(vdp_time_varying(mu), vdp_fine_grid(q), horizon, progress=progress)
    ftraj = simulate(fine.problem, fine.policy(), X0[:2], horizon)
    return ftraj.exit_time, float(fine.value_function(0)(X0[:2]))


def _figures(ctx, gains, curves, trajectories):
    ctx.figure("figure_2_6", draw_figure_2_6, gains=gains, curves={f"{mu:g}": it for mu, it in curves.items()})
    ctx.figure("figure_2_7", draw_figure_2_7, runs={f"{mu:g}": {"states": tr.states, "t": tr.t,
                                                                 "controls": tr.controls[:-1, 0],
                                                                 "exit_time": tr.exit_time}
                                                   for mu, tr in trajectories.items()})


def draw_figure_2_6(d):
    from ._plot import plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for mu, it in d["curves"].items():
        ax.plot(d["gains"], np.asarray(it, dtype=float), "o-", label=f"mu = {mu}")
    ax.set_xlabel("gain k")
    ax.set_ylabel("iterations to max|e| <= 0.1")
    ax.set_title(d.get("title", "Figure 2.6 (DP, q0 = 25)"))
    ax.legend()
    return fig


def draw_figure_2_7(d):
    from ._plot import finish_phase_plane, plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(5, 6))
    for mu, tr in d["runs"].items():
        states = np.asarray(tr["states"], dtype=float)
        a1.plot(states[:, 0], states[:, 1], ".-", label=f"mu = {mu}, tau = {tr['exit_time']}")
        a2.step(tr["t"][:-1], tr["controls"], where="post", label=f"mu = {mu}")
    finish_phase_plane(a1, (1, 1), (3, 3), "r--")
    a2.set_xlabel("t [steps]")
    a2.set_ylabel("u")
    a2.legend(fontsize=8)
    a1.set_title(d.get("title", "Figure 2.7 (DP, q0 = 25)"))
    return fig


register(Study("vdp-dp", "2.6.2.1", "van der Pol oscillator 1, grid DP", REFERENCE, run, MODES))
