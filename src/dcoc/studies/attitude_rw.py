"""Study ``attitude-rw``: spacecraft attitude control with one, two and three reaction wheels under SRP torque,
Section 3.4.2.2 and Appendix D: NLP (3.17) by IPOPT (NLP-Discrete-Time), the LP-based MPC (Algorithm 3.3) on the
discrete-time nonlinear model (MPC-Discrete-Time) and on the continuous-time model with a zero-order hold
(MPC-Continuous-Time, exit found by events between the samples), MINLP (3.16) by Bonmin for one wheel; Figures
3.6-3.8.

Settings as printed: dt = 2 s, G (3.46), G~ (3.45) for the MPC, x0 (3.47), |u_i| <= 4 rad/s^2, N_ub = 200,
N_add = 25 (alpha), N_recover = 5, tau_lb,0 = 100, w = 0.005 (and 0.001 for three wheels). The nonlinear programs
take N and tau_lb from Algorithm 3.1 (alpha = 25) on the linear model (:func:`dcoc.mathprog.nlp_iter`).

Readings of the differences (measured): two wheels, NLP 115 against 122: NLP (3.17) is not convex and IPOPT's
local optimum depends on tau_lb (solved directly with N = tau_lb + 25: tau_lb = 100 gives 122, 110 gives 110, 115
gives 115, 120 gives 120, 125 is infeasible); ``nlp_iter`` starts at the LP-iter's exit time (115), as the end of
Section 3.2.2 describes, and lands there; for three wheels the same rule gives 220 (216 printed). Three wheels, MPC
146 / 155 (w = 0.005 / 0.001) against 209 / 213: with the linear model as its own plant the MPC already exits at
178 (w = 0.001; tau_lb,0 = 50 / 100 / 150 give 180 / 178 / 176) where Algorithm 3.1 reaches 194, so the LP's
answer depends on the path of tau_lb; on the nonlinear plant the runs end on the wheel-3 saturation row together
with the tightened theta row: (3.19) has one eps_t for all rows, so once eps_t > 0 is needed for theta the other
rows may take up to eps_t at no cost, and the wheel rows have no tightening margin. Which rows absorb it is decided
by the LP's degeneracy (HiGHS here, the Hybrid Toolbox's lpsol there); it is not tuned away.
"""

from __future__ import annotations

import time

import numpy as np

from ..mathprog.nonlinear import nlp_iter
from ..models.attitude_rw import ANGLE_LIMITS, WHEEL_LIMITS, attitude_rw_models
from ..mpc import lp_mpc
from ..sampled import sampled_plant
from ._base import Study, StudyRun, register

REFERENCE = {"nlp_exit_p1": 45, "mpc_dt_exit_p1": 45, "mpc_ct_exit_s_p1": 87.4, "nlp_solve_s_p1": 49.9,
             "nlp_exit_p2": 122, "mpc_dt_exit_p2": 117, "mpc_ct_exit_s_p2": 240, "nlp_solve_s_p2": 136,
             "nlp_exit_p3": 216, "mpc_dt_exit_p3": 209, "mpc_ct_exit_s_p3": 419.6, "mpc_dt_exit_p3_w0.001": 213,
             "mpc_ct_exit_s_p3_w0.001": 426.9, "nlp_solve_s_p3": 461, "minlp_exit_p1": None,
             "mpc_step_mean_s_p1": 0.01, "mpc_step_worst_s_p1": 0.08, "mpc_step_mean_s_p2": 0.05,
             "mpc_step_worst_s_p2": 0.22, "mpc_step_mean_s_p3_w0.001": 0.14, "mpc_step_worst_s_p3_w0.001": 1.12}

MPC = {"alpha_lp": 25, "N_ub": 200, "N_recover": 5, "tau_lb0": 100}
MODES = {"full": {"mpc_max_steps": 2000, "nlp_max_programs": 20, "minlp_time_limit_s": 600, "minlp_alpha": 25},
         "quick": {"mpc_max_steps": 12, "nlp_max_programs": 1, "minlp_time_limit_s": 60, "minlp_alpha": 5}}
ODE = {"method": "DOP853", "rtol": 1e-9, "atol": 1e-12}


def continuous_plant(sc, model):
    """MPC-Continuous-Time's plant: (3.41) with a zero-order hold over each dt (:data:`ODE`), exits found by
    events on the boundary of G."""
    return sampled_plant(lambda s, y, u: sc.rhs(y, u), sc.dt, sc.n, sc.p, G=model.membership_rows(),
                         in_G=model.in_G, **ODE)


def _mpc(sc, model, linear, weight, plant, max_steps):
    return lp_mpc(linear, sc.x0(), MPC["alpha_lp"], G_tight=sc.G(tightened=True), N_recover=MPC["N_recover"],
                  N_ub=MPC["N_ub"], tau_lb0=MPC["tau_lb0"], weight=weight, plant=plant.step,
                  plant_in_G=plant.in_G, max_steps=max_steps)


def _case(ctx: StudyRun, p: int, weights) -> dict:
    cfg = ctx.config
    sc, model, linear = attitude_rw_models(p)
    x0 = sc.x0()
    t = time.perf_counter()
    nlp = nlp_iter(model, x0, linear, MPC["alpha_lp"], max_programs=cfg["nlp_max_programs"])
    ctx.metric(f"nlp_exit_p{p}", nlp.exit_time)
    ctx.metric(f"nlp_solve_s_p{p}", time.perf_counter() - t)
    ctx.metric(f"nlp_status_p{p}", str(nlp.status))
    ctx.metric(f"nlp_programs_p{p}", [(h["N"], h["tau_lb"]) for h in nlp.history if h["program"] == "nlp"])
    out = {"sc": sc, "nlp": nlp, "nlp_states": model.trajectory(x0, nlp.controls[:nlp.exit_time])}
    continuous = continuous_plant(sc, model)
    for w in weights:
        sfx = f"_p{p}" if w == weights[0] else f"_p{p}_w{w}"
        dt_run = _mpc(sc, model, linear, w, model, cfg["mpc_max_steps"])
        ct_run = _mpc(sc, model, linear, w, continuous, cfg["mpc_max_steps"])
        ct_exit = continuous.exit_time(ct_run.states[-1], ct_run.exit_time)
        ctx.metric(f"mpc_dt_exit{sfx}", dt_run.exit_time)
        ctx.metric(f"mpc_ct_exit_s{sfx}", ct_exit)
        ctx.metric(f"mpc_dt_recovery_steps{sfx}", dt_run.recovery_steps)
        steps = np.concatenate([dt_run.step_times, ct_run.step_times])
        ctx.metric(f"mpc_step_mean_s{sfx}", float(np.mean(steps)))
        ctx.metric(f"mpc_step_worst_s{sfx}", float(np.max(steps)))
        out[w] = (dt_run, ct_run, ct_exit)
    return out


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    ctx.settings.update(dt_s=2.0, mpc=MPC, ode=ODE, G="(3.46)", G_tight="(3.45), angles / 1.004", x0="(3.47)",
                        u_max_rad_s2=4.0, nlp_solver="IPOPT (CasADi)", minlp_solver="Bonmin B-BB (CasADi)",
                        lp_solver="HiGHS", nlp_alpha=MPC["alpha_lp"], minlp_alpha=cfg["minlp_alpha"])
    cases = {}
    for p in (1, 2, 3):
        weights = (0.005, 0.001) if p == 3 else (0.005,)
        cases[p] = _case(ctx, p, weights)
    sc, model, linear = attitude_rw_models(1)
    minlp = nlp_iter(model, sc.x0(), linear, cfg["minlp_alpha"], kind="minlp", max_programs=cfg["nlp_max_programs"],
                     time_limit=cfg["minlp_time_limit_s"])
    ctx.metric("minlp_exit_p1", minlp.exit_time)
    ctx.metric("minlp_status_p1", str(minlp.status))
    ctx.metric("minlp_solve_s_p1", minlp.solve_time)
    if ctx.quick:
        ctx.note(f"quick mode: the NLP is solved once (no horizon growth) and the MPC runs are cut at "
                 f"{cfg['mpc_max_steps']} steps, so the exit times of two and three wheels are lower bounds")
    for p, fig in ((1, "figure_3_6"), (2, "figure_3_7"), (3, "figure_3_8")):
        _figure(ctx, fig, p, cases[p], 0.001 if p == 3 else 0.005)


def _figure(ctx, name, p, case, w):
    dt_run, ct_run, ct_exit = case[w]
    nlp = case["nlp"]
    ctx.figure(name, draw_attitude_figure, p=p, weight=w, dt=2.0, nlp_states=case["nlp_states"],
               nlp_controls=nlp.controls[:nlp.exit_time], nlp_exit=nlp.exit_time, mpc_dt_states=dt_run.states,
               mpc_dt_controls=dt_run.controls[:-1], mpc_dt_exit=dt_run.exit_time, mpc_ct_states=ct_run.states,
               mpc_ct_exit_s=ct_exit, angle_limits=ANGLE_LIMITS, wheel_limits=WHEEL_LIMITS)


def draw_attitude_figure(d):
    from ._plot import mark_bounds, plt

    p, dt = int(d["p"]), float(d["dt"])
    runs = [("NLP-Discrete-Time", d["nlp_states"], d["nlp_controls"], "b", f"tau = {d['nlp_exit']}"),
            ("MPC-Discrete-Time", d["mpc_dt_states"], d["mpc_dt_controls"], "r--", f"tau = {d['mpc_dt_exit']}"),
            ("MPC-Continuous-Time", d["mpc_ct_states"], None, "g:", f"{d['mpc_ct_exit_s']:.1f} s")]
    fig, ax = plt.subplots(3 + 2 * p, 1, figsize=(6.5, 2.0 * (3 + 2 * p)), sharex=True)
    labels = ["phi [rad]", "theta [rad]", "psi [rad]"] + [f"nu_{i + 1} [rad/s]" for i in range(p)] + \
        [f"u_{i + 1} [rad/s^2]" for i in range(p)]
    for name, states, controls, style, tag in runs:
        X = np.asarray(states, dtype=float)
        tm = np.arange(len(X)) * dt / 60.0
        if controls is None:  # the continuous run ends on the boundary, at its exit event
            tm[-1] = min(tm[-1], float(d["mpc_ct_exit_s"]) / 60.0)
        for i in range(3):
            ax[i].plot(tm, X[:, i], style, label=f"{name} ({tag})" if i == 0 else None)
        for i in range(p):
            ax[3 + i].plot(tm, X[:, 6 + i], style)
        if controls is not None:
            U = np.asarray(controls, dtype=float).reshape(-1, p)
            for i in range(p):
                ax[3 + p + i].step(np.arange(len(U)) * dt / 60.0, U[:, i], style, where="post")
    for i, a in enumerate(ax):
        a.set_ylabel(labels[i], fontsize=8)
    for i in range(3):
        mark_bounds(ax[i], (-d["angle_limits"][i], d["angle_limits"][i]), label="bounds of G" if i == 0 else
                    "_nolegend_", color="0.6", ls="--")
    for i in range(p):
        mark_bounds(ax[3 + i], d["wheel_limits"], label="_nolegend_", color="0.6", ls="--")
    ax[0].legend(fontsize=7)
    ax[-1].set_xlabel("time [min]")
    ax[0].set_title(f"attitude control, {p} wheel(s), w = {d['weight']}")
    return fig


register(Study("attitude-rw", "3.4.2.2", "spacecraft attitude, 1-3 reaction wheels, SRP: NLP, MINLP, LP-MPC",
               REFERENCE, run, MODES))
