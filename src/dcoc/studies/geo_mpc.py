"""Study ``geo-mpc``: GEO station keeping with continuous and on/off thrust, Section 3.4.2.1: NLP (3.17) by IPOPT
on the 7-state nonlinear model (NLP-Discrete-Time), the LP-based MPC (Algorithm 3.3) on the discrete-time model
(MPC-Discrete-Time), on the continuous-time model with a zero-order hold (MPC-Continuous-Time) and with on/off
thrusters by impulse equivalence (3.39)-(3.40); the long on/off runs (85 days from x0 = 0 with 10 m/s, one year,
the +-0.05 deg window), and a quadratic-cost MPC (do-mpc) for the Delta v of one year beside ours; Figures 3.4
and 3.5.

Settings as printed: dt = 500 s, m = 4000 kg, F_th = 0.1 N, G (3.28), G~ (3.29), U (3.30)/(3.31), x0 (3.38),
Delta v_max = 1 m/s, N_ub = 600, alpha_LP = 30, N_recover = 5, tau_lb,0 = 300, w = 0.005. The NLP takes N and
tau_lb from Algorithm 3.1 (alpha = 30, same w) on the linear model (:func:`dcoc.mathprog.nlp_iter`).

Reading of "one_year_dv_ms": the on/off MPC is run for 365 days in the +-0.01 deg window with the printed budget
Delta v_max = 51.7 m/s (``one_year_fuel_ms``); the key is the Delta v it has used when the year ends (or when it
leaves G first: ``one_year_days_simulated``, whose target is the printed "one year", 365 days). The
quadratic-cost MPC does not know the budget; it runs the year with fuel that does not run out
(``quadratic_fuel_ms``) and its key is the Delta v it used.

Measured (2-core machine, the parts run side by side with ``--set 'parts=[...]'``): the quadratic-cost MPC of
:data:`QUADRATIC` keeps the +-0.01 deg window for the whole year but uses 235.2 m/s, against the LP-MPC's 52.1 m/s
(with fuel that never binds) and the 61 m/s the dissertation quotes from its reference [80]. Its weights (equal at
the window's edge and at full thrust) are not tuned for fuel; [80]'s are not printed, so the comparison shows this
tuning, not the best a quadratic cost can do. The on/off run from x0 = 0 with 10 m/s leaves G after 84.91 days (85
printed); Figure 3.5 shows it spend its fuel by day 81 and drift out. With the printed 51.7 m/s the budget is
spent by day 360.3 of the +-0.01 deg year (its recorded Delta v reaches 51.7 at step 62,257) and the satellite
leaves G after 363.52 days; in the +-0.05 deg window after 407.26 days (420 printed). Both runs spend the fuel
1-3 % sooner than the dissertation's, alike in both windows; the perturbations depend on the epoch, which is not
printed (:attr:`GeoStation.epoch`), and the Sun's and Moon's pull across the orbit plane, which drives most of
the Delta v, varies with it; an epoch sweep was not run. In both runs the last step, in the recovery LP (3.20) with
no fuel left, thrusts and so leaves G through Delta v a few steps (under 0.02 days) before the position would.
"""

from __future__ import annotations

import time

import numpy as np

from ..mathprog.nonlinear import nlp_iter
from ..models.geo_station import R_MAX, X0_CONTINUOUS, GeoStation, geo_station_models
from ..mpc import lp_mpc
from ..sampled import sampled_plant
from ._base import Study, StudyRun, register

DAY = 86400.0
REFERENCE = {"nlp_exit_steps": 415, "mpc_dt_exit_steps": 415, "mpc_ct_exit_days": 2.92, "nlp_solve_s": 3180,
             "mpc_step_mean_s": 1.4, "mpc_step_worst_s": 16, "onoff_ct_exit_days": 2.92,
             "onoff_x0_zero_10ms_exit_days": 85, "onoff_step_mean_s": 11.2, "onoff_step_worst_s": 63.3,
             "one_year_dv_ms": 51.7, "one_year_days_simulated": 365, "window_0.05deg_exit_days": 420,
             "quadratic_mpc_one_year_dv_ms": 61}
# the quadratic-cost baseline (do-mpc): Q on the position scaled by the window, R on the thrust scaled by F_th, equal
# weight at the edge of the window and at full thrust; 48 steps (6.7 h) of horizon; G soft
QUADRATIC = {"horizon": 48, "q_position": "1 / r_max^2", "r_thrust": "1 / F_th^2", "soft_penalty": 1e4}
# lp_time_limit_s / reuse_time_limit_s: HiGHS's limits on each fresh (or cold) LP and on each warm-started solve
# of the kept one (not printed): the kept model of LP (3.19) stalled for more than 20 minutes at step 45 of
# MPC-Continuous-Time (highspy 1.16.1; the same LP solves in seconds on a fresh model, which the controller then
# builds), and at every few steps of the one-year run once all fuel was spent. A warm-started solve takes 0.02-0.1 s
# here (three LPs a step: 0.07-0.1 s a step with four jobs on the two cores), a fresh one up to seconds (the first
# step's ten up to 191 s together, with five jobs on two cores); the limits are wall-clock time, so they stay far
# above that (a warm solve cut short costs a fresh solve, which gives the same optimum), and an LP past 300 s could
# not serve the 500-s sampling period anyway
MPC = {"alpha_lp": 30, "N_ub": 600, "N_recover": 5, "tau_lb0": 300, "weight": 0.005, "lp_time_limit_s": 300.0,
       "reuse_time_limit_s": 3.0}
ODE = {"method": "DOP853", "rtol": 1e-9, "atol": 1e-9}
# the study's parts, each a set of keys; ``dcoc run geo-mpc --set 'parts=["one_year"]'`` runs some of them alone
PARTS = ("continuous", "onoff_x0_zero", "one_year", "window_0.05deg", "quadratic")
MODES = {"full": {"short_max_steps": 3000, "long_max_days": 450.0, "one_year_fuel_ms": 51.7,
                  "quadratic_fuel_ms": 500.0},
         "quick": {"short_max_steps": 6, "long_max_days": 0.05, "one_year_fuel_ms": 51.7,
                   "quadratic_fuel_ms": 500.0}}


def station_plant(station, model, hold, horizon_s):
    """The continuous-time plant (3.23) over ``horizon_s`` seconds with ``hold`` "zero" (MPC-Continuous-Time) or
    "pulse" (on/off thrusters, (3.39)-(3.40)); exits found by events on the boundary of G."""
    theta = station.parameter_function(horizon_s)
    return sampled_plant(lambda t, y, u: station.rhs(y, u, theta(t)), station.dt, 7, 3, G=model.membership_rows(),
                         in_G=model.in_G, hold=hold, pulse_level=station.thrust if hold == "pulse" else None, **ODE)


def _mpc(station, linear, x0, plant, max_steps, progress=False, **checkpoint):
    return lp_mpc(linear, x0, MPC["alpha_lp"], G_tight=station.G(tightened=True), N_recover=MPC["N_recover"],
                  N_ub=MPC["N_ub"], tau_lb0=MPC["tau_lb0"], weight=MPC["weight"], plant=plant.step,
                  plant_in_G=plant.in_G, max_steps=max_steps, progress=progress, time_limit=MPC["lp_time_limit_s"],
                  reuse_time_limit=MPC["reuse_time_limit_s"], **checkpoint)


def _lp_counts(ctx, prefix, run) -> None:
    """How often the kept HiGHS model of LP (3.19) failed (solved again on a fresh model) and how often the fresh
    one failed too (the recovery LP (3.20) gave the control) in one MPC run."""
    ctx.metric(f"{prefix}_lp_fallbacks", int(run.reuse_fallbacks))
    ctx.metric(f"{prefix}_lp_failures", len(run.lp_failures))


def _closed_loop(ctx, station, x0, hold, max_steps, name):
    """(MPC result, exit time in days, plant) of one MPC run on the continuous-time plant."""
    horizon = max_steps + MPC["N_ub"] + MPC["alpha_lp"] + 2
    model, linear = geo_station_models(station, horizon)
    plant = station_plant(station, model, hold, horizon * station.dt)
    run = _mpc(station, linear, x0, plant, max_steps, progress=ctx.progress and max_steps > 1000,
               **ctx.checkpoint_options(f"closed_loop_{name}"))
    return run, plant.exit_time(run.states[-1], run.exit_time) / DAY, plant


def _quadratic_year(ctx, station, steps):
    """The do-mpc quadratic-cost MPC of :data:`QUADRATIC` on the same on/off continuous-time plant from x0 = 0."""
    from ..closed_loop import run_closed_loop
    from ..mpc.quadratic import QuadraticMPCController

    horizon = steps + QUADRATIC["horizon"] + 2
    model, _ = geo_station_models(station, horizon)
    plant = station_plant(station, model, "pulse", horizon * station.dt)
    Q = np.diag([1.0 / station.r_max ** 2] * 3 + [0.0] * 4)
    R = np.eye(3) / station.thrust ** 2
    ctl = QuadraticMPCController(model, Q, R, QUADRATIC["horizon"], soft_penalty=QUADRATIC["soft_penalty"],
                                 dt=station.dt)
    *_, runs, _ = run_closed_loop(plant, ctl, np.zeros((1, 7)), max_steps=steps, time_steps=True,
                                  progress=ctx.progress and steps > 1000, desc="quadratic MPC",
                                  **ctx.checkpoint_options("closed_loop_quadratic"))
    return runs[0]


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    ctx.settings.update(dt_s=500.0, mass_kg=4000.0, thrust_N=0.1, mpc=MPC, ode=ODE, x0="(3.38)",
                        dv_max_ms=1.0, G="(3.28)", G_tight="(3.29)", nlp_solver="IPOPT (CasADi)",
                        lp_solver="HiGHS", epoch_utc=GeoStation().epoch, quadratic_mpc=QUADRATIC)
    station = GeoStation(dv_max=1.0)
    steps = cfg["short_max_steps"]
    long_steps = int(np.ceil(cfg["long_max_days"] * DAY / station.dt))
    year_steps = min(long_steps, int(round(365 * DAY / station.dt)))
    # each part kept by --checkpoint once it has finished, taken from there by --resume
    ctx.part("continuous", _continuous, ctx, station, steps)
    ctx.part("onoff_x0_zero", _onoff_x0_zero, ctx, long_steps)
    ctx.part("one_year", _one_year, ctx, cfg["one_year_fuel_ms"], year_steps)
    ctx.part("window_0.05deg", _wide_window, ctx, long_steps)
    ctx.part("quadratic", _quadratic_part, ctx, cfg["quadratic_fuel_ms"], year_steps)
    days = ctx.metrics.get("one_year_days_simulated")
    if not ctx.quick and days is not None and days < 365:
        ctx.note(f"one_year_dv_ms: the run left G after {days:.2f} days, before the year ended, with "
                 f"{ctx.metrics['one_year_dv_ms']:.2f} of the {cfg['one_year_fuel_ms']} m/s spent: the budget did "
                 f"not last the year here")
    if ctx.quick:
        ctx.note(f"quick mode: the MPC runs stop after {steps} steps and the long on/off runs after "
                 f"{long_steps} steps, so their exit times and Delta v are of those short runs")


def _onoff_x0_zero(ctx, long_steps):
    """On/off thrust from x0 = 0 with Delta v_max = 10 m/s (85 days printed); Figure 3.5."""
    station = GeoStation(dv_max=10.0)
    zero, zero_days, _ = _closed_loop(ctx, station, np.zeros(7), "pulse", long_steps, "onoff_x0_zero")
    ctx.metric("onoff_x0_zero_10ms_exit_days", zero_days)
    ctx.metric("onoff_x0_zero_10ms_censored", bool(zero.censored))
    ctx.metric("onoff_step_mean_s", float(np.mean(zero.step_times)))
    ctx.metric("onoff_step_worst_s", float(np.max(zero.step_times)))
    _lp_counts(ctx, "onoff_x0_zero", zero)
    ctx.figure("figure_3_5", draw_figure_3_5, dt=station.dt, r_max=R_MAX, dv_max=10.0, states=zero.states,
               controls=zero.controls[:len(zero.states) - 1], exit_days=zero_days)


def _one_year(ctx, fuel_ms, year_steps):
    """The year inside +-0.01 deg from x0 = 0 with the printed budget (one_year_dv_ms: the Delta v used)."""
    year, year_days, _ = _closed_loop(ctx, GeoStation(dv_max=fuel_ms), np.zeros(7), "pulse", year_steps,
                                      "one_year")
    ctx.metric("one_year_dv_ms", float(year.states[-1][6]))
    ctx.metric("one_year_days_simulated", year_days)
    _lp_counts(ctx, "one_year", year)


def _wide_window(ctx, long_steps):
    """The +-0.05 deg window with 51.7 m/s from x0 = 0 (420 days printed)."""
    wide, wide_days, _ = _closed_loop(ctx, GeoStation(dv_max=51.7, r_max=5 * R_MAX), np.zeros(7), "pulse",
                                      long_steps, "window_0.05deg")
    ctx.metric("window_0.05deg_exit_days", wide_days)
    ctx.metric("window_0.05deg_censored", bool(wide.censored))
    ctx.metric("window_0.05deg_dv_ms", float(wide.states[-1][6]))
    _lp_counts(ctx, "window_0.05deg", wide)


def _quadratic_part(ctx, fuel_ms, year_steps):
    """The quadratic-cost MPC's year (do-mpc) and the Delta v it used."""
    quad = _quadratic_year(ctx, GeoStation(dv_max=fuel_ms), year_steps)
    ctx.metric("quadratic_mpc_one_year_dv_ms", float(quad.states[-1][6]))
    ctx.metric("quadratic_mpc_days_simulated", quad.exit_time * GeoStation().dt / DAY)
    ctx.metric("quadratic_mpc_censored", bool(quad.censored))
    ctx.metric("quadratic_mpc_step_mean_s", float(np.mean(quad.step_times)))


def _continuous(ctx, station, steps):
    """The continuous-thrust part from x0 (3.38): NLP, MPC on the discrete and the continuous-time plant, and the
    on/off plant from the same x0; Figure 3.4."""
    model, linear = geo_station_models(station, steps + MPC["N_ub"] + MPC["alpha_lp"] + 2)
    t = time.perf_counter()
    nlp = nlp_iter(model, X0_CONTINUOUS, linear, MPC["alpha_lp"], lp_weight=MPC["weight"])
    ctx.metric("nlp_solve_s", time.perf_counter() - t)
    ctx.metric("nlp_exit_steps", nlp.exit_time)
    ctx.metric("nlp_status", str(nlp.status))
    ctx.metric("lp_iter_exit_steps_linear_model", nlp.lp.exit_time)
    dt_run = _mpc(station, linear, X0_CONTINUOUS, model, steps)
    ctx.metric("mpc_dt_exit_steps", dt_run.exit_time)
    _lp_counts(ctx, "mpc_dt", dt_run)
    ct_run, ct_days, _ = _closed_loop(ctx, station, X0_CONTINUOUS, "zero", steps, "ct")
    ctx.metric("mpc_ct_exit_days", ct_days)
    _lp_counts(ctx, "mpc_ct", ct_run)
    times = np.concatenate([dt_run.step_times, ct_run.step_times])
    ctx.metric("mpc_step_mean_s", float(np.mean(times)))
    ctx.metric("mpc_step_worst_s", float(np.max(times)))
    onoff, onoff_days, _ = _closed_loop(ctx, station, X0_CONTINUOUS, "pulse", steps, "onoff_ct")
    ctx.metric("onoff_ct_exit_days", onoff_days)
    _lp_counts(ctx, "onoff_ct", onoff)
    ctx.figure("figure_3_4", draw_figure_3_4, dt=station.dt, r_max=R_MAX, nlp_states=model.trajectory(
        X0_CONTINUOUS, nlp.controls[:nlp.exit_time]), nlp_controls=nlp.controls[:nlp.exit_time],
        dt_states=dt_run.states, dt_controls=dt_run.controls[:-1], ct_states=ct_run.states, ct_exit_days=ct_days,
        labels=[f"NLP-Discrete-Time ({nlp.exit_time} steps)", f"MPC-Discrete-Time ({dt_run.exit_time} steps)",
                f"MPC-Continuous-Time ({ct_days:.2f} days)"])


def draw_figure_3_5(d):
    """The on/off run from x0 = 0 with 10 m/s: position, the impulse-equivalent thrust of each period (3.39) and
    the accumulated Delta v against time."""
    from ._plot import mark_bounds, plt

    X = np.asarray(d["states"], dtype=float).reshape(-1, 7)
    U = np.asarray(d["controls"], dtype=float).reshape(-1, 3)
    tm = np.arange(len(X)) * float(d["dt"]) / DAY
    tm[-1] = min(tm[-1], float(d["exit_days"]))  # the run ends on the boundary, at its exit event
    fig, ax = plt.subplots(7, 1, figsize=(6.5, 13), sharex=True)
    for i in range(3):
        ax[i].plot(tm, X[:, i] / 1e3, "b", lw=0.6, label=f"MPC-Continuous-Time, on/off ({d['exit_days']:.4g} days)"
                   if i == 0 else None)
        mark_bounds(ax[i], (-d["r_max"] / 1e3, d["r_max"] / 1e3), label="bounds of G" if i == 0 else "_nolegend_",
                    color="0.6", ls="--")
        ax[i].set_ylabel(f"r{i + 1} [km]")
        ax[3 + i].step(tm[:len(U)], U[:, i], "r", where="post", lw=0.6)
        ax[3 + i].set_ylabel(f"F{i + 1} [N]")
    ax[6].plot(tm, X[:, 6], "b", lw=0.6)
    mark_bounds(ax[6], (float(d["dv_max"]),), label="_nolegend_", color="0.6", ls="--")
    ax[6].set_ylabel("dv_acc [m/s]")
    ax[0].legend(fontsize=7)
    ax[-1].set_xlabel("time [days]")
    ax[0].set_title("Figure 3.5 (GEO, on/off thrust from x0 = 0, 10 m/s; F: mean force of each period)")
    return fig


def draw_figure_3_4(d):
    from ._plot import mark_bounds, plt

    dt = float(d["dt"])
    fig, ax = plt.subplots(7, 1, figsize=(6.5, 13), sharex=True)
    runs = [(d["nlp_states"], d["nlp_controls"], "b"), (d["dt_states"], d["dt_controls"], "r--"),
            (d["ct_states"], None, "g:")]
    for (X, U, style), label in zip(runs, d["labels"]):
        X = np.asarray(X, dtype=float)
        tm = np.arange(len(X)) * dt / DAY
        if U is None:  # the continuous run ends on the boundary, at its exit event
            tm[-1] = min(tm[-1], float(d["ct_exit_days"]))
        for i in range(3):
            ax[i].plot(tm, X[:, i] / 1e3, style, label=label if i == 0 else None)
        ax[6].plot(tm, X[:, 6], style)
        if U is not None:
            U = np.asarray(U, dtype=float).reshape(-1, 3)
            for i in range(3):
                ax[3 + i].step(np.arange(len(U)) * dt / DAY, U[:, i], style, where="post")
    for i in range(3):
        ax[i].set_ylabel(f"r{i + 1} [km]")
        ax[3 + i].set_ylabel(f"F{i + 1} [N]")
        mark_bounds(ax[i], (-d["r_max"] / 1e3, d["r_max"] / 1e3), label="bounds of G" if i == 0 else "_nolegend_",
                    color="0.6", ls="--")
    ax[6].set_ylabel("dv_acc [m/s]")
    mark_bounds(ax[6], (1.0,), label="_nolegend_", color="0.6", ls="--")
    ax[0].legend(fontsize=7)
    ax[-1].set_xlabel("time [days]")
    ax[0].set_title("Figure 3.4 (GEO, continuous thrust)")
    return fig


register(Study("geo-mpc", "3.4.2.1", "GEO station keeping, nonlinear: NLP, LP-MPC, continuous and on/off thrust",
               REFERENCE, run, MODES, parts=PARTS))
