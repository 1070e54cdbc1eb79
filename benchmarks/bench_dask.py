"""Scale-out on a Dask LocalCluster (dcoc.parallel) against the local kernels, in the same process: a Monte Carlo
(acc-dp's policy), a Monte Carlo of a tree SMPC (a MILP per step), a gain sweep (leo1's), the base-trajectory
level pass (geo-ns, start states sharded) and the Jacobi sweep of a sharded operator (LEO 1, slabs of the first
axis with halo exchange). Each line gives the local time (numba on 1 and on all threads), the time on 1 and on 2
workers (one thread each), the ratio, whether the results are bit-identical, the values moved and the peak memory
of this process and of each worker.

    python benchmarks/bench_dask.py [--repeats 3] [--size small|medium] [--only monte-carlo|gain-sweep|...]

The scaling rule printed for the sharded sweep: t(N) = c / N + l + 8 B(N) / r, with c the compute time of one sweep
on one worker, l the per-sweep latency (one task per shard, measured from the 1- and 2-worker times), B(N) the
values moved per sweep (halos out, slabs back: about |V| (2 + 2 (N - 1) h) for slabs whose successors reach h of
a slab into the next) and r the transfer rate; on one machine all workers share its cores and memory bus.
"""

from __future__ import annotations

import argparse
import os
import resource

import numpy as np
from _timing import median_time, peak_mb

from dcoc import kernels
from dcoc.dp import value_iteration
from dcoc.dp.base_trajectory import base_trajectory_vi
from dcoc.dp.stochastic import stochastic_value_iteration
from dcoc.grid import Grid, gd
from dcoc.models import acc
from dcoc.models.geo_ns import GeoNSModel
from dcoc.models.leo import leo_grid, leo_problem
from dcoc.montecarlo import monte_carlo
from dcoc.operator import build_operator
from dcoc.parallel import DaskBackend, LocalExecutor, ShardedOperator, use_cluster
from dcoc.parallel.executor import DaskExecutor

ACC_W0 = int(np.argmin(np.abs(acc.LEAD_SPEEDS - acc.CUT_IN_SPEED)))  # acc-dp's initial lead speed
SIZES = {"small": {"smpc_runs": 8, "smpc_N": 30, "smpc_steps": 40, "mc_runs": 400, "leo": (16, 8, 6, 5),
                   "gains": [1.0, 1.25, 1.5, 1.75], "geo": (11, 11, 11, 40), "sweep": (60, 24, 16, 8), "sweeps": 20},
         "medium": {"smpc_runs": 16, "smpc_N": 100, "smpc_steps": 60, "mc_runs": 2000, "leo": (30, 12, 10, 6),
                    "gains": [0.75, 1.0, 1.25, 1.5], "geo": (15, 15, 11, 60), "sweep": (90, 30, 20, 10),
                    "sweeps": 20}}


def _worker_rss(executor) -> str:
    if not isinstance(executor, DaskExecutor):
        return ""
    rss = executor.client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return ", worker peak RSS " + " / ".join(f"{v:.0f}" for v in rss.values()) + " MB"


def _line(name, local1, local_all, times, same, extra=""):
    t1, t2 = times
    print(f"{name}: local {local1:.3f} s (1 thread) / {local_all:.3f} s ({kernels.get_backend('numba').threads()} "
          f"threads); 1 worker {t1:.3f} s, 2 workers {t2:.3f} s (2 vs 1 worker {t1 / t2:.2f}x, 2 workers vs local "
          f"all threads {local_all / t2:.2f}x); bit-identical: {same}{extra}")


def _local_both(fn, repeats):
    backend = kernels.get_backend("numba")
    n = backend.threads()
    backend.set_threads(1)
    try:
        one = median_time(fn, repeats)
    finally:
        backend.set_threads(n)
    return one, median_time(fn, repeats)


def bench_monte_carlo(cfg, repeats):
    problem = acc.acc_problem()
    policy = stochastic_value_iteration(problem, acc.acc_grid(), sweep="jacobi", max_iter=20_000).policy()
    run = (lambda: monte_carlo(problem, policy, acc.acc_x0(), ACC_W0, runs=cfg["mc_runs"], seed=4, max_steps=20_000))
    ref = run()
    local1, local_all = _local_both(run, repeats)
    times, same = [], True
    for n in (1, 2):
        with use_cluster("local", workers=n) as ex:
            times.append(median_time(run, repeats))
            same &= bool(np.array_equal(run().exit_times, ref.exit_times))
            rss = _worker_rss(ex)
    _line(f"Monte Carlo ({cfg['mc_runs']} runs of acc-dp's policy)", local1, local_all, times, same,
          f"; mean {ref.mean:.1f} steps{rss}; peak here {peak_mb(run):.1f} MB")


def bench_smpc_monte_carlo(cfg, repeats):
    """Runs of a controller that solves a tree MILP every step (vectorized = False): each run costs seconds."""
    from dcoc.models import smpc_example as S
    from dcoc.smpc import SMPCController

    x0 = np.append(S.X0, 0.0)
    made = []

    def run():
        ctl = SMPCController(S.linear_model(), S.chain(), cfg["smpc_N"], t_max=10.0, E=S.E,
                             state_map=_smpc_state_map)
        made.append(ctl)
        return monte_carlo(S.plant(), ctl, x0, S.W0, runs=cfg["smpc_runs"], seed=5, max_steps=cfg["smpc_steps"])

    ref = run()
    local1, local_all = _local_both(run, repeats)
    times, same = [], True
    for n in (1, 2):
        with use_cluster("local", workers=n):
            times.append(median_time(run, repeats))
            same &= bool(np.array_equal(run().exit_times, ref.exit_times))
            same &= made[-1].timing()["steps"] == int(ref.exit_times.sum())  # every step's record came back
    _line(f"SMPC Monte Carlo ({cfg['smpc_runs']} runs of N = {cfg['smpc_N']} tree MILPs, up to "
          f"{cfg['smpc_steps']} steps)", local1, local_all, times, same, f"; mean {ref.mean:.1f} steps")


def _smpc_state_map(x):
    return x[:2], x[2]


def bench_gain_sweep(cfg, repeats):
    problem, grid = leo_problem(), leo_grid(cfg["leo"])
    op, _ = build_operator(problem, grid, beyond_grid="zero")

    def solve(k, operator):
        return value_iteration(operator.problem, operator.grid, gain=k, initial="exit-sets", eps=1e-3,
                               max_iter=60_000, operator=operator).values

    run = (lambda ex: ex.map(solve, cfg["gains"], operator=op))
    ref = run(LocalExecutor())
    local1, local_all = _local_both(lambda: run(LocalExecutor()), repeats)
    times, same = [], True
    for n in (1, 2):
        with use_cluster("local", workers=n) as ex:
            times.append(median_time(lambda: run(ex), repeats))
            same &= all(np.array_equal(a, b) for a, b in zip(run(ex), ref))
    _line(f"gain sweep ({len(cfg['gains'])} VIs of leo1 on {grid.shape})", local1, local_all, times, same)


def bench_level_pass(cfg, repeats):
    model = GeoNSModel()
    problem = model.problem()
    a, b, c, d = cfg["geo"]
    grid = Grid([gd(-7400.0, 7400.0, a), gd(-0.65, 0.65, b), np.arange(float(c)), gd(0.0, 120000.0, d)])
    run = (lambda backend: base_trajectory_vi(problem, grid, stage_axis=2, backend=backend))
    ref = run("numba")
    local1, local_all = _local_both(lambda: run("numba"), repeats)
    times, same, sent = [], True, 0
    for n in (1, 2):
        with use_cluster("local", workers=n) as ex:
            backend = DaskBackend(ex, min_states=1)
            times.append(median_time(lambda: run(backend), repeats))
            same &= bool(np.array_equal(run(backend).values, ref.values))
            sent = backend.values_sent
            backend.release()
    switches, longest = ref.info["switch_controls"], ref.info["longest_base_trajectory"]
    _line(f"level pass (geo-ns {grid.shape}, {grid.size} start states)", local1, local_all, times, same,
          f"; per start state <= {longest} base steps x {switches} switches x {2 ** grid.ndim} corners; "
          f"{sent} values sent to 2 workers over {repeats + 2} passes (each level's new values to each worker; "
          f"the values of one pass: {grid.size})")


def bench_sharded_sweep(cfg, repeats):
    problem, grid = leo_problem(), leo_grid(cfg["sweep"])
    n_sweeps = cfg["sweeps"]
    solve = (lambda op: value_iteration(problem, grid, gain=1.0, initial="exit-sets", eps=1e-12, max_iter=n_sweeps,
                                        operator=op))
    local, _ = build_operator(problem, grid, kind="stencil", beyond_grid="zero")
    ref = solve(local)
    local1, local_all = _local_both(lambda: solve(local), repeats)
    times, same, moved = [], True, {}
    for n in (1, 2):
        with use_cluster("local", workers=n) as ex:
            op = ShardedOperator(problem, grid, beyond_grid="zero")
            times.append(median_time(lambda: solve(op), repeats) / n_sweeps)
            same &= bool(np.array_equal(solve(op).values, ref.values))
            moved[n] = op.values_moved
            rss = _worker_rss(ex)
            op.close()
    local1, local_all = local1 / n_sweeps, local_all / n_sweeps
    _line(f"sharded Jacobi sweep (LEO {grid.shape}, {grid.size} states, per sweep)", local1, local_all, times, same,
          f"; values moved per sweep {moved[1]} (1 worker) / {moved[2]} (2 workers){rss}")
    t1, t2 = times
    c, lat = 2 * (t1 - t2), 2 * t2 - t1  # t(N) = c / N + l through the two points
    print(f"  scaling rule from these two points: t(N) = {c:.4f} / N + {lat:.4f} s per sweep "
          f"(moved values {moved[2]} at N = 2; on N machines add 8 B(N) / r for a network rate r)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--size", choices=list(SIZES), default="small")
    ap.add_argument("--only", choices=["monte-carlo", "smpc-monte-carlo", "gain-sweep", "level-pass",
                                       "sharded-sweep"], default=None)
    args = ap.parse_args()
    cfg = SIZES[args.size]
    print(f"{os.cpu_count()} cores; medians of {args.repeats} after a warm-up call")
    for name, fn in (("monte-carlo", bench_monte_carlo), ("smpc-monte-carlo", bench_smpc_monte_carlo),
                     ("gain-sweep", bench_gain_sweep),
                     ("level-pass", bench_level_pass), ("sharded-sweep", bench_sharded_sweep)):
        if args.only in (None, name):
            fn(cfg, args.repeats)


if __name__ == "__main__":
    main()
