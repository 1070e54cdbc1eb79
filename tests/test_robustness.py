"""Regression tests of issue 18's items that the redesign's engine and file layer close: checkpoints and solution
files refused for another solver or problem (with what differs), one error type for damaged files, finished solves
returned as they are, stale temporary files removed, paths and seeds checked before the work."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from dcoc import (Box, FiniteControls, Grid, MarkovChain, Problem, SolutionFileError, StochasticProblem, gd,
                  load_solution, monte_carlo, stochastic_value_iteration, value_iteration)


def _walk(name="walk", step=1.0):
    chain = MarkovChain(np.array([-step, step]), np.array([[0.6, 0.4], [0.3, 0.7]]))
    return StochasticProblem(lambda x, u, w: x + w, Box([0.0], [8.0]), FiniteControls([[0.0]]), chain, name=name)


def test_item0_deterministic_checkpoint_on_a_large_grid_is_refused_not_a_crash(tmp_path):
    """The reproduction of item 0, in a subprocess so that a segfault is caught."""
    code = f"""
import numpy as np
from dcoc import *
g = Grid([gd(0, 1, 200_001)])
det = Problem(lambda x, u: x + 0.3 - 0.3 * u, Box([0.0], [1.0]), FiniteControls([[0.0], [1.0]]), name="same")
value_iteration(det, g, sweep="inplace", initial=0.0, max_iter=1, checkpoint={str(tmp_path / 'ck.npz')!r})
chain = MarkovChain(np.array([0.0, 0.1]), np.array([[0.5, 0.5], [0.5, 0.5]]))
sto = StochasticProblem(lambda x, u, w: x + w - 0.3 * u, Box([0.0], [1.0]), FiniteControls([[0.0], [1.0]]), chain,
                        name="same")
try:
    stochastic_value_iteration(sto, g, checkpoint={str(tmp_path / 'ck.npz')!r}, resume=True, max_iter=3)
except SolutionFileError as exc:
    print("refused:", exc)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "refused:" in out.stdout and "written by value_iteration" in out.stdout


def test_item4_checkpoint_of_another_problem_with_the_same_name_is_refused(tmp_path):
    g, ck = Grid([np.arange(9.0)]), tmp_path / "ck.npz"
    stochastic_value_iteration(_walk("w"), g, max_iter=5, checkpoint=ck)
    with pytest.raises(SolutionFileError, match="another problem named 'w'; differences in: .*dynamics"):
        stochastic_value_iteration(_walk("w", step=2.0), g, checkpoint=ck, resume=True)


def test_item4_solution_of_another_yield_is_refused(tmp_path):
    f = (lambda x, u: x + 1.0 - u)
    a = Problem(f, Box([0.0], [10.0]), FiniteControls([[0.0], [0.5]]), name="p")
    b = Problem(f, Box([0.0], [10.0]), FiniteControls([[0.0], [0.5]]), lambda x, u: 1.0 + u[..., 0], name="p")
    res = value_iteration(a, Grid([np.arange(11.0)]), initial=0.0)
    res.save(tmp_path / "a.npz")
    with pytest.raises(SolutionFileError, match="differences in: yield"):
        load_solution(tmp_path / "a.npz", b)
    assert load_solution(tmp_path / "a.npz", a) is not None


def test_item5_a_finished_solve_resumes_as_it_is(drift, drift_grid, tmp_path):
    ck = tmp_path / "ck.npz"
    first = value_iteration(drift, drift_grid, initial=1.0, eps=1e-6, checkpoint=ck)
    again = [value_iteration(drift, drift_grid, initial=1.0, eps=1e-6, checkpoint=ck, resume=True) for _ in range(3)]
    assert first.success and all(r.success and r.iterations == first.iterations for r in again)
    for r in again:
        np.testing.assert_array_equal(r.values, first.values)
    finer = value_iteration(drift, drift_grid, initial=1.0, eps=1e-12, checkpoint=ck, resume=True)
    assert finer.iterations >= first.iterations  # a smaller eps goes on from the stored iterate


@pytest.mark.parametrize("damage", ["empty", "truncated", "flipped", "nan"])
def test_item5_damaged_solution_files_raise_one_documented_error(damage, drift, drift_grid, tmp_path):
    path = tmp_path / "s.npz"
    value_iteration(drift, drift_grid, initial=0.0).save(path)
    data = path.read_bytes()
    if damage == "empty":
        path.write_bytes(b"")
    elif damage == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "flipped":
        k = len(data) // 2  # inside the compressed arrays
        path.write_bytes(data[:k] + bytes([data[k] ^ 0xFF]) + data[k + 1:])
    else:
        z = dict(np.load(path))
        z["values"] = np.full_like(z["values"], np.nan)
        np.savez(path, **z)
    with pytest.raises(SolutionFileError, match=str(path.name)):
        load_solution(path, drift)
    assert issubclass(SolutionFileError, ValueError)


def test_item5_stale_temporary_checkpoints_are_removed(drift, drift_grid, tmp_path):
    ck = tmp_path / "ck.npz"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f"ck.npz.tmp-{int(dead.stdout)}.npz"
    stale.write_bytes(b"partial")
    value_iteration(drift, drift_grid, initial=0.0, checkpoint=ck)
    assert not stale.exists() and ck.exists()


def test_item5a_paths_and_seeds_are_checked_before_the_work(drift, drift_grid, tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        value_iteration(drift, drift_grid, checkpoint=tmp_path / "missing_dir" / "ck.npz")
    with pytest.raises(TypeError, match="checkpoint must be a path"):
        value_iteration(drift, drift_grid, checkpoint=5)
    assert not list(tmp_path.glob("5.tmp-*"))
    for bad in (-1, 1.5, "0"):
        with pytest.raises(ValueError, match="seed"):
            monte_carlo(_walk(), lambda x, t, w: np.zeros((len(x), 1)), [4.0], 0, runs=3, seed=bad)
    with pytest.raises(ValueError, match="runs"):
        monte_carlo(_walk(), lambda x, t, w: np.zeros((len(x), 1)), [4.0], 0, runs=float("inf"))
    fresh = monte_carlo(_walk(), lambda x, t, w: np.zeros((len(x), 1)), [4.0], 0, runs=20, seed=None)
    again = monte_carlo(_walk(), lambda x, t, w: np.zeros((len(x), 1)), [4.0], 0, runs=20, seed=fresh.seed)
    np.testing.assert_array_equal(fresh.exit_times, again.exit_times)  # the reported seed repeats the runs


def test_item5a_quick_runs_never_replace_full_results(tmp_path, monkeypatch):
    from dcoc.studies import run_study

    monkeypatch.chdir(tmp_path)
    run_study("intro", progress=False, log=lambda s: None)
    run_study("intro", quick=True, progress=False, log=lambda s: None)
    full = json.loads((tmp_path / "results" / "intro" / "results.json").read_text())
    quick = json.loads((tmp_path / "results" / "intro-quick" / "results.json").read_text())
    assert full["mode"] == "full" and quick["mode"] == "quick"
    (tmp_path / "afile").write_text("x")
    from dcoc.cli import main

    assert main(["run", "intro", "--out", str(tmp_path / "afile")]) == 2
    assert os.path.isfile(tmp_path / "afile")


def test_grid_of_integer_size_only():
    with pytest.raises((ValueError, TypeError)):
        gd(0, 1, float("inf"))


def test_item6_and_7_clear_errors_and_hints(drift, drift_grid):
    from dcoc import simulate
    from dcoc.kernels import get_backend

    res = value_iteration(drift, drift_grid, initial=0.0)
    with pytest.raises(TypeError, match=r"res.policy\(\)"):
        simulate(drift, res, [3.0], 10)
    with pytest.raises(ValueError, match="NaN or inf at t = 0"):
        simulate(drift, lambda x, t: np.full((len(x), 1), np.nan), [3.0], 10)
    with pytest.raises(ValueError, match="returned shape"):
        simulate(drift, lambda x, t: 0.0, np.array([[3.0], [4.0]]), 10)
    with pytest.raises(TypeError, match="jit_dynamics must be compiled"):
        Problem(lambda x, u: x + 1.0 - u, Box([0.0], [10.0]), FiniteControls([[0.0]]),
                jit_dynamics=lambda x, u, t, out: None)
    with pytest.raises(ValueError, match="tol"):
        MarkovChain([0.0, 1.0], [[0.0, 0.0], [4.0, 4.0]], tol=float("nan"))
    with pytest.raises(TypeError, match="StochasticOperator"):
        stochastic_value_iteration(_walk(), Grid([np.arange(9.0)]), operator="stencil")
    with pytest.raises(ValueError, match="memory_limit"):
        value_iteration(drift, drift_grid, memory_limit=-1)
    from dcoc import Predicate

    G = Predicate(lambda x: np.where(x[..., 0] > 5, np.nan, 1.0), 1)
    with pytest.raises(ValueError, match="NaN"):
        G.contains(np.array([[6.0]]))
    before = get_backend("numba").threads()
    value_iteration(drift, drift_grid, initial=0.0, threads=1)
    assert get_backend("numba").threads() == before  # threads= applies to that solve only
    stay = Problem(lambda x, u: x - u, Box([0.0], [10.0]), FiniteControls([[0.0], [1.0]]))
    held = value_iteration(stay, drift_grid, initial=0.0, max_iter=200)
    assert held.status == "max_iter" and "exit time looks unbounded" in held.message


def test_item5b_time_varying_stages_are_validated_where_used():
    from dcoc.mathprog import LinearDCOC, solve_direct

    d = (lambda t: np.array([0.1]) if t < 3 else np.array([np.nan]))
    m = LinearDCOC([[1.0]], [[1.0]], Box([-1.0], [1.0]), Box([-0.05], [0.05]), d)
    with pytest.raises(ValueError, match="d at t = 3 is not finite"):
        solve_direct(m, [0.0], 6, "lp")


def test_item6_lp_iter_needs_a_program():
    from dcoc.mathprog import LinearDCOC, lp_iter

    m = LinearDCOC([[1.0]], [[1.0]], Box([-1.0], [1.0]), Box([-0.05], [0.05]), [0.1])
    with pytest.raises(ValueError, match="max_programs"):
        lp_iter(m, [0.0], 3, max_programs=0)


KILL_SCRIPT = """
import sys, numpy as np
from dcoc import Box, FiniteControls, Grid, Problem, value_iteration
p = Problem(lambda x, u: x + 0.002 - 0.001 * u, Box([0.0], [1.0]), FiniteControls([[0.0], [1.0]]), name="slow")
r = value_iteration(p, Grid([np.linspace(0.0, 1.0, 20001)]), initial=0.0, eps=1e-9, max_iter=5000,
                    checkpoint=sys.argv[1], checkpoint_every=0.0, resume=True)
np.save(sys.argv[1] + ".values.npy", r.values)
print(r.status, r.iterations)
"""


def _killed_then_resumed(ck, kills: int, seed: int):
    import signal
    import time

    rng = np.random.default_rng(seed)
    for _ in range(kills):
        proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(ck)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        t0 = time.time()
        while not ck.exists() and proc.poll() is None and time.time() - t0 < 120:
            time.sleep(0.01)
        time.sleep(float(rng.uniform(0.0, 0.3)))  # mid-sweep or mid-write
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    done_before = int(np.load(ck)["n"]) if ck.exists() else 0  # what the killed runs had completed
    out = subprocess.run([sys.executable, "-c", KILL_SCRIPT, str(ck)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.split() + [done_before], np.load(str(ck) + ".values.npy")


@pytest.mark.parametrize("kills", [2])
def test_kill9_during_checkpointed_solve_resumes_to_the_same_answer(tmp_path, kills):
    whole, v_whole = _killed_then_resumed(tmp_path / "whole.npz", 0, 0)
    again, v_again = _killed_then_resumed(tmp_path / "killed.npz", kills, 1)
    assert whole[0] == "converged" and again[:2] == whole[:2]  # same status and iteration count
    assert 0 < again[2] < int(whole[1])  # the kills did interrupt the solve
    np.testing.assert_array_equal(v_again, v_whole)


@pytest.mark.slow
def test_kill9_many_times(tmp_path):
    whole, v_whole = _killed_then_resumed(tmp_path / "whole.npz", 0, 0)
    again, v_again = _killed_then_resumed(tmp_path / "killed.npz", 20, 2)
    assert again[:2] == whole[:2]
    np.testing.assert_array_equal(v_again, v_whole)


def test_item7_silent_failures_now_speak():
    # x[0] instead of x[..., 0] for n = 2 is caught (three probe states, not two)
    with pytest.raises(ValueError, match="shape"):
        Problem(lambda x, u: np.stack([x[0] + 1.0, x[1]], axis=-1), Box([0.0, 0.0], [1.0, 1.0]),
                FiniteControls([[0.0]]))
    # a negative yield away from the probe states is found when the operator is built
    p = Problem(lambda x, u: x + 0.5, Box([0.0], [10.0]), FiniteControls([[0.0]]),
                lambda x, u: np.where(x[..., 0] > 8.5, -1.0, 1.0))
    with pytest.raises(ValueError, match="yield g must be finite and >= 0"):
        value_iteration(p, Grid([np.arange(11.0)]))
    # a grid that does not cover G with beyond_grid='clamp' is reported
    q = Problem(lambda x, u: x + 0.5, Box([0.0], [10.0]), FiniteControls([[0.0]]))
    with pytest.warns(UserWarning, match="does not cover G"):
        value_iteration(q, Grid([np.arange(6.0)]), max_iter=5)


def test_item7_lp_mpc_returns_on_a_problem_held_in_G_for_ever():
    from dcoc.mathprog import LinearDCOC
    from dcoc.mpc import lp_mpc

    m = LinearDCOC([[1.0]], [[1.0]], Box([-1.0], [1.0]), Box([-0.5], [0.5]), [0.1])  # u = -0.1 holds x for ever
    res = lp_mpc(m, [0.0], 5, max_steps=30)
    assert res.censored and res.exit_time == 30


def test_item6_more_integer_arguments():
    from dcoc import BoxControls, simulate

    with pytest.raises(ValueError, match="num"):
        BoxControls([0.0], [1.0], float("inf"))
    with pytest.raises(ValueError, match="more than any array can index"):
        Grid([np.arange(2.0**21)] * 3)
    p = Problem(lambda x, u: x + 1.0 - u, Box([0.0], [10.0]), FiniteControls([[0.0]]))
    with pytest.warns(UserWarning, match="outside G"):
        assert simulate(p, lambda x, t: np.zeros((len(x), 1)), [11.0], 5).exit_time == 0


def test_progress_without_a_terminal_prints_lines_per_phase(capsys):
    import io

    from dcoc.progress import LineProgress, bar

    out = io.StringIO()
    with LineProgress(10, desc="sweeps", unit="sweep", every=0.0, stream=out) as p:
        p.update(3)
        p.set_postfix_str("max|e|=0.5")
        p.update(2)
    lines = out.getvalue().splitlines()
    assert lines[0] == "[dcoc] sweeps: started (10 sweep at most)"
    assert lines[1].startswith("[dcoc] sweeps: 3/10 sweep") and "5/10 sweep" in lines[2] and "max|e|=0.5" in lines[2]
    assert lines[-1].startswith("[dcoc] sweeps: done, 5/10 sweep") and len(lines) == 4
    b = bar(5, enabled=True, desc="x")          # pytest captures stderr: no terminal, so lines
    assert isinstance(b, LineProgress)
    b.close()
    assert "[dcoc] x: done" in capsys.readouterr().err
    assert bar(5, enabled=False).disable       # asked for nothing: silent


def test_closed_loop_progress_counts_steps_of_one_run_and_runs_of_a_batch(capsys):
    from dcoc.closed_loop import run_closed_loop

    p = Problem(lambda x, u: x + 1.0 - u, Box([0.0], [10.0]), FiniteControls([[0.0]]))
    policy = lambda x, t: np.zeros((len(x), 1))  # noqa: E731
    run_closed_loop(p, policy, [[4.0]], max_steps=20, progress=True)  # leaves G after 7 steps
    err = capsys.readouterr().err
    assert "[dcoc] closed loop: started (20 step at most)" in err and "done, 7/20 step" in err
    run_closed_loop(p, policy, [[4.0], [8.0], [0.0]], max_steps=20, progress=True)
    err = capsys.readouterr().err
    assert "closed loop (runs ended): started (3 it at most)" in err and "done, 3/3 it" in err
