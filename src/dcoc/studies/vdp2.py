"""Study ``vdp2``: forced van der Pol oscillator 2, Section 2.6.3.1, (2.75)-(2.76): base-trajectory VI
(Algorithms 2.2-2.3 with Remark 2.8) against conventional VI, one control (Table 2.5) and two controls (Table 2.6),
the Delta V criterion (2.74) and Figures 2.10-2.11."""

from __future__ import annotations

import numpy as np

from ..dp import value_iteration
from ..dp.base_trajectory import base_trajectory_vi
from ..dp.layered import layered_value_iteration
from ..models.vdp2 import X0, vdp2_grid, vdp2_problem
from ..simulation import delta_v_dis, simulate
from ._base import Study, StudyRun, register

REFERENCE = {"exit_bt_nominal_1u": 627, "exit_vi_nominal_1u": 625, "exit_bt_dense_1u": 632, "exit_vi_dense_1u": 632,
             "exit_bt_nominal_2u": 885, "exit_vi_nominal_2u": 841, "delta_v_bt_nominal_1u": 0.926,
             "delta_v_vi_nominal_1u": 0.844, "delta_v_bt_dense_1u": 1.007, "delta_v_vi_dense_1u": 1.014,
             "tcomp_s_bt_nominal_1u": 0.5, "tcomp_s_vi_nominal_1u": 0.2, "tcomp_s_vi_dense_1u": 143}
CASES = (("1u", "nominal-1u", "nominal_1u", 150), ("1u", "dense-1u", "dense_1u", 600),
         ("2u", "nominal-2u", "nominal_2u", 100))

# quick: no dense grid (its keys None), a coarse two-control grid, the layer pass on the small grid only
MODES = {"full": {"coarse_grids": False, "dense": True, "layered_on_nominal": True, "steps_grid": [21, 21, 1001]},
         "quick": {"coarse_grids": True, "dense": False, "layered_on_nominal": False, "steps_grid": [6, 6, 301]}}


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    ctx.settings.update(x0=X0.tolist(), eps=1e-3, vi_initial=0.0, interpolation="linear",
                        omega_reading="5 rad/s in sin(omega t dt)", i_th={c[2]: c[3] for c in CASES})
    curves = {}
    for controls, grid_name, key, i_th in CASES:
        if grid_name == "dense-1u" and not cfg["dense"]:
            for name in ("bt", "vi"):
                _not_run(ctx, name, key)
            continue
        problem = vdp2_problem(controls)
        grid = vdp2_grid(grid_name)
        if cfg["coarse_grids"] and grid_name == "nominal-2u":
            grid = _coarse_2u()
        base = [0.0, 5.0] if controls == "1u" else None
        results = {}
        # the dense grid's stored successors (37.8 GB) do not fit: solved one t layer at a time (layer_axis)
        form = {"layer_axis": 2, "layer_solve": "policy"} if grid_name == "dense-1u" else {"i_th": i_th}
        try:
            results["bt"] = base_trajectory_vi(problem, grid, base_control=base, eps=1e-3, memory_limit=6e9, **form)
        except MemoryError as exc:
            ctx.note(f"base-trajectory VI on the {grid_name} grid {list(grid.shape)} not run: {exc}")
        if "layer_axis" in form and "bt" in results:
            info = results["bt"].info
            ctx.metric(f"bt_equivalent_global_sweeps_{key}", info["equivalent_global_sweeps"])
            ctx.metric(f"bt_stored_gb_per_layer_{key}", round(info["stored_bytes_per_layer_max"] / 1e9, 3))
            ctx.note(f"base-trajectory VI on the {grid_name} grid: one t layer at a time from the last "
                     "(layer_axis=2) by policy iteration, the fixed point of the global sweeps with one layer's "
                     "successors stored instead of 37.8 GB; i_th (Remark 2.8) has no effect there")
        if grid_name == "nominal-1u" and "bt" in results:  # the same layer form where the stored sweeps also run
            lay = base_trajectory_vi(problem, grid, base_control=base, eps=1e-3, layer_axis=2, layer_solve="policy")
            ctx.metric("exit_bt_layers_nominal_1u", simulate(problem, lay.policy(), X0, 5000).exit_time)
            ctx.metric("bt_layers_vs_sweeps_max_abs_diff_nominal_1u",
                       round(float(np.max(np.abs(np.asarray(lay.values) - results["bt"].values))), 4))
            ctx.note("bt_layers_vs_sweeps_max_abs_diff_nominal_1u: the layer form's fixed point against the stored "
                     f"sweeps, whose pairs are frozen after i_th = {i_th} sweeps (Remark 2.8) and left short where "
                     "the sweeps converge slowly (the last t layer, the stationary problem)")
        results["vi"] = value_iteration(problem, grid, initial=0.0, eps=1e-3, max_iter=20_000,
                                        progress=ctx.progress)
        for name in ("bt", "vi"):
            if name not in results:
                _not_run(ctx, name, key)
                continue
            r = results[name]
            tr = simulate(problem, r.policy(), X0, 5000)
            v0 = float(r.value_function()(X0))
            ctx.metric(f"exit_{name}_{key}", tr.exit_time)
            ctx.metric(f"delta_v_{name}_{key}", round(delta_v_dis(v0, tr.exit_time), 3))
            ctx.metric(f"tcomp_s_{name}_{key}", round(r.wall_time, 2))
            ctx.metric(f"iterations_{name}_{key}", r.iterations)
            ctx.metric(f"status_{name}_{key}", r.status)
            vf = r.value_function()
            curves[(key, name)] = (tr.states, vf(tr.states))
    _layered_against_global(ctx, cfg["steps_grid"], cfg["layered_on_nominal"])
    if ctx.quick:
        ctx.note("quick mode: the dense grid is not run (its keys None), the two-control grid is a coarse one "
                 "(numbers not comparable), the layer pass runs on the small grid only")
    _figures(ctx, curves)


def _not_run(ctx, name, key):
    """The keys of a solver not run on a grid, as None (every key a run writes, its status too)."""
    for k in ("exit", "delta_v", "tcomp_s", "iterations", "status"):
        ctx.metric(f"{k}_{name}_{key}", None)


def _layered_against_global(ctx, steps_grid, on_nominal=True):
    """Both solver paths for the time-augmented problem: on the nominal grid and on a grid of one time step per
    layer (where the backward layer pass needs about one sweep per layer)."""
    from ..grid import Grid, gd

    problem = vdp2_problem("1u")
    q1, q2, nt = steps_grid
    fine_t = Grid([gd(1.0, 2.0, q1), gd(1.0, 2.0, q2), np.arange(0.0, float(nt))])
    grids = (("nominal_1u", vdp2_grid("nominal-1u")), ("steps_1u", fine_t))
    for label, grid in grids[0 if on_nominal else 1:]:
        lay = layered_value_iteration(problem, grid, 2, eps=1e-3)
        glob = value_iteration(problem, grid, initial=0.0, eps=1e-3, max_iter=20_000, sweep="inplace")
        ctx.metric(f"layered_equivalent_sweeps_{label}", lay.info["equivalent_global_sweeps"])
        ctx.metric(f"global_inplace_sweeps_{label}", glob.iterations)
        ctx.metric(f"layered_s_{label}", round(lay.wall_time, 2))
        ctx.metric(f"global_inplace_s_{label}", round(glob.wall_time, 2))
        ctx.metric(f"layered_global_max_abs_diff_{label}", round(float(np.max(np.abs(lay.values - glob.values))), 4))
        ctx.metric(f"exit_layered_{label}", simulate(problem, lay.policy(), X0, 5000).exit_time)
        ctx.metric(f"exit_global_{label}", simulate(problem, glob.policy(), X0, 5000).exit_time)
    ctx.settings.update(layer_grid=list(fine_t.shape))


def _coarse_2u():
    from ..grid import Grid, gd

    return Grid([gd(1.0, 2.0, 6), gd(1.0, 2.0, 6), gd(0.0, 1000.0, 10)])


def _figures(ctx, curves):
    for tag, fig_name in (("1u", "figure_2_10"), ("2u", "figure_2_11")):
        runs = [{"label": f"{'base-trajectory' if name == 'bt' else 'conventional'} VI, {key.split('_')[0]}",
                 "states": states[:, :3], "values": values}
                for (key, name), (states, values) in curves.items() if key.endswith(tag)]
        ctx.figure(fig_name, draw_trajectories, runs=runs,
                   title=f"{fig_name.replace('_', ' ').title()} (VDP 2, {tag})")


def draw_trajectories(d):
    """Figures 2.10-2.11: the closed-loop trajectories and F_dis along them."""
    from ._plot import finish_phase_plane, plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(5.5, 7))
    for run in d["runs"]:
        states = np.asarray(run["states"], dtype=float)
        a1.plot(states[:, 0], states[:, 1], lw=0.8, label=f"{run['label']} (tau = {len(states) - 1})")
        a2.plot(states[:, 2], run["values"], lw=0.8, label=run["label"])
    finish_phase_plane(a1, (1, 1), (2, 2), "k--", fontsize=7)
    a2.set_xlabel("t [steps]")
    a2.set_ylabel("F_dis along the trajectory")
    a2.legend(fontsize=7)
    a1.set_title(d["title"])
    return fig


register(Study("vdp2", "2.6.3.1", "van der Pol oscillator 2: base-trajectory VI against conventional VI",
               REFERENCE, run, MODES))
