"""Study ``geo-ns``: north-south GEO station keeping, Section 2.6.3.2, (2.77)-(2.78): base-trajectory VI (one exact
pass per fuel level) against conventional VI (the backward layer pass over the time grid), Table 2.7 and
Figures 2.12-2.13, with closed-loop runs at dt = 10 s and the control recomputed every 1000 s."""

from __future__ import annotations

import numpy as np

from ..dp.base_trajectory import base_trajectory_vi
from ..dp.layered import layered_value_iteration
from ..grid import Grid, gd
from ..models.geo_ns import DT, STEPS, X0, GeoNSModel, geo_ns_grid
from ..models.geo_perturbations import perturbations
from ._base import Study, StudyRun, peak_memory_gb, register

REFERENCE = {"exit_bt_nominal_steps": 116650, "exit_vi_nominal_steps": 90967, "exit_bt_nominal_days": 13.5,
             "exit_vi_nominal_days": 10.53, "delta_v_bt_nominal": 0.97, "delta_v_vi_nominal": 1.173,
             "tcomp_s_bt_nominal": 1871, "tcomp_s_vi_nominal": 959, "iterations_bt_nominal": 11,
             "iterations_vi_nominal": 1920,
             # Table 2.7's dense grid 251 x 251 x 11 x 2500 (the part dense: dcoc run geo-ns --set 'parts=["dense"]')
             "exit_bt_dense_steps": 116596, "exit_vi_dense_steps": 112356, "delta_v_bt_dense": 0.996,
             "delta_v_vi_dense": 0.887, "tcomp_s_bt_dense": 67530, "tcomp_s_vi_dense": 64739}
DAY = 86400.0


def closed_loop(model: GeoNSModel, policy, x0):
    """Run at dt = 10 s; the control is the policy's at every 100th step and held in between. Past the grid's
    horizon the policy is not defined: with less than one unit of fuel left the only admissible control is 0 and
    the run coasts on (up to ``model.coast_steps``); with fuel left the run is censored there. Returns the states
    (one row per 10-s step), the controls held, the exit step (None when censored) and why it ended."""
    x = np.asarray(x0, dtype=float).copy()
    states, controls = [x.copy()], []
    end = model.horizon + model.coast_steps
    for t in range(0, end, STEPS):
        if t < model.horizon:
            u = float(np.asarray(policy(x[None]))[0, 0])
        elif x[2] < 1.0 - 1e-9:
            u = 0.0
        else:
            return np.array(states), np.array(controls), None, "fuel left at the horizon"
        block = np.array(model.fine_steps(x, u, min(STEPS, end - t)))
        out = np.flatnonzero(~model.in_G(block))
        k = int(out[0]) + 1 if out.size else len(block)
        controls += [u] * k
        states += list(block[:k])
        x = block[k - 1]
        if out.size:
            return np.array(states), np.array(controls), t + k, "exit"
    return np.array(states), np.array(controls), None, "inside G at the end of the coast"

MODES = {"full": {"grids": {"nominal": "nominal", "dense": "dense"}, "reduced_grid": [15, 15, 11, 60]},
         "quick": {"grids": {"nominal": [11, 11, 11, 40], "dense": [15, 15, 11, 60]}, "reduced_grid": [7, 7, 11, 20]}}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    model = GeoNSModel(coast_steps=60_000)
    problem = model.problem()
    ctx.settings.update(x0=X0.tolist(), dt_s=DT, decision_steps=STEPS, eps=1e-3, horizon_steps=model.horizon,
                        i_th=30, epoch_utc="2015-09-03 05:00:00", ephemeris="astropy builtin",
                        interpolation="linear")
    _perturbation_orders(ctx)
    for tag in ("nominal", "dense"):  # Table 2.7's two grids, each a part (--set 'parts=["nominal"]')
        spec = cfg["grids"][tag]
        grid = geo_ns_grid(spec) if isinstance(spec, str) else _grid(model, spec)
        ctx.part(tag, _table_2_7_grid, ctx, model, problem, grid, tag)
    _paths_agree(ctx, model, problem, cfg["reduced_grid"])
    if ctx.quick:
        ctx.note("quick mode: 11 x 11 x 11 x 40 and 15 x 15 x 11 x 60 grids replace the nominal and dense ones (keys "
                 "filled, numbers not comparable)")


def _table_2_7_grid(ctx: StudyRun, model: GeoNSModel, problem, grid: Grid, tag: str) -> None:
    """Both solvers on one of Table 2.7's grids, each evaluated by its closed loop and dropped before the next
    starts (on the dense grid each holds 13.9 GB of values); Figures 2.12-2.13 from the nominal grid's runs."""
    ctx.settings[f"grid_{tag}"] = list(grid.shape)
    solves = {"bt": lambda: base_trajectory_vi(problem, grid, stage_axis=2, clock_axis=3, i_th=30,
                                               max_steps=2 * model.horizon // STEPS,
                                               **ctx.solve_options(f"values_bt_{tag}")),
              "vi": lambda: layered_value_iteration(problem, grid, 3, eps=1e-3,
                                                    **ctx.solve_options(f"values_vi_{tag}"))}
    runs = {}
    for name, solve in solves.items():
        r = solve()
        states, controls, tau, why = closed_loop(model, r.policy(), X0)
        v0 = float(r.value_function()(X0))
        steps = tau if tau is not None else len(controls)
        ctx.metric(f"exit_{name}_{tag}_steps", tau)
        ctx.metric(f"exit_{name}_{tag}_days", None if tau is None else round(tau * DT / DAY, 2))
        ctx.metric(f"delta_v_{name}_{tag}", round(v0 / (steps / STEPS), 3))
        ctx.metric(f"tcomp_s_{name}_{tag}", round(r.wall_time, 1))
        # the base-trajectory pass counts one exact pass a fuel level (taken by the nodes of t, r.iterations)
        ctx.metric(f"iterations_{name}_{tag}", r.info.get("level_passes", r.iterations))
        ctx.metric(f"status_{name}_{tag}", r.status)
        ctx.metric(f"fuel_used_{name}_{tag}", round(float(X0[2] - states[-1, 2]), 3))
        if tau is None:
            ctx.note(f"{tag} grid, {name}: censored after {len(controls)} steps ({why})")
        elif tau > model.horizon:
            ctx.note(f"{tag} grid, {name}: fuel used up before the grid's horizon ({model.horizon} steps), coasted "
                     f"with u = 0 to the exit at step {tau}")
        ctx.metric(f"exit_{name}_{tag}_within_horizon", tau is not None and tau <= model.horizon)
        if name == "vi":
            ctx.metric(f"equivalent_global_sweeps_vi_{tag}", r.info["equivalent_global_sweeps"])
        runs[LABELS[name]] = _figure_run(states, controls, r)
        del r
    ctx.metric(f"peak_memory_gb_{tag}", peak_memory_gb())
    if tag == "nominal":
        ctx.figure("figure_2_12", draw_figure_2_12, runs=runs)
        ctx.figure("figure_2_13", draw_figure_2_13, runs=runs)


def _perturbation_orders(ctx):
    """Largest magnitudes of the Appendix C terms along the nominal orbit over the first day."""
    p = perturbations(np.arange(0.0, DAY, 600.0))
    for key in ("moon", "sun", "srp", "j2"):
        ctx.metric(f"max_accel_{key}_m_s2", float(f"{np.linalg.norm(p[key], axis=1).max():.3g}"))
    ctx.metric("max_accel_ns_m_s2", float(f"{np.abs(p['total'][:, 2]).max():.3g}"))



def _grid(model, shape):
    """A reduced grid of the nominal one's box: q_z x q_vz x the 11 fuel levels x q_t times."""
    qz, qv, nf, qt = shape
    return Grid([gd(-7400.0, 7400.0, qz), gd(-0.65, 0.65, qv), np.arange(float(nf)), gd(0.0, float(model.horizon), qt)])

def _paths_agree(ctx, model, problem, shape):
    """The backward layer pass against global in-place sweeps on a reduced grid (both conventional VI)."""
    from ..dp import value_iteration

    grid = _grid(model, shape)
    lay = layered_value_iteration(problem, grid, 3, eps=1e-3)
    glob = value_iteration(problem, grid, initial=0.0, eps=1e-3, max_iter=50_000, sweep="inplace")
    ctx.metric("reduced_grid", list(grid.shape))
    ctx.metric("reduced_layered_equivalent_sweeps", lay.info["equivalent_global_sweeps"])
    ctx.metric("reduced_global_inplace_sweeps", glob.iterations)
    ctx.metric("reduced_layered_s", round(lay.wall_time, 2))
    ctx.metric("reduced_global_inplace_s", round(glob.wall_time, 2))
    ctx.metric("reduced_layered_global_max_abs_diff", round(float(np.max(np.abs(lay.values - glob.values))), 4))
    # both stop on an increment of 1e-3, which on this slowly contracting problem leaves up to ~0.5 apart;
    # with 1e-6 they meet (the same fixed point)
    lay = layered_value_iteration(problem, grid, 3, eps=1e-6)
    glob = value_iteration(problem, grid, initial=0.0, eps=1e-6, max_iter=200_000, sweep="inplace")
    ctx.metric("reduced_layered_global_max_abs_diff_eps_1e-6",
               float(f"{np.max(np.abs(lay.values - glob.values)):.3g}"))


LABELS = {"bt": "base-trajectory VI", "vi": "conventional VI"}


def _figure_run(states, controls, r) -> dict:
    """What Figures 2.12-2.13 draw of a run, sampled at the decision instants (every STEPS steps of DT): the controls
    are held between them, so they are kept exactly; the states and the values along the run at that sampling."""
    k = np.arange(0, len(states), STEPS)
    return {"days": k * DT / DAY, "states": states[k, :3], "values": r.value_function()(states[k]),
            "control_days": np.arange(0, len(controls), STEPS) * DT / DAY, "controls": controls[::STEPS] * 1e6}


def draw_figure_2_12(d):
    from ._plot import mark_bounds, plt

    fig, axs = plt.subplots(3, 1, figsize=(6, 8), sharex=True)
    for label, run in d["runs"].items():
        states = np.asarray(run["states"], dtype=float)
        for ax, col, scale in zip(axs, range(3), (1e-3, 1.0, 1.0)):
            ax.plot(run["days"], states[:, col] * scale, lw=0.8, label=label)
    for ax, lab, lims in zip(axs, ("r [km]", "v [m/s]", "fuel [1000-s thrust arcs left]"),
                             ((-7.4, 7.4), (-0.65, 0.65), (0.0,))):
        ax.set_ylabel(lab)
        mark_bounds(ax, lims, label="bounds of G" if ax is axs[0] else "_nolegend_", color="k", ls="--", lw=0.6)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("time [days]")
    axs[0].set_title("Figure 2.12 (N-S GEO station keeping, x0 = [0, 0, 10, 0])")
    return fig


def draw_figure_2_13(d):
    from ._plot import plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for label, run in d["runs"].items():
        a1.step(run["control_days"], run["controls"], where="post", lw=0.8, label=label)
        a2.plot(run["days"], run["values"], lw=0.8, label=label)
    a1.set_ylabel("u [1e-6 m/s^2]")
    a2.set_ylabel("F_dis along the run [1000-s steps]")
    a2.set_xlabel("time [days]")
    a1.legend(fontsize=7)
    a1.set_title("Figure 2.13 (N-S GEO station keeping)")
    return fig


register(Study("geo-ns", "2.6.3.2", "N-S GEO station keeping: base-trajectory VI against conventional VI",
               REFERENCE, run, MODES, parts=("nominal", "dense")))
