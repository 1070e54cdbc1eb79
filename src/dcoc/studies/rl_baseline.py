"""Study ``rl-baseline``: what a practitioner would try first, beside DCOC. PPO, and DQN (U is finite in all three),
from stable-baselines3 with its default hyperparameters (:mod:`dcoc.rl`), trained on the environments of vdp-dp
(``dcoc/VDP-v0``, mu = 1), pendulum (``dcoc/Pendulum-v0``) and acc-dp (``dcoc/ACC-v0``), against the DCOC policy
of each study, solved with the study's own settings.

Every controller is evaluated by the same closed-loop engine from the study's initial state: the deterministic
van der Pol by one simulation (all three controllers are deterministic), the stochastic plants by the same Monte
Carlo with the same seed, so the runs of all three controllers see the same random numbers. Exit times are the
mean with the normal 95 % interval; runs still in G at the cap count at the cap (censored, the mean is then a lower
bound). Beside them: the DCOC solve time and the RL training time with its budget of environment steps. The
dissertation has no RL numbers; its DCOC figures are the reference (Table 2.1's 59 steps is printed for mu = 2, the
reading of :mod:`dcoc.models.vdp`; acc-dp's 2591 s used the dissertation's unprinted lead-speed chain).
"""

from __future__ import annotations

import time

import numpy as np

from ..dp import value_iteration
from ..dp.stochastic import stochastic_value_iteration
from ..models import acc
from ..models.pendulum import pendulum_grid, pendulum_problem
from ..models.vdp import X0 as VDP_X0
from ..models.vdp import vdp_grid, vdp_problem
from ..montecarlo import monte_carlo
from ..simulation import simulate
from ._base import Study, StudyRun, register
from ._stochastic import mc_metrics
from .acc_dp import REFERENCE as ACC_REFERENCE
from .vdp_dp import REFERENCE as VDP_REFERENCE

CASES = ("vdp", "pendulum", "acc")
AGENTS = ("ppo", "dqn")
# the DCOC figures of the dissertation, from the studies' own references: Table 2.1 (q0 = 25) and acc-dp
REFERENCE = {"vdp_dcoc_exit_steps": VDP_REFERENCE["exit_time_q25"], "pendulum_dcoc_mean_exit_s": None,
             "acc_dcoc_mean_exit_s": ACC_REFERENCE["mean_exit_time_s"]}
REFERENCE.update({f"vdp_{a}_exit_steps": None for a in AGENTS})
REFERENCE.update({f"{c}_{a}_mean_exit_s": None for c in ("pendulum", "acc") for a in AGENTS})
REFERENCE.update({f"{c}_{a}_train_s": None for c in CASES for a in AGENTS})
REFERENCE.update({f"{c}_dcoc_solve_s": None for c in CASES})
# quick: 512 training steps (PPO's rollout shortened to 128 steps so that it updates), short DP solves
# and Monte Carlo; the exit times then say nothing about either method
MODES = {"full": {"train_steps": 100_000, "train_max_steps": 2000, "ppo": {}, "dqn": {}, "mc_runs": 100,
                  "pendulum_cap_steps": 30_000, "acc_cap_steps": 200_000, "vdp_cap_steps": 2000,
                  "dp_max_iter": 100_000},
         "quick": {"train_steps": 512, "train_max_steps": 200, "ppo": {"n_steps": 128, "batch_size": 32},
                   "dqn": {"learning_starts": 64}, "mc_runs": 5, "pendulum_cap_steps": 300, "acc_cap_steps": 300,
                   "vdp_cap_steps": 2000, "dp_max_iter": 300}}


def _dcoc_policy(case: str, max_iter: int):
    """(problem, policy, solve seconds, iterations) of the study's DCOC policy."""
    from .vdp_dp import VI

    t = time.perf_counter()
    if case == "vdp":
        problem = vdp_problem(1.0)
        res = value_iteration(problem, vdp_grid(25), VI)
    elif case == "pendulum":
        problem = pendulum_problem()
        res = stochastic_value_iteration(problem, pendulum_grid(), learning_rate=0.00375, damping=0.95,
                                         max_iter=max_iter)
    else:
        problem = acc.acc_problem()
        res = stochastic_value_iteration(problem, acc.acc_grid(), sweep="jacobi", max_iter=max_iter)
    return problem, res.policy(), time.perf_counter() - t, res.iterations


def _start(case: str):
    """(x0, w0, Monte-Carlo seed) of the study (vdp-dp, pendulum, acc-dp)."""
    if case == "vdp":
        return VDP_X0, None, None
    if case == "pendulum":
        from .pendulum import W0, X0

        return X0, W0, 2
    from .acc_dp import W0

    return acc.acc_x0(), W0, 4


def run(ctx: StudyRun) -> None:
    from ..rl import train_agent

    cfg = ctx.config
    env_ids = {"vdp": "dcoc/VDP-v0", "pendulum": "dcoc/Pendulum-v0", "acc": "dcoc/ACC-v0"}
    ctx.settings.update(algorithms="stable-baselines3 PPO and DQN, MlpPolicy, default hyperparameters except "
                        "those of config ppo / dqn; VecNormalize on the observations (frozen after training), rewards "
                        "as they are (1 per step)", environments=env_ids, training_seed=0, torch_threads=1,
                        evaluation="the closed-loop engine from the study's x0: one simulation (vdp), the Monte "
                        "Carlo with the study's seed (pendulum 2, acc 4) for every controller")
    figure = {}
    for case in CASES:
        problem, policy, solve_s, iterations = _dcoc_policy(case, cfg["dp_max_iter"])
        ctx.metric(f"{case}_dcoc_solve_s", round(solve_s, 3))
        ctx.metric(f"{case}_dcoc_iterations", iterations)
        controllers = {"dcoc": policy}
        for agent in AGENTS:
            trained = train_agent(env_ids[case], agent.upper(), steps=cfg["train_steps"], seed=0,
                                  train_max_steps=cfg["train_max_steps"], progress=ctx.progress, **cfg[agent])
            ctx.metric(f"{case}_{agent}_train_s", round(trained.train_time_s, 2))
            ctx.metric(f"{case}_{agent}_env_steps", trained.env_steps)
            controllers[agent] = trained
        figure[case] = _evaluate(ctx, case, problem, controllers, cfg)
    ctx.figure("figure_rl_baseline", draw_rl_baseline, cases=figure)
    ctx.note("vdp_dcoc_exit_steps: the DCOC policy of vdp-dp's reading mu = 1 (exit_time_q25_mu1 there); Table 2.1's "
             "59 steps is printed for mu = 2, whose optimum is about 33 steps (see dcoc.models.vdp)")
    ctx.note("acc_dcoc_mean_exit_s: acc-dp's DP on this package's reconstruction of the lead-speed chain (not "
             "printed in the dissertation), so its 2591 s is not expected")
    if ctx.quick:
        ctx.note(f"quick mode: {cfg['train_steps']} training steps and {cfg['mc_runs']} runs capped at "
                 f"{cfg['acc_cap_steps']} steps; the exit times compare nothing")


def _evaluate(ctx, case, problem, controllers, cfg) -> dict:
    """Exit times of every controller from the study's start; the figure's record of the case."""
    x0, w0, seed = _start(case)
    cap = cfg[f"{case}_cap_steps"]
    out = {"unit": "steps" if case == "vdp" else "s", "rows": {}, "runs": 1 if case == "vdp" else cfg["mc_runs"]}
    for name, controller in controllers.items():
        if case == "vdp":  # deterministic: one run
            tau = simulate(problem, controller, x0, cap).exit_time
            ctx.metric(f"vdp_{name}_exit_steps", tau)
            row = {"mean": tau, "ci95": [tau, tau]}
        else:
            mc = monte_carlo(problem, controller, x0, w0, runs=cfg["mc_runs"], seed=seed, max_steps=cap, record=0,
                             progress=ctx.progress)
            mc_metrics(ctx, mc, f"{case}_{name}_mean_exit", dt=problem.dt, unit="_s")
            s = mc.summary(problem.dt)
            row = {"mean": s["mean"], "ci95": list(s["ci95"])}
        row["time_s"] = ctx.metrics[f"{case}_dcoc_solve_s" if name == "dcoc" else f"{case}_{name}_train_s"]
        out["rows"][name] = row
    ctx.settings[f"{case}_evaluation"] = {"x0": np.asarray(x0).tolist(), "w0": w0, "seed": seed, "cap_steps": cap,
                                          "runs": 1 if case == "vdp" else cfg["mc_runs"]}
    return out


def draw_rl_baseline(d):
    from ._plot import plt

    cases = d["cases"]
    fig, axs = plt.subplots(1, len(cases), figsize=(4 * len(cases), 3.8))
    colors = {"dcoc": "k", "ppo": "tab:blue", "dqn": "tab:orange"}
    for ax, (case, c) in zip(np.atleast_1d(axs), cases.items()):
        names = list(c["rows"])
        means = np.array([c["rows"][n]["mean"] for n in names], dtype=float)
        lo = np.maximum([c["rows"][n]["ci95"][0] for n in names], 0.0)  # an exit time is >= 0
        hi = np.array([c["rows"][n]["ci95"][1] for n in names], dtype=float)
        ax.bar(range(len(names)), means, color=[colors[n] for n in names], yerr=[means - lo, hi - means], capsize=4)
        ax.set_xticks(range(len(names)),
                      [f"{n.upper()}\n{'solve' if n == 'dcoc' else 'train'} {c['rows'][n]['time_s']:.0f} s"
                       for n in names], fontsize=8)
        ax.set_ylabel(f"mean first exit time [{c['unit']}]")
        ax.set_xlabel("controller (and its solve or training time)")
        ax.set_title(f"{case} ({c['runs']} run{'s' if c['runs'] > 1 else ''})")
    fig.suptitle("DCOC policy against PPO and DQN (stable-baselines3), same starts and seeds; bars: 95 % interval")
    fig.tight_layout()
    return fig


register(Study("rl-baseline", "(beyond the dissertation)", "PPO and DQN of stable-baselines3 beside the DCOC policy",
               REFERENCE, run, MODES, requires=("rl", "stable_baselines3", "torch", "gymnasium")))
