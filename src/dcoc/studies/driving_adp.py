"""Study ``driving-adp``: driving policies by ADP with neural networks (Algorithm 4.1, (4.64), the modified
convergence rule) on the SUMO-calibrated hybrid driving model of Section 4.5: Table 4.1 (four networks), Table 4.2
and Figure 4.2 (gain k against learning rate lambda), Table 4.4 (v_min), Figure 4.5 (L_max), the run without the
lane-change limit, and the 18-12-6-1L policy driven in SUMO.

Training sets (Algorithm 4.1, line 1): Latin-hypercube samples of G, s_c drawn on [0.5 v_m, s_max] for each
sample's v_m (so that every point lies in G), s_o on [-d, s_max], v_m on [v_min, v_max], L on [0, L_max]; the speed
pair uniform on W. Reading of Table 4.4 for v_min above 80 km/h: the run starts at v_m,0 = v_min (x0 must lie in
G). Averages over ``sets`` training sets x ``runs`` closed loops each (the dissertation: 50 x 200), with 95 %
intervals; iterations and times are means over the sets that converged."""

from __future__ import annotations

import time

import numpy as np

from ..approximators import NeuralNetwork
from ..dp.adp import adp_value_iteration
from ..grid import lhs
from ..models import driving
from ..montecarlo import monte_carlo, normal_interval95
from ._base import Study, StudyRun, register
from ._driving import lane_change_period, sample_figure, sumo_metrics

REFERENCE = {
    "mean_exit_s_nn_6": 36.4, "mean_exit_s_nn_12_6": 285.4, "mean_exit_s_nn_18_12_6": 814.6,
    "mean_exit_s_nn_24_18_12_6": 698.8, "iterations_nn_18_12_6": 45.9, "tcomp_s_nn_18_12_6": 14,
    "mean_exit_s_vmin_22.2": 200.7, "mean_exit_s_vmin_24.7": 85.4, "mean_exit_s_vmin_27.2": 36.9,
    "mean_exit_s_no_lane_limit": 1703.8, "lane_change_period_s_no_lane_limit": 2.9,
    "sumo_mean_exit_s_nn_18_12_6": None,
}
NETWORKS = [(6,), (12, 6), (18, 12, 6), (24, 18, 12, 6)]
BEST = (18, 12, 6)
MODES = {
    "full": {"n_train": 2500, "sets": 10, "runs": 200, "max_iter": 1000, "mc_max_steps": 20_000, "vmin_max_steps": 5000,
             "vmins_kmh": [62, 71, 80, 89, 98], "L_max": [2, 5, 10, 15, 20], "sweep_k": [1.0, 1.2, 1.4, 1.6, 1.8, 1.9],
             "sweep_lr": [2.5e-4, 5e-4, 7.5e-4], "sweep_sets": 2, "sumo_episodes": 100, "sumo_max_steps": 3000},
    "quick": {"n_train": 250, "sets": 1, "runs": 10, "max_iter": 3, "mc_max_steps": 100, "vmin_max_steps": 100,
              "vmins_kmh": [62, 71, 80, 89, 98], "L_max": [10], "sweep_k": [1.6], "sweep_lr": [5e-4],
              "sweep_sets": 1, "sumo_episodes": 1, "sumo_max_steps": 30},
}


def training_set(n: int, seed: int, v_min: float, v_max: float, L_max: float, lane_limit: bool = True):
    """(X, w): n points of G (see the module docstring) and uniform speed-pair indices, seeded."""
    hi = [1.0, driving.S_MAX, v_max] + ([L_max] if lane_limit else [])
    lo = [0.0, -driving.CAR_LENGTH, v_min] + ([0.0] if lane_limit else [])
    X = lhs(n, lo, hi, seed=seed)
    X[:, 0] = 0.5 * X[:, 2] + X[:, 0] * (driving.S_MAX - 0.5 * X[:, 2])
    w = np.random.default_rng([seed, 1]).integers(0, len(driving.SPEEDS) ** 2, n)
    return X, w


def adp_policies(problem, cfg, hidden, *, gain=1.6, lr=5e-4, sets=None, v_min=driving.V_MIN,
                 v_max=driving.V_MAX, L_max=driving.L_MAX, lane_limit=True, progress=False):
    """Algorithm 4.1 on ``sets`` training sets; (results, policies, wall times)."""
    out = []
    for s in range(cfg["sets"] if sets is None else sets):
        X, w = training_set(cfg["n_train"], s, v_min, v_max, L_max, lane_limit)
        net = NeuralNetwork(hidden=hidden, learning_rate=lr, momentum=0.85, batch_size=50, seed=s)
        t0 = time.perf_counter()
        res = adp_value_iteration(problem, X, net, w=w, gain=gain, eps=0.01, initial=0.0, batch_size=50,
                                  stop="modified", max_iter=cfg["max_iter"], progress=progress)
        out.append((res, time.perf_counter() - t0))
    return out


def evaluate(problem, solved, cfg, x0, w0, record=0, progress=False, max_steps=None):
    """Exit times [s] of ``runs`` closed loops per policy, pooled; the recorded trajectories."""
    times, trajs = [], []
    for k, (res, _) in enumerate(solved):
        mc = monte_carlo(problem, res.policy(), x0, w0, runs=cfg["runs"], seed=1000 + k,
                         max_steps=max_steps or cfg["mc_max_steps"], record=record, progress=progress)
        times.append(mc.exit_times * problem.dt)
        trajs += mc.trajectories
    return np.concatenate(times), trajs


def _interval(t):
    return [round(v, 2) for v in normal_interval95(t)]


def _summary(ctx, key, solved, times, cfg):
    conv = [r for r, _ in solved if r.success]
    ctx.metric(f"mean_exit_s_{key}", round(float(times.mean()), 2))
    ctx.metric(f"mean_exit_ci95_s_{key}", _interval(times))
    ctx.metric(f"censored_{key}", int((times >= cfg["mc_max_steps"] * driving.DT).sum()))
    ctx.metric(f"iterations_{key}", round(float(np.mean([r.nit for r in conv])), 1) if conv else None)
    ctx.metric(f"tcomp_s_{key}", round(float(np.mean([t for r, t in solved if r.success])), 2) if conv else None)
    ctx.metric(f"not_converged_{key}", len(solved) - len(conv))


def _name(hidden):
    return "nn_" + "_".join(str(h) for h in hidden)


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    problem = driving.driving_problem()
    x0, w0 = driving.driving_x0(), driving.driving_w0()
    ctx.settings.update(n_train=cfg["n_train"], n_mb=50, momentum=0.85, gain=1.6, learning_rate=5e-4, eps=0.01,
                        stop="modified (Section 4.5.3)", initial=0.0, sets=cfg["sets"], runs_per_set=cfg["runs"],
                        calibration=driving.load_calibration().source.get("command"),
                        approximator="scikit-learn MLPRegressor, logistic hidden layers, linear output, SGD with "
                        "momentum (no Nesterov), mini-batches in order")
    ctx.note(f"averages over {cfg['sets']} training sets x {cfg['runs']} runs (the dissertation: 50 x 200); the "
             "model is calibrated in SUMO traffic, not the dissertation's simulator")
    if ctx.quick:
        ctx.note(f"quick: {cfg['n_train']} training points, at most {cfg['max_iter']} iterations (not converged)")
    best = {}
    for hidden in NETWORKS:  # each kept by --checkpoint once done
        best = ctx.part(f"networks:{_name(hidden)}", _network, ctx, problem, x0, w0, hidden) or best
    ctx.part("k_sweep", _k_sweep, ctx, problem)
    ctx.part("vmin", _vmin_sweep, ctx, x0, w0)
    lmax = ctx.part("lmax", _lmax_sweep, ctx, w0)
    if lmax is not None and "tau_lmax" in best:  # Figure 4.5, the default L_max from the 18-12-6-1L runs
        taus = {**lmax, f"{driving.L_MAX:g}": best["tau_lmax"]}
        ctx.figure("figure_4_5", draw_curves, x=cfg["L_max"], curves={"ADP 18-12-6-1L": [
                   taus.get(f"{L:g}") for L in cfg["L_max"]]}, xlabel="L_max", ylabel="mean first exit time [s]",
                   title="Figure 4.5 (ADP)")
    ctx.part("no_lane_limit", _no_lane_limit, ctx, w0)


def _network(ctx, problem, x0, w0, hidden) -> dict:
    """Table 4.1's row of one network; for 18-12-6-1L also Figure 4.3, its runs at the default v_min (Table 4.4)
    and L_max (Figure 4.5), and its first policy in SUMO (what needs its trained policies stays in this part).
    Returns that network's tau-bar at the default L_max (18-12-6-1L only)."""
    cfg = ctx.config
    solved = adp_policies(problem, cfg, hidden, progress=ctx.progress)
    times, trajs = evaluate(problem, solved, cfg, x0, w0, record=1 if hidden == BEST else 0, progress=ctx.progress)
    _summary(ctx, _name(hidden), solved, times, cfg)
    if hidden != BEST:
        return {}
    sample_figure(ctx, trajs[0], "Figure 4.3 (ADP, 18-12-6-1L, sample run)", "figure_4_3")
    if any(abs(kmh / 3.6 - driving.V_MIN) < 1e-9 for kmh in cfg["vmins_kmh"]):
        _vmin_metrics(ctx, problem, solved, x0, w0, driving.V_MIN)
    tau = None
    if driving.L_MAX in cfg["L_max"]:
        times, _ = evaluate(problem, solved, cfg, driving.driving_x0(L_max=driving.L_MAX), w0)
        tau = round(float(times.mean()), 2)
        ctx.metric(f"mean_exit_s_Lmax_{driving.L_MAX:g}", tau)
    sumo_metrics(ctx, problem, solved[0][0].policy(), episodes=cfg["sumo_episodes"], max_steps=cfg["sumo_max_steps"],
                 suffix="_nn_18_12_6", progress=ctx.progress)
    ctx.settings.update(sumo_episodes=cfg["sumo_episodes"], sumo_max_steps=cfg["sumo_max_steps"])
    return {"tau_lmax": tau}


def _k_sweep(ctx, problem) -> None:
    """Table 4.2 / Figure 4.2: iterations against k for each lambda."""
    cfg = ctx.config
    curves = {}
    for lr in cfg["sweep_lr"]:
        its = []
        for k in cfg["sweep_k"]:
            solved = adp_policies(problem, cfg, BEST, gain=k, lr=lr, sets=cfg["sweep_sets"])
            conv = [r.nit for r, _ in solved if r.success]
            its.append(float(np.mean(conv)) if conv else None)
            ctx.metric(f"iterations_k{k:g}_lr{lr:g}", its[-1])
            ctx.metric(f"not_converged_k{k:g}_lr{lr:g}", len(solved) - len(conv))
        curves[f"lambda = {lr:g}"] = its
    ctx.figure("figure_4_2", draw_curves, x=cfg["sweep_k"], curves=curves, xlabel="k",
               ylabel="iterations until convergence", title="Figure 4.2 (ADP, L_max = 10)")


def _vmin_metrics(ctx, problem, solved, x0, w0, v_min) -> None:
    x = x0.copy()
    x[2] = max(x[2], v_min)
    cfg = ctx.config
    times, _ = evaluate(problem, solved, cfg, x, w0, max_steps=cfg["vmin_max_steps"])
    key = f"vmin_{v_min:.1f}"
    ctx.metric(f"mean_exit_s_{key}", round(float(times.mean()), 2))
    ctx.metric(f"mean_exit_ci95_s_{key}", _interval(times))
    ctx.metric(f"censored_{key}", int((times >= cfg["vmin_max_steps"] * problem.dt).sum()))


def _vmin_sweep(ctx, x0, w0) -> None:
    """Table 4.4: tau-bar against v_min (the default v_min's runs are in the 18-12-6-1L part)."""
    cfg = ctx.config
    for kmh in cfg["vmins_kmh"]:
        v_min = kmh / 3.6
        if abs(v_min - driving.V_MIN) < 1e-9:
            continue
        pr = driving.driving_problem(v_min=v_min)
        _vmin_metrics(ctx, pr, adp_policies(pr, cfg, BEST, v_min=v_min), x0, w0, v_min)


def _lmax_sweep(ctx, w0) -> dict:
    """Figure 4.5's runs at each L_max but the default (in the 18-12-6-1L part); returns {L: tau-bar}."""
    cfg = ctx.config
    taus = {}
    for L in cfg["L_max"]:
        if L == driving.L_MAX:
            continue
        pr = driving.driving_problem(L_max=L)
        times, _ = evaluate(pr, adp_policies(pr, cfg, BEST, L_max=L), cfg, driving.driving_x0(L_max=L), w0)
        taus[f"{L:g}"] = round(float(times.mean()), 2)
        ctx.metric(f"mean_exit_s_Lmax_{L:g}", taus[f"{L:g}"])
    return taus


def _no_lane_limit(ctx, w0) -> None:
    """The 18-12-6-1L network without the lane-change limit."""
    cfg = ctx.config
    pr = driving.driving_problem(lane_limit=False)
    solved = adp_policies(pr, cfg, BEST, lane_limit=False)
    times, trajs = evaluate(pr, solved, cfg, driving.driving_x0(lane_limit=False), w0, record=cfg["runs"])
    _summary(ctx, "no_lane_limit", solved, times, cfg)
    ctx.metric("lane_change_period_s_no_lane_limit", lane_change_period(trajs, pr.dt))


def draw_curves(d):
    from ._plot import plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for label, ys in d["curves"].items():
        ys = [np.nan if y is None else y for y in ys]
        ax.plot(d["x"], ys, "o-", label=label)
    ax.set_xlabel(d["xlabel"])
    ax.set_ylabel(d["ylabel"])
    ax.set_title(d["title"])
    ax.legend()
    return fig


register(Study("driving-adp", "4.5.4", "autonomous driving, neural-network ADP (Algorithm 4.1) on a SUMO-calibrated "
               "model", REFERENCE, run, MODES, parts=("networks", "k_sweep", "vmin", "lmax", "no_lane_limit")))
