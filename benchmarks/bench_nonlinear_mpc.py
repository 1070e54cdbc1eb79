"""Section 3.4.2: per-step times of the LP-based MPC (Algorithm 3.3) on the nonlinear plants of attitude-rw and
geo-mpc, with the HiGHS model kept between steps against rebuilding every LP (same process, same runs), and the
NLP (3.17) solve times (IPOPT through CasADi) against the dissertation's fmincon times, as ratios.

Dissertation (MATLAB 2015a, i5-6300 laptop): attitude MPC mean / worst 0.01 / 0.08 s (one wheel), 0.05 / 0.22 s
(two); GEO MPC mean 1.4 s, worst 16 s; NLP 49.9 s (one wheel), 136 s (two), 461 s (three), 53 min (GEO).

    python benchmarks/bench_nonlinear_mpc.py [--runs 3] [--geo-steps 40]
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc

import numpy as np

from dcoc.mathprog import nlp_iter
from dcoc.models.attitude_rw import attitude_rw_models
from dcoc.models.geo_station import X0_CONTINUOUS, GeoStation, geo_station_models
from dcoc.mpc import lp_mpc


def _mpc_stats(run, runs):
    out = {}
    for reuse in (True, False):
        means, worst, exits = [], [], set()
        for _ in range(runs):
            r = run(reuse)
            means.append(r.mean_step_time)
            worst.append(r.max_step_time)
            exits.add(r.exit_time)
        tracemalloc.start()
        run(reuse)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        out[reuse] = (statistics.median(means), float(np.max(worst)), sorted(exits), peak)
    return out


def _report(name, stats, runs, ref):
    print(f"{name}; dissertation mean / worst {ref[0]:g} / {ref[1]:g} s")
    for reuse, label in ((True, "model kept"), (False, "rebuilt   ")):
        m, w, ex, pk = stats[reuse]
        print(f"  {label}: mean step {1e3 * m:9.2f} ms (median of {runs} runs), worst {1e3 * w:9.2f} ms, "
              f"exit {ex}, peak {pk:.1f} MB")
    print(f"  rebuild / kept: {stats[False][0] / stats[True][0]:.2f}x; dissertation / ours (kept): mean "
          f"{ref[0] / stats[True][0]:.1f}x, worst {ref[1] / stats[True][1]:.1f}x")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--geo-steps", type=int, default=40)
    args = ap.parse_args()
    for p, ref_mpc, ref_nlp in ((1, (0.01, 0.08), 49.9), (2, (0.05, 0.22), 136.0), (3, (0.14, 1.12), 461.0)):
        sc, model, linear = attitude_rw_models(p)
        weight = 0.001 if p == 3 else 0.005

        def run(reuse, sc=sc, model=model, linear=linear, weight=weight):
            return lp_mpc(linear, sc.x0(), 25, G_tight=sc.G(tightened=True), N_recover=5, N_ub=200, tau_lb0=100,
                          weight=weight, plant=model.step, plant_in_G=model.in_G, reuse=reuse)

        _report(f"attitude-rw, {p} wheel(s), MPC-Discrete-Time", _mpc_stats(run, args.runs), args.runs, ref_mpc)
        times = []
        for _ in range(args.runs):
            t = time.perf_counter()
            nlp = nlp_iter(model, sc.x0(), linear, 25)
            times.append(time.perf_counter() - t)
        med = statistics.median(times)
        print(f"  NLP-iter: {med:.2f} s (median of {args.runs}), exit {nlp.exit_time}; fmincon {ref_nlp:g} s: "
              f"{ref_nlp / med:.0f}x")
    station = GeoStation()
    model, linear = geo_station_models(station, args.geo_steps + 700)

    def geo_run(reuse):
        return _geo_prefix(linear, model, station, reuse, args.geo_steps)

    _report(f"geo-mpc, first {args.geo_steps} steps of MPC-Discrete-Time", _mpc_stats(geo_run, 1), 1, (1.4, 16.0))
    t = time.perf_counter()
    nlp = nlp_iter(model, X0_CONTINUOUS, linear, 30, lp_weight=0.005)
    dt = time.perf_counter() - t
    print(f"  NLP-iter (GEO): {dt:.1f} s, exit {nlp.exit_time}; fmincon 3180 s: {3180 / dt:.0f}x")


class _Prefix:
    """The step times of the first steps of a closed loop (a long GEO run is cut where the timing is stable)."""

    def __init__(self, step_times, exit_time):
        self.step_times = np.asarray(step_times)
        self.mean_step_time = float(np.mean(self.step_times))
        self.max_step_time = float(np.max(self.step_times))
        self.exit_time = exit_time


def _geo_prefix(linear, model, station, reuse, steps):
    from dcoc.mpc import LPMPCController

    ctl = LPMPCController(linear, 30, G_tight=station.G(tightened=True), N_recover=5, N_ub=600, tau_lb0=300,
                          weight=0.005, reuse=reuse)
    x = X0_CONTINUOUS.copy()
    ctl.reset(x)
    times = []
    for t in range(steps):
        t0 = time.perf_counter()
        u = ctl.control(x, t)
        times.append(time.perf_counter() - t0)
        x = model.step(x, u, t)
    return _Prefix(times, f">= {steps} (cut)")


if __name__ == "__main__":
    main()
