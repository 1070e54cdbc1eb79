"""Study ``leo2``: LEO satellite station keeping 2, Section 2.6.2.2: grid DP on GD(a, b, [q0, q0, 0, q0, q0])
(Table 2.3), ADP with Kriging on GD(a, b, [3, 3, 0, 3, 3]) union lhs(n_lhs) (Table 2.4), iterations against k for
both (Figure 2.8) and the lifetimes from a 300 km circular orbit with m_0 = 4.04 kg (Figure 2.9).

The model of ``leo1`` with Delta t = 2 s and G (2.73); theta is dropped (the problem does not depend on it), so
the grids are q0^4 (24 million states for q0 = 70). V_0 = 1, eps = 0.5 (Section 2.6.2). The DP interpolant is 0
beyond the grid's velocity range, the reading of ``leo1`` (MATLAB's interpn), and so is the Kriging model beyond
its training box (``beyond_training='zero'``): extrapolated linearly instead, the ADP iteration diverges at k = 1
(max |e_n| doubles every ~100 iterations from iteration ~500, measured with n_lhs = 250). Kriging's theta is fitted
once, at the first informative fit (``optimize='first'``): refitting it at every iteration takes over 20 s per
iteration for 331 points here. The quick mode runs small stand-ins
for the grids and training sets under the same keys (recorded in the settings) and caps the simulated lifetime.

Kriging: SMT's KRG with the linear regression term and abs_exp for every training set; DACE's corrlin, the
dissertation's choice, which no library offers, in :class:`dcoc.approximators.DaceKriging` on the first training
set beside it (``_dace_corrlin`` keys), to measure what the correlation function changes. The first set's size is
also run with the Latin hypercube seeds ``adp_seeds`` (``_by_seed`` keys, with how each run ended, through the
floor, the ceiling or out of fuel, and the fuel left), to measure how much the lifetime owes to the sampled set;
every lifetime is given with its end and fuel left (``end_`` and ``fuel_left_g_`` keys).

Why the ADP's lifetime is fragile here (:mod:`dcoc.dp.analysis`): Algorithm 2.1 with Kriging is the linear
iteration V <- V + k (g + P_pi V - V) near its fixed point, P_pi the Kriging weights at the greedy successors. Every
ADP key has beside it rho(P_pi) (``radius_``) and V~(x0) in steps (``value_x0_steps_``): the fixed point is
V = (I - P_pi)^-1 1, of size about 1 / (1 - rho), and the stop max |e_n| < eps lands about eps / (1 - rho) short of
it. On the first set the study also computes that fixed point itself (:func:`dcoc.dp.adp_fixed_point`, policy
iteration; ``_fixed_point`` keys) and runs SMT's smooth ``squar_exp`` correlation (``_squar_exp`` keys). Measured
on the first set with seed 0: abs_exp with its fitted theta has rho = 0.99993 (V~(x0) = 1498 steps where the
iteration stops; the fixed point 4563 steps, 2.5 h, against a lifetime of weeks); squar_exp, matern32, matern52
and abs_exp with theta fixed at 0.05, 0.01 or 0.001 diverge (rho = 1.02-1.06 at the policy where they did, e.g.
1.061 for squar_exp at k = 1: no k converges).

Gains: the DP of Table 2.3 runs with k = 1 and the ADP of Table 2.4 with k = 1.8, as the two captions print them
(the text names neither; an earlier reading ran both tables with k = 1). Figure 2.8 sweeps k for both.

Measured in the full run (three jobs on two cores, one thread each): the DP of q0 = 70 lasts 32.8 days (through
the floor with 0.2 g left; 5757 iterations, 1.37 h, a 916 MiB operator). Figure 2.8: the DP of q0 = 50 converges
at k = 1.0, 1.1, 1.2, 1.3 and 1.4 (4242, 3857, 3535, 3351 and 20,899 iterations: 1.2 times faster at 1.2, as
printed, and fastest at 1.3, not 1.2), and diverges at k = 1.5, 1.6 and 1.8 (max |e_n| past eps / machine
epsilon): it fails from 1.5, as printed. The ADP of n_lhs = 275 converges for k = 1.0 ... 2.0 (1691 ... 846
iterations, twice as fast at k = 2, as printed) and not at 2.1 and 2.2 (20,000 iterations), as printed. Table 2.4's
lifetimes are 0.06-11 days here against 30.9-31.6 (see above: the sample decides them).
"""

from __future__ import annotations

import time

import numpy as np

from ..dp import adp_fixed_point, adp_gain_limit, adp_value_iteration, training_set, value_iteration
from ..approximators import DaceKriging, Kriging
from ..models.leo import ALT2_MAX, ALT2_MIN, DT2, M2_0, M_DRY, R_E, circular_orbit, leo2_box, leo2_grid, leo2_problem
from ..operator import build_operator
from ..simulation import simulate
from ._base import Study, StudyRun, register

Q0 = (30, 40, 50, 60, 70)
NLHS = (250, 275, 300, 325, 350)
REFERENCE = {**{f"lifetime_dp_q{q}_days": v for q, v in zip(Q0, (2.6, 1.7, 23.7, 26.7, 31.1))},
             "tcomp_h_dp_q70": 7.85,
             **{f"lifetime_adp_nlhs{n}_days": v for n, v in zip(NLHS, (30.9, 31.1, 31.0, 31.6, 31.4))},
             "tcomp_h_adp_nlhs275": 0.04, "dp_fails_from_k": 1.5, "adp_fails_from_k": 2.1}
DAY = 86400.0
EPS, BEYOND_GRID = 0.5, "zero"
# the gains of the tables: Table 2.3's caption gives k = 1 for the DP, Table 2.4's k = 1.8 for the ADP
DP_GAIN, ADP_GAIN = 1.0, 1.8
FIGURE_Q0, FIGURE_NLHS = 70, 325  # the runs of Figure 2.9

# dp_curve_max_iter: a gain of Figure 2.8's DP sweep that has not converged by then counts as failing. At q0 = 50,
# k = 1 needs 4242 iterations and k = 1.4, whose max |e_n| bounces between 1 and 6 for thousands of iterations,
# 20,899 (measured); the tables' limit, dp_max_iter, would let a gain that never settles run for a day
MODES = {"full": {"q0": list(Q0), "nlhs": list(NLHS), "dp_curve_q0": 50,
                  "dp_gains": [1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.8], "adp_curve_nlhs": 275,
                  "adp_gains": [1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.1, 2.2], "optimize": "first", "dp_max_iter": 500_000,
                  "dp_curve_max_iter": 50_000, "adp_max_iter": 20_000, "max_days": 45.0, "seed": 0,
                  "adp_seeds": [0, 1, 2, 3, 4]},
         "quick": {"q0": [6, 7, 8, 9, 10], "nlhs": [20, 22, 24, 26, 28], "dp_curve_q0": 8, "dp_gains": [1.0, 1.5],
                   "adp_curve_nlhs": 22, "adp_gains": [1.0, 2.1], "optimize": "never", "dp_max_iter": 20_000,
                   "dp_curve_max_iter": 20_000, "adp_max_iter": 100, "max_days": 0.05, "seed": 0,
                   "adp_seeds": [0, 1]}}


def _labels(used, published) -> list:
    """The published setting each used one is keyed by: itself where it is one of them (``--set q0=[50]`` gives
    the q50 keys), else the one at its place (the quick mode's stand-ins)."""
    return [u if u in published else p for u, p in zip(used, published)]


def _flight(problem, policy, max_days):
    """The closed loop from the 300 km circular orbit with m_0 = 4.04 kg, at most ``max_days``."""
    return simulate(problem, policy, circular_orbit(300e3, M2_0), int(max_days * DAY / DT2))


def _ends(traj) -> tuple[float, str, float]:
    """The lifetime in days, the way it ended ('floor', 'ceiling', 'fuel' or 'censored') and the fuel left at the
    end in grams."""
    r, m = traj.states[-1, 0], traj.states[-1, 3]
    how = ("censored" if traj.censored else "fuel" if m < M_DRY else "floor" if r < R_E + ALT2_MIN else "ceiling")
    return traj.exit_time * DT2 / DAY, how, max(m - M_DRY, 0.0) * 1e3


def _lifetime(problem, policy, max_days) -> tuple[float, str, float]:
    """:func:`_ends` of :func:`_flight`."""
    return _ends(_flight(problem, policy, max_days))


def _trace(traj, bins: int = 1000) -> dict:
    """Figure 2.9's curves of a flight: the altitude's range (km) and the mass at the end (kg) over ``bins`` equal
    spans of time (days), so that the orbit's oscillation shows as a band instead of aliasing."""
    alt, m = (traj.states[:, 0] - R_E) / 1e3, traj.states[:, 3]
    edges = np.unique(np.linspace(0, len(alt), min(bins, len(alt)) + 1).astype(int))
    lo, hi = np.minimum.reduceat(alt, edges[:-1]), np.maximum.reduceat(alt, edges[:-1])
    return {"t_days": (edges[1:] - 1) * DT2 / DAY, "alt_min_km": lo, "alt_max_km": hi, "mass_kg": m[edges[1:] - 1]}


def _lifetime_metrics(ctx, problem, policy, cfg, what: str, tail: str = "",
                      traces: dict | None = None, used=None) -> tuple[float, str, float]:
    """The lifetime of ``policy``, its end and the fuel left, under ``lifetime_WHAT_daysTAIL``, ``end_WHATTAIL``
    and ``fuel_left_g_WHATTAIL``; returned as :func:`_lifetime` gives them. ``traces[WHAT]`` receives the flight's
    :func:`_trace` and the setting ``used`` where ``traces`` is given."""
    traj = _flight(problem, policy, cfg["max_days"])
    days, how, fuel = _ends(traj)
    ctx.metric(f"lifetime_{what}_days{tail}", days)
    ctx.metric(f"end_{what}{tail}", how)
    ctx.metric(f"fuel_left_g_{what}{tail}", fuel)
    if traces is not None:
        traces[what] = {**_trace(traj), "used": used}
    return days, how, fuel


def _operator(res) -> tuple[float, float]:
    """rho(P_pi) of an ADP's operator (:func:`dcoc.dp.adp_gain_limit`) and V~(x0) in steps."""
    return adp_gain_limit(res)[1], float(res.policy().value(circular_orbit(300e3, M2_0)[None])[0])


def _operator_metrics(ctx, res, what: str) -> tuple[float, float]:
    """:func:`_operator` under ``radius_WHAT`` and ``value_x0_steps_WHAT``; returned."""
    rho, v = _operator(res)
    ctx.metric(f"radius_{what}", rho)
    ctx.metric(f"value_x0_steps_{what}", v)
    return rho, v


def _dp(problem, q0, gain, cfg, op=None, run_options=None, max_iter=None):
    """Table 2.3's DP on GD(a, b, [q0, q0, 0, q0, q0]) with gain k (at most ``max_iter`` iterations, default the
    settings' dp_max_iter), on the operator ``op`` where one is given; returns (result, operator)."""
    grid = leo2_grid(q0)
    if op is None:
        op, _ = build_operator(problem, grid, beyond_grid=BEYOND_GRID)
    max_iter = cfg["dp_max_iter"] if max_iter is None else max_iter
    return value_iteration(problem, grid, initial=1.0, eps=EPS, gain=gain, max_iter=max_iter,
                           operator=op, hold_k0=False, **(run_options or {})), op


def _adp(problem, n_lhs, gain, cfg, correlation="abs_exp", seed=None):
    """Table 2.4's ADP with SMT's KRG, or with DACE's own form where ``correlation="corrlin"`` (as vdp-adp); the
    Latin hypercube drawn with ``seed`` (default: the settings' seed)."""
    seed = cfg["seed"] if seed is None else seed
    a, b = leo2_box()
    X = training_set(a, b, [3, 3, 3, 3], n_lhs, seed=seed)
    krg = (DaceKriging(correlation="linear", optimize=cfg["optimize"]) if correlation == "corrlin" else
           Kriging(correlation=correlation, optimize=cfg["optimize"], seed=seed))
    return adp_value_iteration(problem, X, krg, gain=gain, eps=EPS, initial=1.0, max_iter=cfg["adp_max_iter"],
                               beyond_training=BEYOND_GRID)


def _seed_run(problem, cfg, seed: int) -> tuple[tuple, tuple[float, float]]:
    """The first set's ADP with another Latin hypercube seed: its lifetime (days, end, fuel) and :func:`_operator`."""
    res = _adp(problem, cfg["nlhs"][0], ADP_GAIN, cfg, seed=seed)
    return _lifetime(problem, res.policy(), cfg["max_days"]), _operator(res)


def _figure_label(labels, printed):
    """The run Figure 2.9 shows: the printed one where it ran, else the largest that ran (None if none did)."""
    return printed if printed in labels else max(labels, default=None)


def _fails_from(gains, results) -> float | None:
    """The smallest gain of the sweep from which on no gain converges."""
    out = None
    for k, ok in sorted(zip(gains, results), reverse=True):
        if ok:
            break
        out = k
    return out


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    problem = leo2_problem()
    ctx.settings.update(dt_s=DT2, m0_kg=M2_0, eps=EPS, initial=1.0, beyond_grid_dp=BEYOND_GRID,
                        beyond_training_adp=BEYOND_GRID,
                        box=[v.tolist() for v in leo2_box()], q0_used=cfg["q0"], nlhs_used=cfg["nlhs"],
                        kriging="smt.KRG, poly='linear', corr='abs_exp'; beside it on the first training set "
                                "DACE's form with corrlin (dcoc.approximators.DaceKriging)", theta=cfg["optimize"],
                        x0="circular 300 km, m = 4.04 kg", max_days=cfg["max_days"], gain_dp_table=DP_GAIN,
                        gain_adp_table=ADP_GAIN, adp_seeds=cfg["adp_seeds"])
    q0_labels, traces = _labels(cfg["q0"], Q0), {}
    for label, q0 in zip(q0_labels, cfg["q0"]):
        t0 = time.perf_counter()
        res, op = _dp(problem, q0, DP_GAIN, cfg, run_options=ctx.solve_options(f"values_dp_q{label}"))
        tcomp = time.perf_counter() - t0
        _lifetime_metrics(ctx, problem, res.policy(), cfg, f"dp_q{label}",
                          traces=traces if label == _figure_label(q0_labels, FIGURE_Q0) else None, used=q0)
        ctx.metric(f"tcomp_h_dp_q{label}", tcomp / 3600.0)
        ctx.metric(f"iterations_dp_q{label}", res.nit)
        ctx.metric(f"status_dp_q{label}", res.status)
        ctx.metric(f"states_dp_q{label}", res.grid.size)
        ctx.metric(f"operator_mib_dp_q{label}", op.nbytes / 2**20)
        del op, res
    nlhs_labels, first_end = _labels(cfg["nlhs"], NLHS), None
    for label, n_lhs in zip(nlhs_labels, cfg["nlhs"]):
        res = _adp(problem, n_lhs, ADP_GAIN, cfg)
        end = _lifetime_metrics(ctx, problem, res.policy(), cfg, f"adp_nlhs{label}",
                                traces=traces if label == _figure_label(nlhs_labels, FIGURE_NLHS) else None,
                                used=n_lhs)
        op_end = _operator_metrics(ctx, res, f"adp_nlhs{label}")
        if first_end is None:
            first_end, first_op, first_res = end, op_end, res
        ctx.metric(f"tcomp_h_adp_nlhs{label}", res.wall_time / 3600.0)
        ctx.metric(f"iterations_adp_nlhs{label}", res.nit)
        ctx.metric(f"status_adp_nlhs{label}", res.status)
    if cfg["nlhs"]:  # what the correlation function changes: DACE's own corrlin (the dissertation's) on the first set
        res = _adp(problem, cfg["nlhs"][0], ADP_GAIN, cfg, correlation="corrlin")
        tag = f"nlhs{nlhs_labels[0]}"
        _lifetime_metrics(ctx, problem, res.policy(), cfg, f"adp_{tag}", "_dace_corrlin")
        ctx.metric(f"tcomp_h_adp_{tag}_dace_corrlin", res.wall_time / 3600.0)
        ctx.metric(f"iterations_adp_{tag}_dace_corrlin", res.nit)
        ctx.metric(f"status_adp_{tag}_dace_corrlin", res.status)
        # the fixed point of the first set's operator itself (policy iteration), where Algorithm 2.1 stopped about
        # eps / (1 - rho) short of it, and a smooth correlation in place of abs_exp
        fixed = adp_fixed_point(first_res)
        ctx.metric(f"status_adp_{tag}_fixed_point", fixed.status)
        ctx.metric(f"iterations_adp_{tag}_fixed_point", fixed.nit)
        if fixed.success:
            _lifetime_metrics(ctx, problem, fixed.policy(), cfg, f"adp_{tag}", "_fixed_point")
            _operator_metrics(ctx, fixed, f"adp_{tag}_fixed_point")
        smooth = _adp(problem, cfg["nlhs"][0], ADP_GAIN, cfg, correlation="squar_exp")
        ctx.metric(f"status_adp_{tag}_squar_exp", smooth.status)
        ctx.metric(f"iterations_adp_{tag}_squar_exp", smooth.nit)
        ctx.metric(f"radius_adp_{tag}_squar_exp", _operator(smooth)[0])
        # how much the lifetime owes to the sampled set: the first set's size with other Latin hypercube seeds (the
        # settings' own seed is the table's first run, not run again)
        runs = [(first_end, first_op) if s == cfg["seed"] else _seed_run(problem, cfg, s) for s in cfg["adp_seeds"]]
        ctx.metric(f"lifetime_adp_{tag}_days_by_seed", [e[0] for e, _ in runs])
        ctx.metric(f"end_adp_{tag}_by_seed", [e[1] for e, _ in runs])
        ctx.metric(f"fuel_left_g_adp_{tag}_by_seed", [e[2] for e, _ in runs])
        ctx.metric(f"radius_adp_{tag}_by_seed", [o[0] for _, o in runs])
        ctx.metric(f"value_x0_steps_adp_{tag}_by_seed", [o[1] for _, o in runs])
    ctx.figure("figure_2_9", draw_figure_2_9, alt_min_km=ALT2_MIN / 1e3, alt_max_km=ALT2_MAX / 1e3,
               m_dry_kg=M_DRY, **traces)
    dp_runs, op = [], None
    for k in cfg["dp_gains"]:  # one operator for the sweep; its build is not in the solve times
        res, op = _dp(problem, cfg["dp_curve_q0"], k, cfg, op, max_iter=cfg["dp_curve_max_iter"])
        dp_runs.append(res)
    del op
    adp_runs = [_adp(problem, cfg["adp_curve_nlhs"], k, cfg) for k in cfg["adp_gains"]]
    curves = {}
    for what, gains, runs in (("dp", cfg["dp_gains"], dp_runs), ("adp", cfg["adp_gains"], adp_runs)):
        it = [r.nit if r.success else None for r in runs]
        curves[what], curves[f"{what}_s"] = it, [r.wall_time if r.success else None for r in runs]
        ctx.metric(f"iterations_vs_gain_{what}", it)
        ctx.metric(f"tcomp_s_vs_gain_{what}", curves[f"{what}_s"])
        ctx.metric(f"status_vs_gain_{what}", [r.status.value for r in runs])
        ctx.metric(f"{what}_fails_from_k", _fails_from(gains, [n is not None for n in it]))
    ctx.figure("figure_2_8", draw_figure_2_8, dp_gains=cfg["dp_gains"], adp_gains=cfg["adp_gains"], **curves)


def draw_figure_2_8(d):
    """Iterations (top) and computation time (bottom) until convergence against k (gaps where a gain failed)."""
    from ._plot import plt

    fig, ax = plt.subplots(2, 1, figsize=(5, 5.5), sharex=True)
    for what, style, label in (("dp", "o-", "DP"), ("adp", "s-", "ADP-Kriging")):
        ax[0].plot(d[f"{what}_gains"], np.asarray(d[what], dtype=float), style, label=label)
        ax[1].plot(d[f"{what}_gains"], np.asarray(d[f"{what}_s"], dtype=float), style, label=label)
    ax[0].set_ylabel("iterations to max|e| <= 0.5")
    ax[1].set_ylabel("computation time [s]")
    ax[1].set_yscale("log")
    ax[1].set_xlabel("gain k")
    ax[0].set_title("Figure 2.8 (LEO 2)")
    ax[0].legend()
    return fig


register(Study("leo2", "2.6.2.2", "LEO satellite station keeping 2, DP and ADP", REFERENCE, run, MODES))


def draw_figure_2_9(d):
    """Altitude (top) and mass (bottom) against time for the DP and ADP runs traced, G's limits dashed."""
    from ._plot import plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    for what, style in (("dp_q", "tab:blue"), ("adp_nlhs", "tab:orange")):
        for key in (k for k in d if k.startswith(what)):
            c, name = d[key], ("DP, q0 = " if what == "dp_q" else "ADP, n_lhs = ") + str(d[key]["used"])
            top.fill_between(c["t_days"], c["alt_min_km"], c["alt_max_km"], color=style, alpha=0.5, lw=0)
            top.plot(c["t_days"], c["alt_min_km"], color=style, lw=0.6, label=name)
            top.plot(c["t_days"], c["alt_max_km"], color=style, lw=0.6)
            bottom.plot(c["t_days"], c["mass_kg"], color=style, lw=0.6, label=name)
    limits = dict(ls="--", color="k", lw=0.8)
    top.axhline(d["alt_min_km"], label="limits of G", **limits)
    top.axhline(d["alt_max_km"], **limits)
    bottom.axhline(d["m_dry_kg"], **limits)
    top.set_ylabel("altitude (km)")
    bottom.set_ylabel("mass m (kg)")
    bottom.set_xlabel("time (days)")
    top.set_title("Figure 2.9 (LEO 2), from a 300 km circular orbit")
    top.legend(loc="best", fontsize=8)
    return fig
