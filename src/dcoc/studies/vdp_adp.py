"""Study ``vdp-adp``: van der Pol oscillator 1 by ADP with Kriging, Section 2.6.2.1 (Algorithm 2.1): Table 2.2
(exit times and computation times for G~ = GD([1, 1, 0], [3, 3, 1], [3, 3, 3]) union lhs(n_lhs), k = 1.8,
eps = 0.1, V_0 = 1), the ADP curve of Figure 2.6 (iterations against k, n_lhs = 25) and Figure 2.7 (trajectory),
for the printed model (mu = 2) and the variant mu = 1 (``_mu1``), each beside the grid DP (q0 = 25) and the fine
time-indexed DP optimum of ``vdp-dp`` (an ADP policy above that optimum would be a bug).

Beside it, Algorithm 4.1's network ADP (18-12-6-1L, n_train = 2500, n_mb = 50, momentum 0.85, lambda = 5e-4,
k = 1.6, V_0 = 0, the modified stop rule) on the same problem (``exit_time_nn_adp``).

Kriging: SMT's KRG with a linear regression term and the exponential correlation ``abs_exp`` in place of DACE's
``corrlin`` (see :mod:`dcoc.approximators`); theta by maximum likelihood at every fit. Beside it for n_lhs = 25:
``squar_exp``, and DACE's own corrlin (:class:`dcoc.approximators.DaceKriging`, ``_dace_corrlin`` keys). The quick
mode keeps theta fixed (``optimize="never"``, theta = 1) and caps the iterations, so its numbers are a smoke test
only.
"""

from __future__ import annotations

import numpy as np

from ..dp import adp_value_iteration, training_set, value_iteration
from ..approximators import DaceKriging, Kriging, NeuralNetwork
from ..models.vdp import X0, vdp_grid, vdp_problem
from ..simulation import simulate
from ._base import Study, StudyRun, register
from .vdp_dp import VI, draw_figure_2_6, draw_figure_2_7, fine_dp_optimum

NLHS = (15, 25, 35, 45, 55, 65)
_REF = {f"exit_time_nlhs{n}": v for n, v in zip(NLHS, (58, 58, 58, 58, 58, 59))}
_REF.update(tcomp_s_nlhs25=0.52, iterations_adp_fastest=36, gain_adp_fastest=4.2, adp_converges_up_to_k=4.3)
REFERENCE = {**_REF, **{f"{k}_mu1": v for k, v in _REF.items()}}
GRID_A, GRID_B, GRID_Q = [1.0, 1.0, 0.0], [3.0, 3.0, 1.0], [3, 3, 3]
GAIN, EPS = 1.8, 0.1

MODES = {"full": {"gains": np.round(np.arange(0.6, 4.81, 0.2), 2).tolist(), "optimize": "every", "max_iter": 500,
                  "fine_grid_q": 400, "seed": 0, "nn_max_iter": 300},
         "quick": {"gains": [1.8, 4.2], "optimize": "never", "max_iter": 60, "fine_grid_q": 40, "seed": 0,
                   "nn_max_iter": 3}}
# Algorithm 4.1's network and training settings (Section 4.5.4), applied to this deterministic problem
NN = dict(hidden=(18, 12, 6), learning_rate=5e-4, momentum=0.85, batch_size=50)
NN_GAIN, NN_LHS = 1.6, 2473  # 27 grid points + 2473 = n_train = 2500


def _adp(problem, n_lhs, gain, cfg, correlation="abs_exp"):
    """Algorithm 2.1 with SMT's KRG, or with DACE's own form where ``correlation="corrlin"``."""
    X = training_set(GRID_A, GRID_B, GRID_Q, n_lhs, seed=cfg["seed"])
    krg = (DaceKriging(correlation="linear", optimize=cfg["optimize"]) if correlation == "corrlin" else
           Kriging(regression="linear", correlation=correlation, optimize=cfg["optimize"], seed=cfg["seed"]))
    return adp_value_iteration(problem, X, krg, gain=gain, eps=EPS, initial=1.0, max_iter=cfg["max_iter"])


def run(ctx: StudyRun) -> None:
    cfg = ctx.config
    ctx.settings.update(training_grid=dict(a=GRID_A, b=GRID_B, q=GRID_Q), gain_table=GAIN, eps=EPS, initial=1.0,
                        kriging="smt.KRG, poly='linear', corr='abs_exp' (DACE: regpoly1, corrlin)",
                        theta=cfg["optimize"], lhs_seed=cfg["seed"], x0=X0.tolist())
    curves, runs = {}, {}
    for mu, sfx in ((2.0, ""), (1.0, "_mu1")):
        problem = vdp_problem(mu)
        optimum, _ = fine_dp_optimum(mu, cfg["fine_grid_q"], progress=ctx.progress)
        ctx.metric(f"optimum_fine_dp{sfx}", optimum)
        dp = value_iteration(problem, vdp_grid(25), VI)
        ctx.metric(f"exit_time_dp_q25{sfx}", simulate(problem, dp.policy(), X0, 2000).exit_time)
        best = 0
        for n_lhs in NLHS:
            res = _adp(problem, n_lhs, GAIN, cfg)
            traj = simulate(problem, res.policy(), X0, 2000)
            ctx.metric(f"exit_time_nlhs{n_lhs}{sfx}", traj.exit_time)
            ctx.metric(f"tcomp_s_nlhs{n_lhs}{sfx}", res.wall_time)
            ctx.metric(f"iterations_nlhs{n_lhs}{sfx}", res.nit)
            ctx.metric(f"status_nlhs{n_lhs}{sfx}", res.status)
            best = max(best, traj.exit_time)
            if n_lhs == 25:
                runs[f"{mu:g}"] = {"states": traj.states, "controls": traj.controls[:-1, 0], "t": traj.t,
                                   "exit_time": traj.exit_time}
        nn = adp_value_iteration(problem, training_set(GRID_A, GRID_B, GRID_Q, NN_LHS, seed=cfg["seed"]),
                                 NeuralNetwork(**NN, seed=cfg["seed"]), gain=NN_GAIN, eps=EPS, initial=0.0,
                                 batch_size=NN["batch_size"], stop="modified", max_iter=cfg["nn_max_iter"])
        nn_exit = simulate(problem, nn.policy(), X0, 2000).exit_time
        ctx.metric(f"exit_time_nn_adp{sfx}", nn_exit)
        ctx.metric(f"iterations_nn_adp{sfx}", nn.nit)
        ctx.metric(f"status_nn_adp{sfx}", nn.status)
        ctx.metric(f"tcomp_s_nn_adp{sfx}", nn.wall_time)
        best = max(best, nn_exit)
        for corr in ("squar_exp", "corrlin"):  # what the correlation function changes (corrlin: DACE's own form)
            other = _adp(problem, 25, GAIN, cfg, correlation=corr)
            tag = "dace_corrlin" if corr == "corrlin" else corr
            other_exit = simulate(problem, other.policy(), X0, 2000).exit_time
            ctx.metric(f"exit_time_nlhs25_{tag}{sfx}", other_exit)
            ctx.metric(f"iterations_nlhs25_{tag}{sfx}", other.nit)
            best = max(best, other_exit)
        ctx.metric(f"adp_above_optimum{sfx}", bool(best > optimum))
        iters = []
        for k in cfg["gains"]:
            res = _adp(problem, 25, k, cfg)
            iters.append(res.nit if res.success else None)
        curves[f"{mu:g}"] = iters
        ctx.metric(f"iterations_vs_gain_nlhs25{sfx}", iters)
        ok = [(n, k) for n, k in zip(iters, cfg["gains"]) if n is not None]
        ctx.metric(f"iterations_adp_fastest{sfx}", min(ok)[0] if ok else None)
        ctx.metric(f"gain_adp_fastest{sfx}", min(ok)[1] if ok else None)
        upto = None
        for n, k in zip(iters, cfg["gains"]):  # the largest k up to which every gain of the sweep converges
            if n is None:
                break
            upto = k
        ctx.metric(f"adp_converges_up_to_k{sfx}", upto)
    ctx.note("the printed model (mu = 2) has a fine-DP optimum of %s steps, the variant mu = 1 of %s: Table 2.2's "
             "58-59 belong to the latter" % (ctx.metrics["optimum_fine_dp"], ctx.metrics["optimum_fine_dp_mu1"]))
    ctx.figure("figure_2_6_adp", draw_figure_2_6, gains=cfg["gains"], curves=curves,
               title="Figure 2.6 (ADP-Kriging, n_lhs = 25)")
    ctx.figure("figure_2_7_adp", draw_figure_2_7, runs=runs, title="Figure 2.7 (ADP-Kriging, n_lhs = 25)")


register(Study("vdp-adp", "2.6.2.1", "van der Pol oscillator 1, ADP with Kriging", REFERENCE, run, MODES))
