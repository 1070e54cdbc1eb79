"""Property-based fuzzing of the public API (issue 18): for generated bad and edge-case inputs every call ends in a
result or in a documented error, a ValueError or TypeError (SolutionFileError is a ValueError) whose message names
what was wrong, never another exception type or a silently accepted NaN. A small budget runs by default; set
DCOC_FUZZ_EXAMPLES (e.g. 2000) for a longer run, as the slow suite does."""

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dcoc
from dcoc import (
    Box,
    FiniteControls,
    Grid,
    MarkovChain,
    Problem,
    StochasticProblem,
    gd,
    monte_carlo,
    simulate,
    stochastic_value_iteration,
    value_iteration,
)
from dcoc.mathprog import LinearDCOC, lp_iter, milp_iter, solve_direct

EXAMPLES = int(os.environ.get("DCOC_FUZZ_EXAMPLES", "25"))
# the default budget runs the same cases every time (a CI run cannot turn red by chance); longer runs explore
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck),
                derandomize="DCOC_FUZZ_EXAMPLES" not in os.environ)
DOCUMENTED = (ValueError, TypeError, MemoryError)  # MemoryError: a valid request too large to allocate

weird_numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**20, 10**20),
                          st.just(True), st.just(None), st.text(max_size=3), st.just([1, 2]),
                          st.just(np.float64("nan")), st.just(np.int64(3)))
counts = st.one_of(st.integers(-3, 40), st.floats(allow_nan=True, allow_infinity=True), st.just(None),
                   st.just(2.5), st.just("7"), st.just(10**30))


def _outcome(fn, *args, **kwargs):
    """'ok' or 'error'; anything but a documented error fails the test. Errors must say something."""
    try:
        out = fn(*args, **kwargs)
    except MemoryError:
        return "error"
    except DOCUMENTED as exc:
        assert str(exc), f"{type(exc).__name__} without a message from {fn.__name__}"
        return "error"
    return out


def _drift():
    return Problem(lambda x, u: x + 1.0 - u, Box([0.0], [10.0]), FiniteControls([[0.0], [0.5]]), name="d")


@FUZZ
@given(a=weird_numbers, b=weird_numbers, q=counts)
def test_gd(a, b, q):
    out = _outcome(gd, a, b, q)
    if not isinstance(out, str):
        assert np.isfinite(out).all() and out.ndim == 1 and len(out) == int(q)


@FUZZ
@given(lo=st.lists(weird_numbers, min_size=0, max_size=3), hi=st.lists(weird_numbers, min_size=0, max_size=3),
       atol=weird_numbers)
def test_box(lo, hi, atol):
    _outcome(Box, lo, hi, atol=atol)


@FUZZ
@given(pts=st.one_of(st.lists(st.lists(weird_numbers, min_size=0, max_size=2), max_size=4), weird_numbers))
def test_finite_controls(pts):
    _outcome(FiniteControls, pts)


@FUZZ
@given(values=st.lists(weird_numbers, max_size=3),
       P=st.lists(st.lists(weird_numbers, max_size=3), max_size=3), tol=weird_numbers)
def test_markov_chain(values, P, tol):
    out = _outcome(MarkovChain, values, P, tol=tol)
    if not isinstance(out, str):
        assert np.allclose(out.P.sum(axis=1), 1.0, atol=1e-6) and np.all(out.P >= 0)


@FUZZ
@given(kw=st.fixed_dictionaries({}, optional={
    "gain": weird_numbers, "learning_rate": weird_numbers, "damping": weird_numbers, "eps": weird_numbers,
    "max_iter": counts, "divergence_threshold": weird_numbers, "sweep": st.sampled_from(["jacobi", "x", 3]),
    "initial": weird_numbers, "gain_bounds": st.one_of(st.just((0.5, 2.0)), st.lists(weird_numbers, max_size=3)),
    "beyond_grid": st.sampled_from(["clamp", "zero", "nope"]), "backend": st.sampled_from(["numba", "numpy", "x"]),
    "hold_k0": st.sampled_from([True, False, None]), "memory_limit": counts, "threads": counts}))
def test_value_iteration_settings(kw):
    kw.setdefault("max_iter", 50)
    if isinstance(kw.get("max_iter"), (int, float)) and not isinstance(kw["max_iter"], bool) \
            and math.isfinite(kw["max_iter"]) and kw["max_iter"] > 200:
        kw["max_iter"] = 200
    if isinstance(kw.get("threads"), (int, float)) and not isinstance(kw["threads"], bool) \
            and math.isfinite(kw["threads"]) and kw["threads"] > 2:
        kw["threads"] = 2
    out = _outcome(value_iteration, _drift(), Grid([np.arange(11.0)]), **kw)
    if not isinstance(out, str):
        assert out.status in dcoc.Status.__members__.values()
        assert out.status != "converged" or np.isfinite(out.values).all()


@FUZZ
@given(kw=st.fixed_dictionaries({}, optional={
    "gain": weird_numbers, "learning_rate": weird_numbers, "damping": weird_numbers, "eps": weird_numbers,
    "max_iter": counts, "divergence_threshold": weird_numbers, "initial": weird_numbers,
    "operator": st.sampled_from([None, "stencil", 3])}))
def test_stochastic_value_iteration_settings(kw):
    chain = MarkovChain([-1.0, 1.0], [[0.6, 0.4], [0.3, 0.7]])
    p = StochasticProblem(lambda x, u, w: x + w, Box([0.0], [8.0]), FiniteControls([[0.0]]), chain)
    mi = kw.get("max_iter", 50)
    if isinstance(mi, (int, float)) and not isinstance(mi, bool) and math.isfinite(mi) and mi > 200:
        kw["max_iter"] = 200
    _outcome(stochastic_value_iteration, p, Grid([np.arange(9.0)]), **kw)


@FUZZ
@given(x0=st.one_of(st.lists(weird_numbers, max_size=3), weird_numbers), max_steps=counts, t0=counts,
       record_every=counts, compiled=st.sampled_from([None, True, False]))
def test_simulate(x0, max_steps, t0, record_every, compiled):
    p = _drift()
    pol = value_iteration(p, Grid([np.arange(11.0)]), initial=0.0).policy()
    if isinstance(max_steps, (int, float)) and not isinstance(max_steps, bool) and math.isfinite(max_steps) \
            and max_steps > 100:
        max_steps = 100
    _outcome(simulate, p, pol, x0, max_steps, t0=t0, record_every=record_every, compiled=compiled)


@FUZZ
@given(x0=st.one_of(st.lists(weird_numbers, max_size=2), weird_numbers), w0=st.one_of(counts, weird_numbers),
       runs=counts, seed=st.one_of(counts, weird_numbers), max_steps=counts, record=counts)
def test_monte_carlo(x0, w0, runs, seed, max_steps, record):
    chain = MarkovChain([-1.0, 1.0], [[0.6, 0.4], [0.3, 0.7]])
    p = StochasticProblem(lambda x, u, w: x + w, Box([0.0], [8.0]), FiniteControls([[0.0]]), chain)
    capped = [v if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 50)
              else 50 for v in (runs, max_steps)]
    _outcome(monte_carlo, p, lambda x, t, w: np.zeros((len(x), 1)), x0, w0, runs=capped[0], seed=seed,
             max_steps=capped[1], record=record)


@FUZZ
@given(data=st.binary(max_size=300), cut=st.integers(0, 10_000), flip=st.integers(0, 10_000))
def test_loading_damaged_files(tmp_path_factory, data, cut, flip):
    d = tmp_path_factory.mktemp("f")
    p = _drift()
    res = value_iteration(p, Grid([np.arange(11.0)]), initial=0.0)
    good = d / "good.npz"
    res.save(good)
    raw = good.read_bytes()
    for content in (data, raw[:cut % (len(raw) + 1)],
                    raw[:flip % len(raw)] + bytes([raw[flip % len(raw)] ^ 0x5A]) + raw[flip % len(raw) + 1:]):
        bad = d / "bad.npz"
        bad.write_bytes(content)
        out = _outcome(dcoc.load_solution, bad, p)
        if not isinstance(out, str):
            np.testing.assert_array_equal(out.value_function.values, res.values)  # undamaged where it loads


@FUZZ
@given(N=counts, tau_lb=st.one_of(st.none(), counts), alpha=counts, kind=st.sampled_from(["milp", "lp", "x"]),
       x0=st.lists(weird_numbers, min_size=1, max_size=2))
def test_programs(N, tau_lb, alpha, kind, x0):
    m = LinearDCOC([[1.0]], [[1.0]], Box([-1.0], [1.0]), Box([-0.05], [0.05]), [0.1])

    def small(v):
        return 20 if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 20 else v

    _outcome(solve_direct, m, x0, small(N), kind, tau_lb=small(tau_lb))
    _outcome(lp_iter, m, x0, small(alpha), max_programs=5)
    _outcome(milp_iter, m, x0, small(alpha), alpha_lp=3, max_programs=5)


@pytest.mark.slow
def test_long_fuzz_run():
    """This file again with 2000 examples per API, in a subprocess (so that a crash is caught as a failure)."""
    import subprocess
    import sys

    env = dict(os.environ, DCOC_FUZZ_EXAMPLES="2000")
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "not slow", __file__],
                         capture_output=True, text=True, env=env, timeout=3600)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
