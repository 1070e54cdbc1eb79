"""Study ``lq-orbit``: LQ control with a previewed disturbance, the orbital maneuver of Section 6.4.

Linear-model results (Section 6.4.2, Figures 6.1-6.2): the closed-form piecewise-linear solution against the
numerical TPBVP with the actual d (the relative control error u_rel(t) at dt = 100 s, e_avrg (6.42) against dt
with its quadratic fit and the bound of Theorem 6.1, the timings against dt). Nonlinear-model results (Section
6.4.3, Tables 6.1-6.2, Figures 6.3-6.5): the MPC with first-order hold on (6.41), for d~ piecewise linear,
piecewise constant and d~ = 0. The epoch and the space weather are not printed; see :mod:`dcoc.models.orbit`.
dt = 100 s means T / round(T / 100): the sampling must divide the horizon T (one orbital period).
"""

from __future__ import annotations

import time

import numpy as np

from ..closed_loop import run_closed_loop
from ..lq import (LQProblem, average_error, error_bound_log10, max_second_derivative, preview_matrices,
                  solve_lq_preview, solve_tpbvp_numeric)
from ..models.orbit import EPOCH, Atmosphere, CircularOrbit, OrbitModel, SpaceWeather
from ..mpc.lq_preview import LQPreviewMPC, first_order_hold_cost
from ..sampled import sampled_plant
from ._base import Study, StudyRun, register

REFERENCE = {"urel_max_case1": 0.008, "J_pwlin_case1": 0.16, "J_pwconst_case1": 4.26, "J_nodist_case1": 2246,
             "J_pwlin_case2": 0.42, "J_pwconst_case2": 2.28, "J_nodist_case2": 921.1,
             "mpc_step_worst_ms_case1": 1.5, "mpc_step_worst_ms_case2": 1.8, "tpbvp_numeric_s_case1": 7.8,
             "tpbvp_numeric_s_case2": 9.3}

# the two cases of Section 6.4.1: target orbit (altitude km, inclination deg, RAAN deg), x0 in km and km/s
CASES = {1: dict(orbit=(250.0, 30.0, 50.0), x0=[20.0, 20.0, 0.0, 0.0, 0.0, 0.0]),
         2: dict(orbit=(1000.0, -50.0, 0.0), x0=[-100.0, 60.0, 40.0, -0.08, 0.01, 0.04])}
R_WEIGHT = np.diag([10.0, 10.0, 10.0])
S_WEIGHT = np.diag([1e6, 10.0, 1e6, 1e6, 1e6, 1e6])
MPC_DT = 100.0
CONTROLLERS = (("pwlin", "linear", True), ("pwconst", "constant", True), ("nodist", "linear", False))

# quick: three sampling periods, a looser plant tolerance, no sensitivity runs (12 closed loops of the plant)
MODES = {"full": {"dts": [10.0, 20.0, 50.0, 100.0, 200.0, 300.0, 500.0], "timing_repeats": 5,
                  "plant_rtol": 1e-11, "plant_atol": 1e-10, "sensitivity": True},
         "quick": {"dts": [50.0, 100.0, 200.0], "timing_repeats": 1, "plant_rtol": 1e-9, "plant_atol": 1e-9,
                   "sensitivity": False}}


def case_problem(case: int):
    """The target orbit, the nonlinear model (6.41) and the LQ problem on the CW model of one case."""
    orbit = CircularOrbit(*CASES[case]["orbit"])
    model = OrbitModel(orbit)
    A, B = model.cw_matrices()
    return orbit, model, LQProblem(A, B, np.zeros((6, 6)), R_WEIGHT, S_WEIGHT)


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    w = SpaceWeather()
    ctx.settings.update(epoch_utc=EPOCH, f107=w.f107, f107a=w.f107a, ap=w.ap, msis="NRLMSISE-00 (pymsis version 0)",
                        ballistic_kg_m2=20.0, mass_kg=250.0, R=np.diag(R_WEIGHT).tolist(), S=np.diag(S_WEIGHT).tolist(),
                        units="km, s", tpbvp_numeric="linear shooting, DOP853 rtol 1e-10 atol 1e-12",
                        plant=f"solve_ivp DOP853 rtol {cfg['plant_rtol']} atol {cfg['plant_atol']} (ECI)")
    fig61, fig62, mpc_fig = {}, {}, {}
    for case in CASES:
        orbit, model, problem = case_problem(case)
        x0 = np.array(CASES[case]["x0"])
        T = orbit.period
        ctx.metric(f"period_h_case{case}", T / 3600.0)
        fig61[case] = _linear_results(ctx, case, model, problem, x0, T, cfg)
        fig62[case] = fig61[case].pop("timings")
        mpc_fig[case] = _mpc_results(ctx, case, orbit, model, problem, x0, T, cfg)
    ctx.note("epoch 2016-01-01 00:00 UTC, F10.7 = F10.7a = 150 sfu, Ap = 4 (not printed in Chapter 6); the "
             "target orbit crosses its ascending node at t = 0")
    ctx.note("dt = 100 s is T / round(T / 100) = %.2f s (case 1) and %.2f s (case 2): the sampling divides T"
             % tuple(ctx.metrics[f"dt_mpc_s_case{c}"] for c in CASES))
    ctx.figure("figure_6_1", draw_figure_6_1, cases=fig61)
    ctx.figure("figure_6_2", draw_figure_6_2, cases=fig62)
    ctx.figure("figure_6_3_to_6_5", draw_figure_6_3_to_6_5, cases=mpc_fig)


def _linear_results(ctx, case, model, problem, x0, T, cfg) -> dict:
    """u_rel at dt = 100 s, e_avrg and the bound against dt, and the timings against dt (Figures 6.1, 6.2)."""
    d = model.disturbance
    sfx = f"_case{case}"
    dts, eav, bounds, timings = [], [], [], {"build": [], "solve": [], "trajectory": [], "numeric": []}
    d2 = max_second_derivative(d, T, h=10.0)
    ctx.metric(f"d2_max{sfx}", d2)
    urel = None
    for dt in cfg["dts"]:
        best = None
        for _ in range(cfg["timing_repeats"]):  # the fastest of the repeats: the machine is shared
            M = preview_matrices(problem, T, dt)
            res = solve_lq_preview(problem, x0, T, model.disturbance(M.t), matrices=M)
            best = (M.build_time, res.solve_time, res.trajectory_time) if best is None else \
                tuple(min(a, b) for a, b in zip(best, (M.build_time, res.solve_time, res.trajectory_time)))
        tic = time.perf_counter()
        exact = solve_tpbvp_numeric(problem, x0, T, d, t_eval=M.t)
        numeric = time.perf_counter() - tic
        for k, v in zip(("build", "solve", "trajectory", "numeric"), (*best, numeric)):
            timings[k].append(v)
        dts.append(M.dt)
        eav.append(average_error(exact, res))
        bounds.append(float(error_bound_log10(problem, T, M.dt, d2, T)[0]))
        if dt == MPC_DT:
            urel = np.linalg.norm(exact.u - res.u, axis=1) / np.linalg.norm(exact.u, axis=1)
            ctx.metric(f"urel_max{sfx}", float(urel.max()))
            ctx.metric(f"urel_below_0.1pct_fraction{sfx}", float(np.mean(urel < 1e-3)))
            ctx.metric(f"tpbvp_numeric_s{sfx}", numeric)
            ctx.metric(f"closed_form_total_ms{sfx}", 1e3 * sum(best))
            ctx.metric(f"closed_form_build_ms{sfx}", 1e3 * best[0])
            ctx.metric(f"closed_form_method{sfx}", M.method)
            ctx.metric(f"J_linear_pwlin{sfx}", res.J)
            ctx.metric(f"J_linear_exact{sfx}", exact.J)
            urel_t = res.t
    dts, eav = np.array(dts), np.array(eav)
    c = float(np.sum(eav * dts**2) / np.sum(dts**4))  # least squares e = c dt^2
    slope = float(np.polyfit(np.log(dts), np.log(eav), 1)[0])
    ctx.metric(f"eavrg_dt100{sfx}", float(eav[np.argmin(abs(dts - MPC_DT))]))
    ctx.metric(f"eavrg_quadratic_coeff{sfx}", c)
    ctx.metric(f"eavrg_loglog_slope{sfx}", slope)
    ctx.metric(f"error_bound_log10_dt100{sfx}", bounds[int(np.argmin(abs(dts - MPC_DT)))])
    return dict(t=urel_t, urel=urel, dt=dts, eavrg=eav, quadratic_coeff=c, bound_log10=bounds,
                timings=dict(dt=dts, **timings))


def sampled_orbit_plant(orbit, model, dt, cfg, method="DOP853", rtol=None, atol=None):
    """(6.41) integrated in ECI over each sampling interval, seen by the controller in Hill's frame."""
    return sampled_plant(model.rhs, dt, 6, 3, hold="linear",
                         encode=lambda t, x: np.concatenate(orbit.from_hill(t, x)),
                         decode=lambda t, y: orbit.to_hill(t, y[:3], y[3:]), method=method,
                         rtol=cfg["plant_rtol"] if rtol is None else rtol,
                         atol=cfg["plant_atol"] if atol is None else atol)


def _mpc_run(problem, plant, x0, T, D, matrices):
    """One closed loop of the MPC from x0 (Hill's frame); returns the run and its J (6.2)."""
    ctrl = LQPreviewMPC(problem, T, D, matrices=matrices)
    _, _, _, trajs, _ = run_closed_loop(plant, ctrl, x0[None], max_steps=ctrl.steps, time_steps=True)
    return trajs[0], first_order_hold_cost(problem, trajs[0], ctrl.dt)


def _mpc_results(ctx, case, orbit, model, problem, x0, T, cfg) -> dict:
    """The MPC of Section 6.4.3 on (6.41) for the three controllers (Tables 6.1 / 6.2)."""
    sfx = f"_case{case}"
    mats = {a: preview_matrices(problem, T, MPC_DT, approximation=a) for a in ("linear", "constant")}
    dt = mats["linear"].dt
    ctx.metric(f"dt_mpc_s{sfx}", dt)
    D = model.disturbance(mats["linear"].t)
    plant = sampled_orbit_plant(orbit, model, dt, cfg)
    out = {}
    for name, approx, with_d in CONTROLLERS:
        tr, J = _mpc_run(problem, plant, x0, T, D if with_d else None, mats[approx])
        key = f"{name}{sfx}"
        ctx.metric(f"J_{key}", J)
        for i, s in enumerate(("rx", "ry", "rz", "vx", "vy", "vz")):
            ctx.metric(f"{s}_T_m_{key}" if i < 3 else f"{s}_T_m_per_s_{key}", 1e3 * float(tr.states[-1, i]))
        if name == "pwlin":
            ctx.metric(f"mpc_step_worst_ms{sfx}", 1e3 * tr.max_step_time)
            ctx.metric(f"mpc_step_mean_ms{sfx}", 1e3 * tr.mean_step_time)
            out = dict(t=tr.t * dt, states=tr.states, controls=tr.controls[:-1, :3])
    if case == 1 and cfg["sensitivity"]:
        _sensitivity(ctx, orbit, problem, x0, T, mats, cfg)
    return out


def _sensitivity(ctx, orbit, problem, x0, T, mats, cfg) -> None:
    """What the unprinted inputs and the plant's integrator do to J (case 1, all three controllers): other space
    weather, another epoch, and scipy's RK45 at MATLAB ode45's default tolerances (rtol 1e-3, atol 1e-6)."""
    variants = {"f107_70": (SpaceWeather(70.0, 70.0, 4.0), EPOCH, None),
                "f107_250_ap_50": (SpaceWeather(250.0, 250.0, 50.0), EPOCH, None),
                "epoch_2016_07_01": (SpaceWeather(), "2016-07-01T06:00:00", None),
                "rk45_ode45_defaults": (SpaceWeather(), EPOCH, ("RK45", 1e-3, 1e-6))}
    for tag, (weather, epoch, integ) in variants.items():
        model = OrbitModel(orbit, Atmosphere(epoch, weather))
        D = model.disturbance(mats["linear"].t)
        plant = sampled_orbit_plant(orbit, model, mats["linear"].dt, cfg, *(integ or ("DOP853",)))
        for name, approx, with_d in CONTROLLERS:
            _, J = _mpc_run(problem, plant, x0, T, D if with_d else None, mats[approx])
            ctx.metric(f"J_{name}_case1_{tag}", J)


def draw_figure_6_1(d):
    from ._plot import plt

    fig, ax = plt.subplots(2, 1, figsize=(6, 6))
    for case, c in d["cases"].items():
        ax[0].semilogy(np.asarray(c["t"]) / 60, np.maximum(np.asarray(c["urel"], dtype=float), 1e-12),
                       label=f"case {case}")
        dt, e = np.asarray(c["dt"]), np.asarray(c["eavrg"])
        ax[1].loglog(dt, e, "o", label=f"case {case}: e_avrg")
        ax[1].loglog(dt, c["quadratic_coeff"] * dt**2, "--", label=f"case {case}: c dt^2")
    ax[0].axhline(1e-3, color="k", lw=0.5, label="1e-3")
    ax[0].set_title("Figure 6.1 (closed form against the numerical TPBVP)")
    ax[0].set_xlabel("t (min)")
    ax[0].set_ylabel("u_rel (dt = 100 s)")
    ax[1].set_xlabel("dt (s)")
    ax[1].set_ylabel("e_avrg (6.42)")
    for a in ax:
        a.legend(fontsize=8)
    fig.tight_layout()
    return fig


def draw_figure_6_2(d):
    from ._plot import plt

    fig, ax = plt.subplots(3, 1, figsize=(6, 7), sharex=True)
    for case, c in d["cases"].items():
        dt = np.asarray(c["dt"])
        for a, k in zip(ax, ("build", "solve", "trajectory")):
            a.semilogy(dt, 1e3 * np.asarray(c[k]), "o-", label=f"case {case}")
        ax[0].semilogy(dt, 1e3 * np.asarray(c["numeric"]), "x:", label=f"case {case}: numerical TPBVP")
    for a, k in zip(ax, ("build matrices (ms)", "solve TPBVP (ms)", "x and u at all t_k (ms)")):
        a.set_ylabel(k)
        a.legend(fontsize=7)
    ax[-1].set_xlabel("dt (s)")
    ax[0].set_title("Figure 6.2 (computation times against dt)")
    fig.tight_layout()
    return fig


def draw_figure_6_3_to_6_5(d):
    from ._plot import plt

    fig, ax = plt.subplots(3, 2, figsize=(9, 7), sharex="col")
    for j, (case, c) in enumerate(d["cases"].items()):
        t = np.asarray(c["t"]) / 3600
        X, U = np.asarray(c["states"], dtype=float), np.asarray(c["controls"], dtype=float)
        for i, s in enumerate("xyz"):
            ax[0, j].plot(t[:-1], 1e6 * U[:, i], label=f"u_{s}")
            ax[1, j].plot(t, X[:, i], label=f"r_{s}")
            ax[2, j].plot(t, 1e3 * X[:, 3 + i], label=f"v_{s}")
        ax[0, j].set_title(f"case {case}, MPC with d~ piecewise linear")
        ax[0, j].set_ylabel("u (mm/s^2)")
        ax[1, j].set_ylabel("r (km)")
        ax[2, j].set_ylabel("v (m/s)")
        ax[2, j].set_xlabel("t (h)")
        for a in ax[:, j]:
            a.legend(fontsize=7)
    fig.tight_layout()
    return fig


register(Study("lq-orbit", "6.4", "LQ control with previewed disturbance: orbital maneuver", REFERENCE, run,
               modes=MODES))
