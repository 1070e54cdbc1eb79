"""Study ``rocket-attitude``: attitude control of a spacecraft during a 200-s burn with time-varying mass and
inertia, Section 2.6.4: base-trajectory VI (one exact pass per propellant level, linear interpolation) on the
nominal grid (2.89)-(2.90), the run from omega = theta = 0, m0 = 15.27 kg (Figure 2.15), the discretizations of
Table 2.9 that fit this machine, and the robustness cases of Table 2.10."""

from __future__ import annotations

import numpy as np

from ..dp.base_trajectory import base_trajectory_vi
from ..models.rocket_attitude import DT, T_BURN, THETA_LIMIT, X0, RocketAttitudeModel, RocketParameters, rocket_grid
from ..operator import available_memory
from ..simulation import simulate
from ._base import Study, StudyRun, register

REFERENCE = {"survival_s": 200, "propellant_left_kg": 0.672, "delta_v_criterion": 0.9954, "tcomp_s_nominal": 439,
             "propellant_left_kg_sparse": 0.0, "delta_v_criterion_sparse": 0.986, "tcomp_s_sparse": 183,
             "propellant_left_kg_dense": 0.672, "delta_v_criterion_dense": 0.9988, "tcomp_s_dense": 909,
             "survival_s_plus_10": 200, "propellant_left_kg_plus_10": 0.769, "delta_v_plus_10": 0.9954,
             "survival_s_minus_10": 200, "propellant_left_kg_minus_10": 0.769, "delta_v_minus_10": 0.9954,
             "survival_s_plus_25": 193.2, "delta_v_plus_25": 1.031, "survival_s_minus_25": 185.4,
             "delta_v_minus_25": 1.0742, "survival_s_plus_50": 163.5, "delta_v_plus_50": 1.2186,
             "survival_s_minus_50": 153, "delta_v_minus_50": 1.3025, "survival_s_zero": 145.8, "delta_v_zero": 1.3647}
GRIDS = {"sparse": (25, 14, 36), "nominal": (29, 17, 40), "dense": (32, 20, 45)}
ROBUSTNESS = (("plus_10", 1.1), ("minus_10", 0.9), ("plus_25", 1.25), ("minus_25", 0.75), ("plus_50", 1.5),
              ("minus_50", 0.5), ("zero", 0.0))
BURN_STEPS = int(np.ceil(T_BURN / DT - 1e-9))  # 667: the first step with t > 200 s, the exit of a full burn


def _outcome(ctx, suffix, problem_plant, policy, value_fn, *, dv_key="delta_v_criterion"):
    tr = simulate(problem_plant, policy, X0, BURN_STEPS + 5)
    survived = tr.exit_time >= BURN_STEPS
    t_exit = min(tr.exit_time * DT, T_BURN)
    last = tr.states[-2] if survived else tr.states[-1]  # the state at t = 200 s, or the first one outside G
    ctx.metric(f"survival_s{suffix}", round(t_exit, 1))
    ctx.metric(f"propellant_left_kg{suffix}", round(max(float(last[4]), 0.0), 3))
    ctx.metric(f"{dv_key}{suffix}", round(float(value_fn(X0)) / tr.exit_time, 4))
    return tr

# float32: the grids whose values are stored in single precision (the dense one: 2.95e9 states, 22 GiB in float64,
# 11 GiB in float32); every run also solves CHECK_GRID both ways and reports the difference
MODES = {"full": {"grids": {name: list(GRIDS[name]) for name in ("sparse", "dense", "nominal")},
                  "readings_grid": [11, 9, 16], "float32": ["dense"]},
         "quick": {"grids": {"nominal": [7, 5, 8]}, "readings_grid": None, "float32": []}}  # quick: no readings
CHECK_GRID = (7, 5, 8)


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    model = RocketAttitudeModel()
    problem = model.problem()
    ctx.settings.update(x0=X0.tolist(), dt_s=DT, burn_s=T_BURN, theta_limit=THETA_LIMIT, interpolation="linear",
                        solver="base-trajectory VI, exact per propellant level (stage_axis=4); on grids of 1e7 "
                               "states and more the base trajectories and switches stored once for every level "
                               "(shared_successors) where they fit in memory, each level skipping the "
                               "successors whose bound cannot raise a start's maximum beyond rounding (the "
                               "plain pass's values to within a few units in the last place)",
                        i_th="8 for m >= 0.77 kg (no effect: every level is exact when computed)",
                        c_m=model.params.c_m)
    names = list(cfg["grids"])  # the nominal grid last: its values stay for Table 2.10
    nominal = None
    for name in names:
        n_w, n_th, n_t = cfg["grids"][name]
        grid = rocket_grid(n_w, n_th, 160, n_t)
        dtype = "float32" if name in cfg["float32"] else "float64"
        values_bytes = grid.size * np.dtype(dtype).itemsize
        key = "" if name == "nominal" else f"_{name}"
        ctx.metric(f"values_dtype_{name}", dtype)
        if values_bytes * 1.15 > 0.9 * available_memory():
            ctx.note(f"{name} grid {list(grid.shape)} not run: its {dtype} values alone need "
                     f"{values_bytes / 2**30:.1f} GiB of the {available_memory() / 2**30:.1f} GiB free")
            for k in ("survival_s", "propellant_left_kg", "delta_v_criterion"):
                ctx.metric(f"{k}{key}", None)
            ctx.metric(f"tcomp_s_{name}", None)
            ctx.metric(f"shared_successors_{name}", None)
            continue
        res = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=BURN_STEPS + 5, values=dtype,
                                 **ctx.solve_options(f"values_{name}"))
        ctx.metric(f"grid_{name}", list(grid.shape))
        ctx.metric(f"tcomp_s_{name}", round(res.wall_time, 1))
        ctx.metric(f"shared_successors_{name}", bool(res.info["shared_successors"]))
        ctx.metric(f"longest_base_trajectory_steps_{name}", res.info["longest_base_trajectory"])
        tr = _outcome(ctx, key, problem, res.policy(), res.value_function())
        if name == "nominal":
            nominal = (res, tr)
        else:
            del res
    res, tr = nominal
    policy, vf = res.policy(), res.value_function()
    for label, scale in ROBUSTNESS:  # the nominal policy on plants with scaled disturbances (Table 2.10)
        plant = RocketAttitudeModel(RocketParameters(scale=scale)).problem()
        _outcome(ctx, f"_{label}", plant, policy, vf, dv_key="delta_v")
    if cfg["readings_grid"] is not None:
        _readings(ctx, cfg["readings_grid"])
    _single_precision(ctx, problem, nominal)
    if ctx.quick:
        for k in ("survival_s", "propellant_left_kg", "delta_v_criterion", "tcomp_s", "values_dtype",
                  "shared_successors"):
            for name in ("sparse", "dense"):
                ctx.metric(f"{k}_{name}", None)
        ctx.note("quick mode: a 7 x 7 x 5 x 5 x 160 x 8 grid replaces the nominal one, the sparse and dense grids "
                 "and the readings comparison are not run (keys filled, numbers not comparable)")
    _figure(ctx, tr, vf)


def _single_precision(ctx, problem, nominal):
    """What float32 values change: CHECK_GRID solved with float64 and with float32 values, the largest difference
    of the values and whether the run from x0 is the same (every step's control); the same for the shared
    successors (their float32 fractions) against the per-level simulation. ``nominal`` (result, run) is
    the float64 solve already made where the nominal grid is CHECK_GRID (quick mode)."""
    grid = rocket_grid(CHECK_GRID[0], CHECK_GRID[1], 160, CHECK_GRID[2])

    def solve(values):
        res = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=BURN_STEPS + 5, values=values)
        return res, simulate(problem, res.policy(), X0, BURN_STEPS + 5)

    reuse = nominal[0].grid.shape == grid.shape and nominal[0].values.dtype == np.float64
    (r64, tr64), (r32, tr32) = (nominal if reuse else solve("float64")), solve("float32")
    ctx.metric("float32_check_grid", list(grid.shape))
    ctx.metric("float32_max_value_difference_steps",
               float(np.max(np.abs(r64.values - r32.values.astype(np.float64)))))
    ctx.metric("float32_same_run_from_x0", bool(tr64.exit_time == tr32.exit_time
                                                 and np.array_equal(tr64.controls, tr32.controls, equal_nan=True)))
    # what the shared successors (float32 fractions, the form the large grids run) change, on the same grid
    rsh = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=BURN_STEPS + 5, shared_successors=True)
    trsh = simulate(problem, rsh.policy(), X0, BURN_STEPS + 5)
    ctx.metric("shared_successors_max_value_difference_steps", float(np.max(np.abs(r64.values - rsh.values))))
    ctx.metric("shared_successors_same_run_from_x0", bool(tr64.exit_time == trsh.exit_time and np.array_equal(
        tr64.controls, trsh.controls, equal_nan=True)))


def _readings(ctx, shape):
    """The printed (2.79)-(2.80) against the form derived from (A.12) (model docstring), on one reduced grid."""
    n_w, n_th, n_t = shape
    grid = rocket_grid(n_w, n_th, 160, n_t)
    ctx.metric("readings_grid", list(grid.shape))
    for reading, tag in (("printed", "printed"), ("A.12", "a12")):
        problem = RocketAttitudeModel(RocketParameters(reading=reading)).problem()
        res = base_trajectory_vi(problem, grid, stage_axis=4, max_steps=BURN_STEPS + 5)
        _outcome(ctx, f"_reduced_{tag}", problem, res.policy(), res.value_function())


def _figure(ctx, tr, vf):
    ctx.figure("figure_2_15", draw_figure_2_15, states=tr.states, controls=tr.controls[:-1],
               values_s=vf(tr.states) * DT)


def draw_figure_2_15(d):
    from ._plot import plt

    states, controls = np.asarray(d["states"], dtype=float), np.asarray(d["controls"], dtype=float)
    fig, axs = plt.subplots(2, 2, figsize=(9, 7))
    th = np.linspace(0, 2 * np.pi, 200)
    axs[0, 0].plot(THETA_LIMIT * np.cos(th), THETA_LIMIT * np.sin(th), "r-", lw=0.8, label="bound of G")
    axs[0, 0].plot(states[:, 2], states[:, 3], lw=0.8, label="closed loop")
    axs[0, 0].set_aspect("equal")
    axs[0, 0].xaxis.set_major_locator(plt.MaxNLocator(4))
    axs[0, 0].set_xlabel("theta1 [rad]")
    axs[0, 0].set_ylabel("theta2 [rad]")
    axs[0, 0].legend(fontsize=7, loc="upper right")
    t = states[:, 5]
    axs[0, 1].plot(t, states[:, 4])
    axs[0, 1].set_xlabel("t [s]")
    axs[0, 1].set_ylabel("propellant m [kg]")
    axs[1, 0].step(t[:-1], controls[:, 0], where="post", lw=0.8, label="u1")
    axs[1, 0].step(t[:-1], controls[:, 1], where="post", lw=0.8, label="u2")
    axs[1, 0].set_xlabel("t [s]")
    axs[1, 0].set_ylabel("control moment [Nm]")
    axs[1, 0].legend(fontsize=7)
    axs[1, 1].plot(t, d["values_s"])
    axs[1, 1].set_xlabel("t [s]")
    axs[1, 1].set_ylabel("F_dis along the run [s]")
    fig.suptitle("Figure 2.15 (spacecraft attitude control, nominal disturbances)")
    return fig


register(Study("rocket-attitude", "2.6.4", "attitude control during a burn with time-varying mass and inertia",
               REFERENCE, run, MODES))
