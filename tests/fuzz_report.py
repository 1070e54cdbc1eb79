"""Count the outcomes of generated bad and edge-case inputs per public API: a result, a documented error (ValueError
or TypeError with a message) or anything else (another exception type, or a result holding NaN). Not a test:
``python tests/fuzz_report.py [CASES]`` prints the table (the same seed, so the same cases, on any version)."""

from __future__ import annotations

import collections
import sys
import tempfile
from pathlib import Path

import numpy as np

import dcoc
from dcoc import Box, FiniteControls, Grid, MarkovChain, Problem, StochasticProblem
from dcoc.mathprog import LinearDCOC, solve_direct

RNG = np.random.default_rng(20261213)
POOL = [0, 1, -1, 2.5, 1e300, -1e-300, float("nan"), float("inf"), -float("inf"), None, True, "3", [1, 2], (),
        np.int64(4), np.float64(0.5), 10**20, [[1.0]], np.array([np.nan])]


def pick():
    return POOL[RNG.integers(len(POOL))]


def drift():
    return Problem(lambda x, u: x + 1.0 - u, Box([0.0], [10.0]), FiniteControls([[0.0], [0.5]]), name="d")


def walk():
    chain = MarkovChain([-1.0, 1.0], [[0.6, 0.4], [0.3, 0.7]])
    return StochasticProblem(lambda x, u, w: x + w, Box([0.0], [8.0]), FiniteControls([[0.0]]), chain)


def capped(v, cap):
    try:
        return cap if float(v) > cap else v
    except (TypeError, ValueError, OverflowError):
        return v


def case(api: str, tmp: Path):
    if api == "gd":
        return dcoc.gd(pick(), pick(), pick())
    if api == "Box":
        return Box([pick(), pick()], [pick(), pick()], atol=pick())
    if api == "FiniteControls":
        return FiniteControls(pick())
    if api == "MarkovChain":
        return MarkovChain([pick(), pick()], [[pick(), pick()], [pick(), pick()]], tol=pick())
    if api == "value_iteration":
        keys = ["gain", "learning_rate", "damping", "eps", "max_iter", "divergence_threshold", "initial",
                "gain_bounds", "memory_limit", "threads"]
        kw = {k: pick() for k in RNG.choice(keys, size=RNG.integers(1, 4), replace=False)}
        kw["max_iter"] = capped(kw.get("max_iter", 50), 200)
        kw["threads"] = capped(kw["threads"], 2) if "threads" in kw else None
        r = dcoc.value_iteration(drift(), Grid([np.arange(11.0)]), **kw)
        return r.values if r.status == "converged" else np.zeros(0)  # diverged / max_iter: reported, not accepted
    if api == "stochastic_value_iteration":
        keys = ["gain", "learning_rate", "damping", "eps", "max_iter", "divergence_threshold", "initial", "operator"]
        kw = {k: pick() for k in RNG.choice(keys, size=RNG.integers(1, 4), replace=False)}
        kw["max_iter"] = capped(kw.get("max_iter", 50), 200)
        r = dcoc.stochastic_value_iteration(walk(), Grid([np.arange(9.0)]), **kw)
        return r.values if r.status == "converged" else np.zeros(0)
    if api == "simulate":
        p = drift()
        pol = dcoc.value_iteration(p, Grid([np.arange(11.0)]), initial=0.0).policy()
        return dcoc.simulate(p, pol, [pick()], capped(pick(), 100), t0=pick(), record_every=pick()).states
    if api == "monte_carlo":
        return dcoc.monte_carlo(walk(), walk_policy(), [capped(pick(), 8)], pick(), runs=capped(pick(), 30),
                                seed=pick(), max_steps=capped(pick(), 50), record=pick()).exit_times
    if api == "load_solution":
        p = drift()
        good = tmp / "good.npz"
        dcoc.value_iteration(p, Grid([np.arange(11.0)]), initial=0.0).save(good)
        raw = bytearray(good.read_bytes())
        k = int(RNG.integers(len(raw)))
        mode = RNG.integers(3)
        bad = tmp / "bad.npz"
        bad.write_bytes(bytes(raw[:k]) if mode == 0 else (bytes(raw[:k]) + bytes([raw[k] ^ 0x5A]) + bytes(raw[k + 1:])
                                                          if mode == 1 else RNG.bytes(k % 300)))
        return dcoc.load_solution(bad, p).value_function.values
    if api == "solve_direct":
        m = LinearDCOC([[1.0]], [[1.0]], Box([-1.0], [1.0]), Box([-0.05], [0.05]), [0.1])
        return solve_direct(m, [pick()], capped(pick(), 20), "milp", tau_lb=capped(pick(), 20)).controls
    raise KeyError(api)


_POLICY = {}


def walk_policy():
    if "p" not in _POLICY:
        _POLICY["p"] = dcoc.stochastic_value_iteration(walk(), Grid([np.arange(9.0)])).policy()
    return _POLICY["p"]


def main(cases: int = 200) -> None:
    apis = ["gd", "Box", "FiniteControls", "MarkovChain", "value_iteration", "stochastic_value_iteration",
            "simulate", "monte_carlo", "load_solution", "solve_direct"]
    print(f"dcoc {dcoc.__version__} from {Path(dcoc.__file__).parent}")
    print(f"{'API':28s} {'cases':>6s} {'result':>7s} {'documented':>11s} {'other':>6s}  other types")
    with tempfile.TemporaryDirectory() as d:
        for api in apis:
            counts, other = collections.Counter(), collections.Counter()
            for _ in range(cases):
                try:
                    out = case(api, Path(d))
                    arr = np.asarray(out, dtype=float) if out is not None else np.zeros(0)
                    counts["result" if np.isfinite(arr).all() else "other"] += 1
                    if not np.isfinite(arr).all():
                        other["NaN accepted"] += 1
                except (ValueError, TypeError) as exc:
                    counts["documented" if str(exc) else "other"] += 1
                except Exception as exc:  # noqa: BLE001 - the point is to count them
                    counts["other"] += 1
                    if "-v" in sys.argv and type(exc).__name__ not in other:
                        import traceback

                        traceback.print_exc()
                    other[type(exc).__name__] += 1
            print(f"{api:28s} {cases:6d} {counts['result']:7d} {counts['documented']:11d} {counts['other']:6d}  "
                  f"{dict(other) if other else ''}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1].isdigit() else 200)
