import json

import numpy as np
import pytest

from dcoc import (Box, FiniteControls, Grid, GreedyPolicy, Problem, ValueFunction, delta_v_dis, exit_time,
                  load_solution, simulate, value_iteration)
from dcoc.models.leo import circular_orbit, leo_grid, leo_problem


def test_ties_broken_by_smallest_norm():
    # every control leads to the same value: the smallest |u| must win, whatever the order of U
    P = Problem(lambda x, u: x, Box([0], [1]), FiniteControls([[2.0], [-1.0], [0.5], [-0.5]]))
    vf = ValueFunction(Grid([[0.0, 1.0]]), np.ones(2), P.G)
    pol = GreedyPolicy(P, vf)
    assert pol(np.array([[0.3]])).tolist() == [[0.5]]  # 0.5 before -0.5: the order of U breaks equal norms


def test_save_load_round_trip(tmp_path, drift, drift_grid):
    res = value_iteration(drift, drift_grid, initial=0.0, eps=1e-9)
    path = tmp_path / "drift.npz"
    res.save(path)
    pol = load_solution(path, drift)
    np.testing.assert_array_equal(pol.value_function.values, res.values)
    x = np.array([[2.5], [7.0]])
    np.testing.assert_array_equal(pol(x), res.policy()(x))
    grid, values, header = load_solution(path)
    assert grid == drift_grid and header["format_version"] == 2


def test_load_refuses_other_problem(tmp_path, drift, drift_grid):
    from conftest import drift_problem

    path = tmp_path / "drift.npz"
    value_iteration(drift, drift_grid, initial=0.0).save(path)
    with pytest.raises(ValueError, match="different problem"):
        load_solution(path, drift_problem(length=12.0))


def test_load_refuses_other_version(tmp_path, drift, drift_grid):
    path = tmp_path / "drift.npz"
    value_iteration(drift, drift_grid, initial=0.0).save(path)
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    header = json.loads(str(data["header"]))
    header["format_version"] = 99
    data["header"] = json.dumps(header)
    np.savez(path, **data)
    with pytest.raises(ValueError, match="format version 99"):
        load_solution(path, drift)
    bad = tmp_path / "bad.npz"
    np.savez(bad, x=np.zeros(1))
    with pytest.raises(ValueError, match="not a dcoc solution"):
        load_solution(bad)
    with pytest.raises(ValueError, match=r"\.npz"):
        value_iteration(drift, drift_grid, initial=0.0).save(tmp_path / "x.txt")


def test_exit_time_of_sequences(drift):
    assert exit_time(drift, np.zeros(20), [3.0]) == 8
    assert exit_time(drift, np.zeros(20), [11.0]) == 0


def test_delta_v_dis():
    assert delta_v_dis(17.0, 17) == 1.0
    assert np.isnan(delta_v_dis(1.0, 0))


@pytest.mark.parametrize("beyond_grid", ["clamp", "zero"])
def test_compiled_and_vectorized_simulation_agree(beyond_grid):
    """The compiled step loop follows the same trajectory as the NumPy loop (LEO, coarse grid)."""
    P, g = leo_problem(), leo_grid((12, 6, 5, 4))
    res = value_iteration(P, g, initial="exit-sets", eps=1e-3, max_iter=300, beyond_grid=beyond_grid)
    assert res.value_function().beyond_grid == beyond_grid
    x0 = circular_orbit(290e3)
    for method in ("linear", "cubic"):
        pol = res.policy(method)
        assert pol.compiled
        a = simulate(P, pol, x0, 3000, compiled=True)
        b = simulate(P, pol, x0, 3000, compiled=False)
        assert a.exit_time == b.exit_time
        np.testing.assert_allclose(a.states, b.states, rtol=1e-9)
        np.testing.assert_array_equal(a.controls[:-1], b.controls[:-1])


def test_compiled_blocks_join_seamlessly():
    """The compiled loop runs in blocks of about 2^20 steps: a long run recorded sparsely equals the dense run."""
    from numba import njit

    @njit
    def step(x, u, t, out):
        out[0] = x[0] + 4e-7 * (1.0 + u[0])

    P = Problem(lambda x, u: x + 4e-7 * (1.0 + u), Box([0.0], [1.0]), FiniteControls([[0.0], [1.0]]),
                jit_dynamics=step)
    pol = GreedyPolicy(P, ValueFunction(Grid([[0.0, 1.0]]), np.array([2.0, 1.0]), P.G))  # prefers u = 0
    dense = simulate(P, pol, [0.0], 5_000_000, record_every=1)
    sparse = simulate(P, pol, [0.0], 5_000_000, record_every=7)
    assert dense.exit_time == sparse.exit_time
    assert abs(dense.exit_time - 2_500_000) <= 2  # 1 / 4e-7 steps, up to rounding of the sum
    np.testing.assert_array_equal(sparse.t[:-1], np.arange(0, dense.exit_time, 7))
    np.testing.assert_allclose(sparse.states[:-1], dense.states[sparse.t[:-1]])
    np.testing.assert_allclose(sparse.states[-1], dense.states[-1])
    assert np.all(dense.controls[:-1] == 0.0)
    capped = simulate(P, pol, [0.0], 1_500_000, record_every=1000)
    assert capped.censored and capped.exit_time == 1_500_000 and capped.t[-1] == 1_500_000


def test_simulate_errors(drift):
    pol = lambda x, t: np.zeros((x.shape[0], 1))  # noqa: E731
    with pytest.raises(ValueError, match="x0 must have shape"):
        simulate(drift, pol, [[1.0, 2.0]], 10)
    with pytest.raises(ValueError, match="compiled simulation needs"):
        simulate(drift, pol, [1.0], 10, compiled=True)
    runs = simulate(drift, pol, [[1.0], [9.0]], 100)
    assert [r.exit_time for r in runs] == [10, 2]
    censored = simulate(drift, pol, [1.0], 4)
    assert censored.censored and censored.exit_time == 4
