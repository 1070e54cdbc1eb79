"""The shared seams: one result contract and status vocabulary, frozen settings, the one iteration loop with its
checkpoints (refused for another solver, problem or settings, and for damaged arrays), the controller protocol of
the closed-loop engine, and a core that imports without the studies' extras."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from dcoc import (Box, FiniteControls, Grid, MarkovChain, Problem, SolveResult, Status, StochasticProblem,
                  VISettings, monte_carlo, simulate, stochastic_value_iteration, value_iteration)
from dcoc.dp import StochasticVISettings, backward_induction, base_trajectory_vi
from dcoc.dp.engine import write_checkpoint


def _walk(name="walk"):
    chain = MarkovChain(np.array([-1.0, 1.0]), np.array([[0.6, 0.4], [0.3, 0.7]]))
    return StochasticProblem(lambda x, u, w: x + w, Box([0.0], [8.0]), FiniteControls([[0.0]]), chain, name=name)


def test_every_result_keeps_the_contract(drift, drift_grid):
    vi = value_iteration(drift, drift_grid, initial=0.0)
    tr = simulate(drift, vi.policy(), [3.0], 50)
    sv = stochastic_value_iteration(_walk(), Grid([np.arange(9.0)]))
    mc = monte_carlo(_walk(), sv.policy(), [4.0], 0, runs=20, seed=1)
    tv = Problem(lambda x, u, t: x + 1.0 - u, Box([0.0], [10.0]), FiniteControls([[0.0]]), time_varying=True)
    bi = backward_induction(tv, drift_grid, 5)
    for r in (vi, tr, sv, mc, bi):
        assert isinstance(r, SolveResult)
        assert isinstance(r.status, Status) and r.success
        assert isinstance(r.message, str) and r.message
        assert r.wall_time >= 0 and isinstance(r.settings, dict) and r.nit >= 0
    assert tr.status == "exited" and tr.exit_time == 8 and vi.status == Status.CONVERGED


def test_settings_are_frozen_documented_and_recorded(drift, drift_grid):
    s = VISettings(gain=1.5, eps=0.1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.gain = 2.0
    res = value_iteration(drift, drift_grid, s, initial=0.0)
    assert res.settings["gain"] == 1.5 and res.settings["eps"] == 0.1 and res.settings["initial"] == 0.0
    assert res.settings == dataclasses.replace(s, initial=0.0).record()
    with pytest.raises(TypeError, match="unknown setting"):
        value_iteration(drift, drift_grid, gian=1.5)
    with pytest.raises(ValueError, match="sweep must be one of"):
        VISettings(sweep="random")
    with pytest.raises(ValueError, match="damping"):
        StochasticVISettings(damping=1.5)
    import inspect

    src = inspect.getsource(__import__("dcoc.dp.settings", fromlist=["x"]))
    for cls in (VISettings, StochasticVISettings):
        for f in dataclasses.fields(cls):  # a docstring under every field
            assert f'    {f.name}:' in src


def test_deterministic_checkpoint_is_never_resumed_by_the_stochastic_solver(tmp_path):
    """The crash of issue 18, item 0: a deterministic checkpoint of the same name on the same grid."""
    g = Grid([np.arange(9.0)])
    ck = tmp_path / "ck.npz"
    det = Problem(lambda x, u: x + 1.0 - u, Box([0.0], [8.0]), FiniteControls([[0.0]]), name="walk")
    value_iteration(det, g, sweep="inplace", initial=0.0, checkpoint=ck)
    with pytest.raises(ValueError, match="written by value_iteration"):
        stochastic_value_iteration(_walk("walk"), g, checkpoint=ck, resume=True)


@pytest.mark.parametrize("damage", ["shape", "nan", "dtype", "errs", "problem", "settings", "garbage"])
def test_damaged_or_foreign_checkpoints_are_refused(damage, drift, drift_grid, tmp_path):
    ck = tmp_path / "ck.npz"
    value_iteration(drift, drift_grid, initial=1.0, eps=1e-9, max_iter=3, checkpoint=ck)
    z = dict(np.load(ck))
    import json

    meta = json.loads(str(z["meta"]))
    if damage == "shape":
        z["a_V"] = z["a_V"][:-1]
    elif damage == "nan":
        z["a_K"][-1] = np.nan
    elif damage == "dtype":
        z["a_V"] = z["a_V"].astype(np.float32)
    elif damage == "errs":
        z["errs"] = z["errs"][:1]
    elif damage == "problem":
        meta["problem"] = "other"
    elif damage == "settings":
        meta["settings"]["sweep"] = "inplace"
    if damage == "garbage":
        ck.write_bytes(b"not a checkpoint")
    else:
        z["meta"] = json.dumps(meta)
        np.savez(ck, **z)
    with pytest.raises(ValueError, match="checkpoint"):
        value_iteration(drift, drift_grid, initial=1.0, eps=1e-9, max_iter=10, checkpoint=ck, resume=True)


def test_stochastic_checkpoint_resumes_bit_identically(tmp_path):
    p, g = _walk(), Grid([np.arange(9.0)])
    whole = stochastic_value_iteration(p, g, learning_rate=0.01, damping=0.9, eps=1e-10)
    ck = tmp_path / "s.npz"
    stochastic_value_iteration(p, g, learning_rate=0.01, damping=0.9, eps=1e-10, max_iter=7, checkpoint=ck)
    rest = stochastic_value_iteration(p, g, learning_rate=0.01, damping=0.9, eps=1e-10, checkpoint=ck, resume=True)
    assert rest.iterations == whole.iterations
    np.testing.assert_array_equal(rest.values, whole.values)
    np.testing.assert_array_equal(rest.gains, whole.gains)


def test_the_loop_reports_interrupts_and_callbacks(drift, drift_grid):
    seen = []

    def cb(n, e):
        seen.append(n)
        if n == 3:
            raise KeyboardInterrupt

    res = value_iteration(drift, drift_grid, initial=0.0, eps=1e-12, callback=cb)
    assert res.status == "interrupted" and res.iterations == 3 and seen == [1, 2, 3] and not res.success
    from conftest import drift_problem

    sweeps = []
    two = drift_problem(controls=(0.0, 0.5))
    bt = base_trajectory_vi(two, drift_grid, callback=lambda n, e: sweeps.append(n))
    assert bt.success and sweeps == list(range(1, bt.iterations + 1))


def test_damped_gains_work_for_deterministic_problems_as_for_stochastic_ones(drift, drift_grid):
    """One gain rule: (4.49) on a deterministic problem equals the stochastic solver on a one-point chain."""
    one = MarkovChain(np.array([0.0]), np.array([[1.0]]))
    sp = StochasticProblem(lambda x, u, w: x + 1.0 - u + w, drift.G, drift.U, one)
    a = value_iteration(drift, drift_grid, gain=1.0, learning_rate=0.05, damping=0.9, initial=1.0, eps=1e-9,
                        sweep="inplace")
    b = stochastic_value_iteration(sp, drift_grid, gain=1.0, learning_rate=0.05, damping=0.9, initial=1.0,
                                   eps=1e-9, sweep="inplace")
    assert a.success and a.iterations == b.iterations
    np.testing.assert_allclose(a.values, b.values, rtol=1e-13)
    np.testing.assert_allclose(a.values, 11.0 - np.arange(11.0), atol=1e-8)


class _Counting:
    """A stateful controller of the protocol: counts resets and calls, applies u = 0."""

    vectorized = False

    def __init__(self):
        self.resets, self.calls = 0, 0

    def reset(self, x0=None, w0=None, t0=0):
        self.resets += 1

    def __call__(self, x, t, w=None):
        self.calls += 1
        return np.zeros((len(x), 1))


def test_one_engine_runs_every_controller_on_every_plant(drift):
    c = _Counting()
    trs = simulate(drift, c, np.array([[2.0], [7.0]]), 100)
    assert [t.exit_time for t in trs] == [9, 4] and c.resets == 2 and c.calls == 13
    c = _Counting()
    mc = monte_carlo(_walk(), c, [4.0], 0, runs=5, seed=3)
    again = monte_carlo(_walk(), lambda x, t, w: np.zeros((len(x), 1)), [4.0], 0, runs=5, seed=3)
    np.testing.assert_array_equal(mc.exit_times, again.exit_times)  # per-run streams: sequential = vectorized
    assert c.resets == 5 and c.calls == int(mc.exit_times.sum())
    with pytest.raises(TypeError, match="disturbance"):
        stochastic_value_iteration(_walk(), Grid([np.arange(9.0)])).policy()(np.array([[3.0]]), np.array([0]))


def test_the_core_imports_without_the_studies_extras():
    code = ("import sys\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name.split('.')[0] in ('matplotlib', 'astropy'):\n"
            "            raise ImportError('blocked: ' + name)\n"
            "sys.meta_path.insert(0, Block())\n"
            "import numpy as np, dcoc, dcoc.mpc, dcoc.smpc, dcoc.mathprog\n"
            "p = dcoc.Problem(lambda x, u: x + 1 - u, dcoc.Box([0.0], [5.0]), dcoc.FiniteControls([[0.0], [0.5]]))\n"
            "r = dcoc.value_iteration(p, dcoc.Grid([np.arange(6.0)]), initial=0.0)\n"
            "assert r.success and 'matplotlib' not in sys.modules and 'astropy' not in sys.modules\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr


def test_write_checkpoint_is_atomic(tmp_path):
    ck = tmp_path / "a.npz"
    write_checkpoint(ck, {"V": np.ones(3)}, 1, [0.5], [0.5], {"solver": "x"})
    assert ck.exists() and not list(tmp_path.glob("*.tmp-*"))
