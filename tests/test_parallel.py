"""Scale-out on a two-worker Dask LocalCluster: every result equals the local one, bit for bit."""

import json
import sys

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
import cloudpickle  # noqa: E402

from dcoc import Grid, MarkovChain, Problem, StochasticProblem, kernels, monte_carlo  # noqa: E402
from dcoc.dp import stochastic_value_iteration, value_iteration  # noqa: E402
from dcoc.dp.base_trajectory import base_trajectory_vi  # noqa: E402
from dcoc.grid import gd  # noqa: E402
from dcoc.models.geo_ns import GeoNSModel  # noqa: E402
from dcoc.operator import build_operator  # noqa: E402
from dcoc.parallel import DaskBackend, LocalExecutor, ShardedOperator, current_executor, use_cluster  # noqa: E402
from dcoc.sets import Box, FiniteControls  # noqa: E402

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import this test module


@pytest.fixture(scope="module")
def cluster():
    with use_cluster("local", workers=2) as executor:
        yield executor


def _walk():
    chain = MarkovChain(np.array([-1.5, 0.0, 1.5]), np.array([[0.5, 0.3, 0.2], [0.3, 0.4, 0.3], [0.2, 0.3, 0.5]]))
    return StochasticProblem(lambda x, u, w: x + w + u, Box([0.0], [10.0]),
                             FiniteControls([[-0.5], [0.0], [0.5]]), chain, name="walk")


def _drift():
    """x' = (x0 + 0.7 - 0.4 u0 + 0.1 x1, 0.9 x1 + u1): a 2-D drift out of G whose successors cross the slabs of the
    slowest axis."""
    f = (lambda x, u: np.stack([x[..., 0] + 0.7 - 0.4 * u[..., 0] + 0.1 * x[..., 1], 0.9 * x[..., 1] + u[..., 1]],
                               axis=-1))
    U = FiniteControls([[0.0, 0.0], [1.0, 0.0], [0.0, 0.5], [1.0, -0.5]])
    return Problem(f, Box([0.0, -2.0], [10.0, 2.0]), U, name="drift-2d")


def test_outside_a_cluster_the_work_is_local():
    assert isinstance(current_executor(), LocalExecutor)
    assert current_executor().map(lambda x, k: x * k, [1, 2, 3], k=2) == [2, 4, 6]
    with pytest.raises(TypeError, match="needs a Dask cluster"):
        ShardedOperator(_drift(), Grid([gd(0, 10, 5), gd(-2, 2, 5)]))
    with pytest.raises(ValueError, match="scheduler must be"):
        with use_cluster(42):
            pass


def test_monte_carlo_batches_are_bit_identical(cluster):
    problem = _walk()
    policy = stochastic_value_iteration(problem, Grid([np.arange(11.0)]), eps=1e-6).policy()
    remote = monte_carlo(problem, policy, [5.0], 1, runs=37, seed=11, max_steps=400, record=3)
    assert current_executor() is cluster and kernels.get_backend().name == "dask"
    with pytest.MonkeyPatch.context() as mp:  # the same call, run here
        mp.setattr("dcoc.montecarlo.current_executor", lambda: LocalExecutor())
        here = monte_carlo(problem, policy, [5.0], 1, runs=37, seed=11, max_steps=400, record=3)
    np.testing.assert_array_equal(remote.exit_times, here.exit_times)
    np.testing.assert_array_equal(remote.censored, here.censored)
    assert len(remote.trajectories) == 3
    for a, b in zip(remote.trajectories, here.trajectories):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.disturbances, b.disturbances)
    assert remote.exit_times.std() > 0  # the runs differ: each drew its own stream


def test_a_gain_sweep_maps_over_the_workers(cluster):
    problem = _drift()
    grid = Grid([gd(0.0, 10.0, 21), gd(-2.0, 2.0, 9)])
    op, _ = build_operator(problem, grid)

    def solve(k, operator):  # the operator travels once per worker and brings its problem and grid
        return value_iteration(operator.problem, operator.grid, gain=k, eps=1e-6, operator=operator).values

    remote = cluster.map(solve, [0.5, 1.0, 1.5], operator=op)
    here = LocalExecutor().map(solve, [0.5, 1.0, 1.5], operator=op)
    for a, b in zip(remote, here):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("rule", [{"gain": 1.0}, {"gain": 1.0, "learning_rate": 0.005}])
def test_the_sharded_sweep_is_the_local_sweep(cluster, rule):
    problem = _drift()
    grid = Grid([gd(0.0, 10.0, 41), gd(-2.0, 2.0, 17)])
    local = value_iteration(problem, grid, eps=1e-8, max_iter=2000, operator="stencil", **rule)
    op, msg = build_operator(problem, grid, kind="sharded")
    assert "2 Dask workers" in msg and op.kind == "sharded"
    lo, hi = zip(*op.halos)
    assert lo[0] == 0 and hi[-1] == grid.size and hi[0] > op.ranges[0][1]  # the halo reaches the next slab
    remote = value_iteration(problem, grid, eps=1e-8, max_iter=2000, operator=op, **rule)
    assert remote.iterations == local.iterations and remote.success
    np.testing.assert_array_equal(remote.values, local.values)
    np.testing.assert_array_equal(remote.max_error, local.max_error)
    np.testing.assert_array_equal(remote.delta_v, local.delta_v)
    with pytest.raises(ValueError, match="Jacobi only"):
        value_iteration(problem, grid, eps=1e-8, max_iter=10, operator=op, sweep="inplace")
    op.close()


def test_the_sharded_level_pass_is_the_local_pass(cluster):
    model = GeoNSModel(horizon=12_000)
    problem = model.problem()
    grid = Grid([gd(-7400.0, 7400.0, 7), gd(-0.65, 0.65, 7), np.arange(3.0), gd(0.0, 12_000.0, 9)])
    local = base_trajectory_vi(problem, grid, stage_axis=2, backend="numba")
    backend = DaskBackend(cluster, min_states=1)  # shard even these small levels
    remote = base_trajectory_vi(problem, grid, stage_axis=2, backend=backend)
    np.testing.assert_array_equal(remote.values, local.values)
    assert remote.info["longest_base_trajectory"] == local.info["longest_base_trajectory"]
    # each level's new values go to each of the 2 workers before the next level, nothing else (the pass starts
    # from zeros made there; the top level is read by none)
    below_top = local.values.reshape(grid.shape)[:, :, :-1, :]
    assert backend.values_sent == 2 * np.count_nonzero(below_top)
    backend.release()


def test_the_sharded_level_pass_skips_by_the_bound_it_is_given(cluster):
    """The shards skip by the level below's bound as the local pass does: with the bound that the solve computes
    and with one lowered below every value (no longer a bound, so that skipping by it changes the maxima), the
    sharded level equals the local one bit for bit."""
    from dcoc.dp.base_trajectory import level_points, staged_bound

    model = GeoNSModel(horizon=12_000)
    problem = model.problem()
    grid = Grid([gd(-7400.0, 7400.0, 7), gd(-0.65, 0.65, 7), np.arange(3.0), gd(0.0, 12_000.0, 9)])
    local = kernels.get_backend("numba")
    V = np.asarray(base_trajectory_vi(problem, grid, stage_axis=2, backend=local).values)
    backend = DaskBackend(cluster, min_states=1)
    assert callable(backend.cell_maxima)
    keywords = staged_bound(backend, V, grid, 2, 1)
    _, pts = level_points(grid, 2, 2, np.arange(grid.size // 3))
    pts = np.ascontiguousarray(pts[problem.in_G(pts)])
    args = (problem, pts, problem.U.points[[0, 2]], np.zeros(1), V, grid, "clamp", 400)
    plain = local.staged_level(*args)[0]
    lowered = dict(keywords, bound=keywords["bound"] - V.max() - 1.0)
    for kw in (keywords, lowered):
        np.testing.assert_array_equal(backend.staged_level(*args, **kw)[0], local.staged_level(*args, **kw)[0])
    assert np.any(local.staged_level(*args, **lowered)[0] < plain)
    backend.release()


def test_dcoc_run_on_a_running_cluster(cluster, tmp_path):
    from dcoc.cli import main

    address = cluster.client.scheduler.address
    assert main(["run", "intro", "--quick", "--no-progress", "--out", str(tmp_path), "--scheduler", address]) == 0
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["settings"]["cluster"] == {"executor": "dask", "workers": 2}
    assert current_executor() is cluster and kernels.get_backend().executor is cluster  # the outer block is back
    assert main(["run", "intro", "--quick", "--out", str(tmp_path / "x"), "--scheduler", ""]) == 2


class _OneWorker:
    """Dask's semantics with every task on one worker: the common arguments arrive once (as scattered) and are
    shared by the tasks, which run one after the other; the results travel back after all have run (as gathered)."""

    name = "one-worker"
    workers = ["w0", "w1"]

    def map(self, fn, items, *, tick=None, **common):
        import cloudpickle  # what dask serializes with

        shared = cloudpickle.loads(cloudpickle.dumps(common))
        return cloudpickle.loads(cloudpickle.dumps([fn(item, **shared) for item in items]))


@pytest.mark.parametrize("where", ["cluster", "one worker"])
def test_an_smpc_monte_carlo_brings_its_step_records_back(cluster, where):
    """The SMPC's step records come back from the workers, each step once, also where both batches ran on one
    worker (each task works on its own copy of the controller; with one shared copy every step came back twice)."""
    from dcoc.models import smpc_example as S
    from dcoc.smpc import SMPCController

    def run(mc_executor):
        ctl = SMPCController(S.linear_model(), S.chain(), 8, t_max=10.0, E=S.E, state_map=lambda x: (x[:2], x[2]))
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr("dcoc.montecarlo.current_executor", lambda: mc_executor)
            mc = monte_carlo(S.plant(), ctl, np.append(S.X0, 0.0), S.W0, runs=4, seed=5, max_steps=12, record=1)
        return mc, ctl

    remote, remote_ctl = run(cluster if where == "cluster" else _OneWorker())
    here, here_ctl = run(LocalExecutor())
    np.testing.assert_array_equal(remote.exit_times, here.exit_times)
    assert remote_ctl.timing()["steps"] == here_ctl.timing()["steps"] == int(here.exit_times.sum())
    assert [r.program for r in remote_ctl.records] == [r.program for r in here_ctl.records]


def _brake_or_change(x, t, w):
    """Brake below a 1.2 s gap; change lanes when the other lane's gap is twice the current one."""
    u = np.zeros((len(x), 2))
    u[:, 0] = np.where(x[:, 0] < 1.2 * x[:, 2], -2.5, 0.5)
    u[:, 1] = (x[:, 1] > 2.0 * x[:, 0]) & (x[:, 0] < 2.0 * x[:, 2])
    return u


def test_sumo_episodes_on_the_workers_are_the_local_episodes(cluster):
    pytest.importorskip("libsumo")
    from dcoc.models import driving
    from dcoc.smpc.driving import LaneChangeSMPC
    from dcoc.traffic import sumo_closed_loop

    pr = driving.driving_problem(lane_limit=False)

    def run(executor, controller, episodes, seed=21):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr("dcoc.traffic.closed_loop.current_executor", lambda: executor)
            return sumo_closed_loop(pr, controller, episodes=episodes, seed=seed, max_steps=60)

    remote, here = run(cluster, _brake_or_change, 5), run(LocalExecutor(), _brake_or_change, 5)
    for name in ("exit_times", "censored", "lane_changes", "mean_abs_accel"):
        np.testing.assert_array_equal(getattr(remote, name), getattr(here, name))
    assert remote.exit_reasons == here.exit_reasons and remote.step_times.size == here.step_times.size
    assert remote.lane_changes.sum() > 0 and np.unique(remote.exit_times).size > 1  # not all the same episode
    ctl = LaneChangeSMPC(N=5)  # an SMPC's step records come back from the workers
    ep = run(cluster, ctl, 2, seed=1000)
    assert ctl.timing()["steps"] == ep.step_times.size > 0
    ctl = LaneChangeSMPC(N=5)  # both batches on one worker: each step still counted once
    ep = run(_OneWorker(), ctl, 2, seed=1000)
    assert ctl.timing()["steps"] == ep.step_times.size > 0 and ep.total_fallbacks is not None
