"""Base-trajectory VI (Section 2.5) against a closed form, conventional VI and Theorem 2.10."""

import numpy as np
import pytest

from dcoc import Box, FiniteControls, Grid, Problem, value_iteration
from dcoc.dp import base_trajectory_vi


def _budget_problem():
    """x = [a, b]: a' = a + 1 - u, b' = b - u, u in {0, 1}, G = [0, 5] x [0, 3]: holding a costs budget b.
    Every successor of an integer point is an integer point, so grid DP is exact: V(a, b) = 6 - a + b."""
    f = (lambda x, u: np.stack([x[..., 0] + 1 - u[..., 0], x[..., 1] - u[..., 0]], axis=-1))
    return Problem(f, Box([0.0, 0.0], [5.0, 3.0]), FiniteControls([[0.0], [1.0]])), \
        Grid([np.arange(6.0), np.arange(4.0)])


def test_exact_where_both_are_exact():
    p, g = _budget_problem()
    bt = base_trajectory_vi(p, g, eps=0.5)
    vi = value_iteration(p, g, initial=0.0, eps=1e-9)
    a, b = np.meshgrid(np.arange(6.0), np.arange(4.0), indexing="ij")
    np.testing.assert_allclose(bt.value, 6 - a + b)
    np.testing.assert_allclose(vi.value, 6 - a + b)
    assert bt.success and bt.info["switch_controls"] == 1  # u = 0 left out (Remark 2.6)


def test_iterates_are_monotone_and_start_at_the_base_exit_time():
    """Theorem 2.10: V_0 = tau(x, pi_0) and V_n non-decreasing."""
    p, g = _budget_problem()
    a = np.arange(6.0)[:, None] * np.ones((1, 4))
    prev = 6 - a  # tau along u = 0
    for n in range(1, 6):
        cur = base_trajectory_vi(p, g, eps=1e-12, max_iter=n).value
        assert np.all(cur >= prev - 1e-12)
        prev = cur


def test_frozen_pairs_and_other_base_policy():
    p, g = _budget_problem()
    exact = base_trajectory_vi(p, g, eps=0.5).value
    frozen = base_trajectory_vi(p, g, eps=0.5, i_th=2).value
    np.testing.assert_allclose(frozen, exact)
    # the base policy u = 1 (hold a while the budget lasts), all controls allowed for a callable base
    other = base_trajectory_vi(p, g, eps=0.5, base_control=lambda x: np.where(x[:, 1:2] > 0, 1.0, 0.0))
    np.testing.assert_allclose(other.value, exact)


def test_per_state_freezing_and_exit_set_start():
    """Remark 2.8's i_th(x) per state and Section 2.6.4.4's V_0 (1 on K0, 2 elsewhere): a per-state threshold acts
    exactly like the uniform one on the states it names; frozen at 0 sweeps, a state keeps its V_1 pair."""
    p, g = _budget_problem()
    exact = base_trajectory_vi(p, g, eps=0.5).value
    X = g.points()
    per_state = base_trajectory_vi(p, g, eps=0.5, i_th=lambda X: np.where(X[:, 1] >= 2, 2, np.inf)).value
    np.testing.assert_allclose(per_state, exact)
    # frozen after the first sweep where b = 0, never elsewhere: the b = 0 states keep their first maximizer,
    # which from V_0 = tau is already optimal there (no budget: only the base trajectory counts)
    early = base_trajectory_vi(p, g, eps=0.5, i_th=lambda X: np.where(X[:, 1] == 0, 1, np.inf))
    np.testing.assert_allclose(early.value, exact)
    start = base_trajectory_vi(p, g, eps=1e-12, max_iter=1, initial="exit-sets")
    # V_1 from V_0 = 2 (1 on K0): one switch then the values of V_0; K0 here: a = 5 with b = 0 (every control exits)
    assert start.settings["initial"] == "exit-sets"
    v0 = np.where((X[:, 0] == 5) & (X[:, 1] == 0), 1.0, 2.0)
    manual = []
    for a, b in X:
        best = 6 - a  # the base exit time
        for k in range(int(6 - a)):  # switch after k base steps: k + 1 + V_0(a + k, b - 1)
            if b >= 1:
                best = max(best, k + 1 + v0[int((a + k) * 4 + b - 1)])
        manual.append(best)
    np.testing.assert_allclose(start.values, manual)
    with pytest.raises(ValueError, match="one threshold"):
        base_trajectory_vi(p, g, i_th=lambda X: np.ones(3))
    with pytest.raises(ValueError, match="one threshold >= 1"):
        base_trajectory_vi(p, g, i_th=lambda X: np.zeros(len(X)))
    with pytest.raises(ValueError, match="initial must be"):
        base_trajectory_vi(p, g, initial="zeros")


def test_in_place_sweeps_in_resource_order():
    """In place, in increasing budget b: every lower level is final when a level is reached, so the exact values
    come in one sweep (and a second to see no change), even with every pair frozen after the first sweep; Jacobi
    sweeps need one per level more."""
    p, g = _budget_problem()
    exact = base_trajectory_vi(p, g, eps=0.5)
    ordered = base_trajectory_vi(p, g, eps=0.5, sweep="inplace", sweep_axis=1, i_th=1)
    np.testing.assert_allclose(ordered.value, exact.value)
    assert ordered.iterations == 2 < exact.iterations
    grid_order = base_trajectory_vi(p, g, eps=0.5, sweep="inplace")
    np.testing.assert_allclose(grid_order.value, exact.value)
    with pytest.raises(ValueError, match="sweep_axis must be a state index"):
        base_trajectory_vi(p, g, sweep="inplace", sweep_axis=2)
    with pytest.raises(ValueError, match="sweep"):
        base_trajectory_vi(p, g, sweep="gauss")


def test_bad_inputs():
    p, g = _budget_problem()
    with pytest.raises(ValueError, match="no zero control"):
        base_trajectory_vi(Problem(p.dynamics, p.G, FiniteControls([[1.0], [2.0]])), g)
    hold = Problem(lambda x, u: x + u, Box([0.0], [3.0]), FiniteControls([[0.0], [1.0]]))  # u = 0 holds forever
    with pytest.raises(ValueError, match="still in G"):
        base_trajectory_vi(hold, Grid([np.arange(4.0)]), max_steps=50)
    with pytest.raises(ValueError, match="i_th"):
        base_trajectory_vi(p, g, i_th=0)  # the pair is computed in the first sweep: i_th >= 1


def test_layered_pass_equals_global_sweeps():
    """x = [a, t]: a' = a + 1 - u, t' = t + 1, u in {0, 1}, G = [0, 4] x [0, 20]: holding a is free, so the exit
    comes from the time bound, V(a, t) = 21 - t on the integer grid; both solver paths reach it."""
    from dcoc.dp.layered import layered_value_iteration

    f = (lambda x, u: np.stack([x[..., 0] + 1 - u[..., 0], x[..., 1] + 1], axis=-1))
    p = Problem(f, Box([0.0, 0.0], [4.0, 20.0]), FiniteControls([[0.0], [1.0]]))
    g = Grid([np.arange(5.0), np.arange(21.0)])
    lay = layered_value_iteration(p, g, 1, eps=1e-9)
    glob = value_iteration(p, g, initial=0.0, eps=1e-9)
    t = np.broadcast_to(np.arange(21.0), (5, 21))
    np.testing.assert_allclose(lay.value, 21 - t)
    np.testing.assert_allclose(glob.value, 21 - t)
    assert lay.info["sweeps_per_layer"] == [2] * 21  # one sweep per layer and one to confirm it
    with pytest.raises(ValueError, match="time component"):
        layered_value_iteration(p, g, 0)


def test_layered_pass_through_a_file_when_the_reordered_values_do_not_fit(monkeypatch):
    """With too little memory for the reordered copy beside the time-first values, the layer pass returns them
    memory-mapped from a temporary file: the same values bit for bit, and a solution that evaluates as usual."""
    import dcoc.dp.layered as layered

    p, g = _timed_budget_problem()
    plain = layered.layered_value_iteration(p, g, 2, eps=1e-6)
    monkeypatch.setattr(layered, "available_memory", lambda total=False: 1)
    mapped = layered.layered_value_iteration(p, g, 2, eps=1e-6)
    assert isinstance(mapped.values, np.memmap) and not isinstance(plain.values, np.memmap)
    assert mapped.values.tobytes() == plain.values.tobytes()
    x = g.points()[::7]
    np.testing.assert_array_equal(mapped.value_function()(x), plain.value_function()(x))
    assert plain.values.tobytes() != layered.layered_value_iteration(p, g, 2, eps=1e-1).values.tobytes()


def test_the_layer_pass_never_builds_the_whole_grids_points(monkeypatch):
    """A grid of 1.73e9 states (geo-ns dense) has 55 GB of points: the pass takes them layer by layer."""
    import dcoc.dp.layered as layered
    from dcoc.grid import Grid as GridClass

    p, g = _timed_budget_problem()
    plain = layered.layered_value_iteration(p, g, 2, eps=1e-6)

    def refuse(self):
        raise AssertionError("Grid.points() called")

    monkeypatch.setattr(GridClass, "points", refuse)
    assert layered.layered_value_iteration(p, g, 2, eps=1e-6).values.tobytes() == plain.values.tobytes()


def test_an_interrupted_layer_pass_resumes(tmp_path):
    """layered_value_iteration interrupted after 3 of 6 layers (its values time-first in the file beside the
    checkpoint) and resumed: the uninterrupted values and sweeps per layer bit for bit, the resumed run doing the
    layers left only; a finished checkpoint is returned as it is; layers that missed eps before the interrupt are
    still reported after it; a checkpoint of other settings or a damaged values file is refused."""
    from dcoc.dp.layered import layered_value_iteration

    p, g = _timed_budget_problem()
    whole = layered_value_iteration(p, g, 2, eps=1e-6)
    ck, seen, later = tmp_path / "lay.npz", [], []
    cut = layered_value_iteration(p, g, 2, eps=1e-6, checkpoint=ck, checkpoint_every=1e9,
                                  callback=_interrupt_at(3, seen))
    assert cut.status == "interrupted" and seen == [1, 2, 3]
    rest = layered_value_iteration(p, g, 2, eps=1e-6, checkpoint=ck, resume=True,
                                   callback=lambda n, e: later.append(n))
    assert rest.success and later == [4, 5, 6], rest.message
    assert rest.values.tobytes() == whole.values.tobytes()
    assert rest.info["sweeps_per_layer"] == whole.info["sweeps_per_layer"] and rest.iterations == whole.iterations
    assert min(whole.info["sweeps_per_layer"]) >= 2  # the layers iterate: a resumed layer must start afresh
    done = layered_value_iteration(p, g, 2, eps=1e-6, checkpoint=ck, resume=True)
    assert done.success and done.values.tobytes() == whole.values.tobytes()
    few = layered_value_iteration(p, g, 2, eps=1e-11, max_iter=2)
    ck2 = tmp_path / "few.npz"
    layered_value_iteration(p, g, 2, eps=1e-11, max_iter=2, checkpoint=ck2, checkpoint_every=1e9,
                            callback=_interrupt_at(3, []))
    again = layered_value_iteration(p, g, 2, eps=1e-11, max_iter=2, checkpoint=ck2, resume=True)
    assert few.status == again.status == "max_iter" and again.message == few.message
    assert again.message.count("did not reach") == 6
    with pytest.raises(ValueError, match="other settings"):
        layered_value_iteration(p, g, 2, eps=1e-6, initial=1.0, checkpoint=ck, resume=True)
    v = np.load(f"{ck}.values.npy", mmap_mode="r+")
    v[-1] = np.nan  # the last layer, final in the checkpoint
    v.flush()
    del v
    with pytest.raises(ValueError, match=rf"values.npy holds NaN or inf \(state {g.size - 1}\)"):
        layered_value_iteration(p, g, 2, eps=1e-6, checkpoint=ck, resume=True)
    ck3 = tmp_path / "cut.npz"
    layered_value_iteration(p, g, 2, eps=1e-6, checkpoint=ck3, checkpoint_every=1e9, callback=_interrupt_at(3, []))
    v = np.load(f"{ck3}.values.npy", mmap_mode="r+")
    v[0] = np.nan  # the first layer (time first), not final yet: it is computed afresh
    v.flush()
    del v
    assert layered_value_iteration(p, g, 2, eps=1e-6, checkpoint=ck3, resume=True).values.tobytes() == \
        whole.values.tobytes()


def _timed_budget_problem():
    """x = [a, b, t]: a' = a + 0.45 + 0.25 sin(0.7 t) - u, b' = b - 0.4 u, t' = t + 1, u in {0, 1}, G = [0, 4] x
    [0, 3] (t free). Neither the t grid (spacing 2.4) nor the budget levels are aligned with the step, so a
    layer's successors interpolate between it and the next (its sweeps take tens of iterations), and times beyond
    the last layer are clamped onto it."""
    def f(x, u):
        return np.stack([x[..., 0] + 0.45 + 0.25 * np.sin(0.7 * x[..., 2]) - u[..., 0], x[..., 1] - 0.4 * u[..., 0],
                         x[..., 2] + 1.0], axis=-1)

    p = Problem(f, Box([0.0, 0.0, -np.inf], [4.0, 3.0, np.inf]), FiniteControls([[0.0], [1.0]]), name="timed")
    return p, Grid([np.linspace(0.0, 4.0, 7), np.arange(4.0), np.linspace(0.0, 12.0, 6)])


@pytest.mark.parametrize("sweep,backend,solve", [("jacobi", "numpy", "sweeps"), ("inplace", "numpy", "sweeps"),
                                                 ("jacobi", "numba", "sweeps"), ("inplace", "numba", "sweeps"),
                                                 ("jacobi", "numpy", "policy"), ("jacobi", "numba", "policy")])
def test_the_layer_pass_reaches_the_fixed_point_of_the_global_sweeps(sweep, backend, solve):
    """layer_axis: the layers solved from the last, each by its own sweeps or by policy iteration, give the values
    of the global stored sweeps (the second algorithm) to the tolerance, from a store of one layer's successors."""
    p, g = _timed_budget_problem()
    glob = base_trajectory_vi(p, g, eps=1e-11, max_iter=5000)
    lay = base_trajectory_vi(p, g, layer_axis=2, eps=1e-11, sweep=sweep, backend=backend, layer_solve=solve)
    assert glob.success and lay.success, (glob.message, lay.message)
    np.testing.assert_allclose(lay.values, glob.values, atol=1e-8)
    per_layer = lay.info["sweeps_per_layer"]
    assert len(per_layer) == 6 and lay.iterations == sum(per_layer) and min(per_layer) >= 2
    # policy iteration: a few exact evaluations per layer where the sweeps need tens
    assert max(per_layer) <= 6 if solve == "policy" else max(per_layer) >= 30
    stored_all = glob.info["trajectory_states"] * glob.info["switch_controls"] * (4 + 4 * g.ndim)
    assert 0 < lay.info["stored_bytes_per_layer_max"] < stored_all / 2  # one layer's successors, not all
    assert np.ptp(glob.values) > 3  # not a trivial fixed point


def test_the_layer_pass_refuses_what_it_cannot_solve(tmp_path):
    p, g = _timed_budget_problem()
    with pytest.raises(ValueError, match="stage_axis or layer_axis"):
        base_trajectory_vi(p, g, layer_axis=2, stage_axis=1)
    with pytest.raises(ValueError, match="layer_axis must be a state index"):
        base_trajectory_vi(p, g, layer_axis=3)
    with pytest.raises(ValueError, match="does not increase state 0"):  # a falls under u = 1
        base_trajectory_vi(p, g, layer_axis=0)
    with pytest.raises(MemoryError, match="of layer 5"):
        base_trajectory_vi(p, g, layer_axis=2, memory_limit=100)
    with pytest.raises(ValueError, match="layer_solve"):
        base_trajectory_vi(p, g, layer_axis=2, layer_solve="newton")
    hold = Problem(lambda x, u: np.stack([x[..., 0] + 1 - u[..., 0], x[..., 1] + 1], axis=-1),
                   Box([0.0, -np.inf], [3.0, np.inf]), FiniteControls([[0.0], [1.0]]))  # u = 1 holds a forever
    with pytest.raises(FloatingPointError, match="singular"):
        base_trajectory_vi(hold, Grid([np.arange(4.0), np.arange(3.0)]), layer_axis=1, layer_solve="policy")
    few = base_trajectory_vi(p, g, layer_axis=2, eps=1e-11, max_iter=2, backend="numpy")
    assert few.status == "max_iter" and few.message.startswith("layers 5, 4, 3, 2, 1, 0 did not reach")
    ck, seen = tmp_path / "lay.npz", []
    whole = base_trajectory_vi(p, g, layer_axis=2, eps=1e-9, backend="numpy")
    cut = base_trajectory_vi(p, g, layer_axis=2, eps=1e-9, backend="numpy", checkpoint=ck, checkpoint_every=1e9,
                             callback=_interrupt_at(3, seen))
    assert cut.status == "interrupted" and seen == [1, 2, 3]
    rest = base_trajectory_vi(p, g, layer_axis=2, eps=1e-9, backend="numpy", checkpoint=ck, resume=True)
    assert rest.success and rest.info["sweeps_per_layer"] == whole.info["sweeps_per_layer"]
    done = base_trajectory_vi(p, g, layer_axis=2, eps=1e-9, backend="numpy", checkpoint=ck, resume=True)
    assert done.success and "(resumed)" in done.message  # the info is what the checkpoint holds
    for key in ("sweeps_per_layer", "longest_base_trajectory", "stored_bytes_per_layer_max"):
        assert done.info[key] == whole.info[key], key
    assert whole.info["stored_bytes_per_layer_max"] > 0
    np.testing.assert_array_equal(rest.values, whole.values)
    # the layers that failed before the interrupt are still reported after the resume
    ck2 = tmp_path / "few.npz"
    base_trajectory_vi(p, g, layer_axis=2, eps=1e-11, max_iter=2, backend="numpy", checkpoint=ck2,
                       checkpoint_every=1e9, callback=_interrupt_at(3, []))
    again = base_trajectory_vi(p, g, layer_axis=2, eps=1e-11, max_iter=2, backend="numpy", checkpoint=ck2, resume=True)
    assert again.status == "max_iter" and again.message == few.message


def _long_budget_problem():
    """The budget problem with b in 0 .. 9: ten budget levels, V(a, b) = 6 - a + b, one Jacobi sweep per level."""
    p, _ = _budget_problem()
    return Problem(p.dynamics, Box([0.0, 0.0], [5.0, 9.0]), p.U, name="budget"), \
        Grid([np.arange(6.0), np.arange(10.0)])


def _interrupt_at(k, seen):
    def cb(n, e):
        seen.append(n)
        if n == k:
            raise KeyboardInterrupt
    return cb


@pytest.mark.parametrize("stage_axis, shared", [(None, None), (1, False), (1, True)])
def test_an_interrupted_solve_resumes_where_it_stopped(stage_axis, shared, tmp_path):
    """Interrupted after 4 sweeps (or levels) and resumed from its checkpoint: the same values and count as one
    uninterrupted solve, the resumed run making only the sweeps left; resuming a finished solve returns it. The
    sweeps keep the frozen maximizers (i_th = 3) in the checkpoint, the per-level pass its values in a
    memory-mapped file beside it (float32 here; with shared successors, rebuilt on resuming)."""
    p, g = _long_budget_problem()
    kw = dict(eps=0.5, i_th=3) if stage_axis is None else dict(stage_axis=1, values="float32",
                                                                shared_successors=shared)
    whole = base_trajectory_vi(p, g, **kw)
    a, b = np.meshgrid(np.arange(6.0), np.arange(10.0), indexing="ij")
    np.testing.assert_allclose(whole.value, 6 - a + b)
    ck, seen = tmp_path / "bt.npz", []
    cut = base_trajectory_vi(p, g, checkpoint=ck, checkpoint_every=1e9, callback=_interrupt_at(4, seen), **kw)
    assert cut.status == "interrupted" and cut.iterations == 4
    later = []
    rest = base_trajectory_vi(p, g, checkpoint=ck, resume=True, callback=lambda n, e: later.append(n), **kw)
    assert rest.success and rest.iterations == whole.iterations and later == list(range(5, whole.iterations + 1))
    np.testing.assert_array_equal(rest.values, whole.values)
    again = base_trajectory_vi(p, g, checkpoint=ck, resume=True, **kw)
    assert again.success and "resumed a finished" in again.message
    np.testing.assert_array_equal(again.values, whole.values)
    if stage_axis is not None:
        assert isinstance(rest.values, np.memmap) and rest.values.dtype == np.float32
    with pytest.raises(ValueError, match="other settings"):
        base_trajectory_vi(p, g, checkpoint=ck, resume=True, **{**kw, "max_steps": 99})


def test_a_damaged_level_checkpoint_is_refused(tmp_path):
    p, g = _long_budget_problem()
    ck = tmp_path / "bt.npz"
    base_trajectory_vi(p, g, stage_axis=1, checkpoint=ck, callback=_interrupt_at(3, []))
    values = tmp_path / "bt.npz.values.npy"
    v = np.load(values, mmap_mode="r+")
    v[7] = np.nan
    v.flush()
    del v
    with pytest.raises(ValueError, match=r"values.npy holds NaN or inf \(state 7\)"):
        base_trajectory_vi(p, g, stage_axis=1, checkpoint=ck, resume=True)
    np.save(values, np.zeros(g.size, dtype=np.float32))
    with pytest.raises(ValueError, match="expected float64"):
        base_trajectory_vi(p, g, stage_axis=1, checkpoint=ck, resume=True)
    values.write_bytes(b"short")
    with pytest.raises(ValueError, match="cannot be opened"):
        base_trajectory_vi(p, g, stage_axis=1, checkpoint=ck, resume=True)
    values.unlink()
    with pytest.raises(ValueError, match="cannot be opened"):
        base_trajectory_vi(p, g, stage_axis=1, checkpoint=ck, resume=True)
    fresh = base_trajectory_vi(p, g, stage_axis=1, checkpoint=ck)  # without resume: a new solve, a new file
    assert fresh.success and values.exists()


def _level_dependent_budget(dependent: bool):
    """The long budget problem, where (if ``dependent``) a switch from budget b >= 5 moves a by 2 instead of 1."""
    def f(x, u):
        push = u[..., 0] * (1.0 + (dependent & (x[..., 1] >= 5)))
        return np.stack([x[..., 0] + 1 - push, x[..., 1] - u[..., 0]], axis=-1)
    p, g = _long_budget_problem()
    return Problem(f, p.G, p.U, name="budget-dependent" if dependent else "budget"), g


def test_shared_successors_only_where_every_level_moves_alike():
    """shared_successors=True stores one level's base trajectories and switches for all: exact on the budget
    problem, V = 6 - a + b (its successors are grid nodes); refused by name where a switch moves the other state
    differently at another level, where the automatic choice falls back to the per-level simulation (and the
    values are those of shared_successors=False); a setting that is not a bool is refused."""
    p, g = _level_dependent_budget(False)
    res = base_trajectory_vi(p, g, stage_axis=1, shared_successors=True)
    a, b = np.meshgrid(np.arange(6.0), np.arange(10.0), indexing="ij")
    assert res.info["shared_successors"]
    np.testing.assert_array_equal(res.value, 6 - a + b)
    q, _ = _level_dependent_budget(True)
    with pytest.raises(ValueError, match="shared_successors=True does not apply: control .* differently"):
        base_trajectory_vi(q, g, stage_axis=1, shared_successors=True)
    from dcoc.dp import base_trajectory as bt

    small, bt.SHARED_MIN_STATES = bt.SHARED_MIN_STATES, 1
    try:
        auto = base_trajectory_vi(q, g, stage_axis=1)
        shared_auto = base_trajectory_vi(p, g, stage_axis=1)
    finally:
        bt.SHARED_MIN_STATES = small
    assert not auto.info["shared_successors"] and "differently" in auto.info["shared_successors_reason"]
    np.testing.assert_array_equal(auto.values, base_trajectory_vi(q, g, stage_axis=1, shared_successors=False).values)
    assert shared_auto.info["shared_successors"]
    with pytest.raises(TypeError, match="shared_successors must be True, False or None"):
        base_trajectory_vi(p, g, stage_axis=1, shared_successors="yes")


@pytest.mark.parametrize("lower,upper", [([-1.0, 0.0, -2.0], [1.0, np.inf, 3.0]), ([0.5], [np.inf]),
                                         ([-np.inf, -1.0], [2.0, 1.0]), ([-1.0], [1.0])])
def test_the_box_membership_is_the_polytope_test(lower, upper):
    """The staged pass's compiled membership of a Box (each row a bound on one coordinate, compared directly)
    against the row sums of the general polytope test, on points inside, outside, on the faces and with inf and
    nan coordinates; and a polytope that is not a box keeps the general test."""
    from dcoc.kernels.base_trajectory import polytope_membership
    from dcoc.kernels.cpu import _in_poly
    from dcoc.sets import polytope_form

    C, b = polytope_form(Box(lower, upper))
    fast = polytope_membership(C, b)
    assert fast.py_func.__name__ == "inside_box"
    rng = np.random.default_rng(0)
    n = len(lower)
    special = np.array([np.inf, -np.inf, np.nan, 0.0, -0.0, *np.nan_to_num(lower), *np.nan_to_num(upper)])
    pts = np.concatenate([rng.uniform(-3.0, 4.0, (300, n)), rng.choice(special, (300, n)),
                          np.where(rng.random((300, n)) < 0.5, rng.choice(special, (300, n)),
                                   rng.uniform(-3.0, 4.0, (300, n)))])
    got = [fast(p) for p in pts]
    want = [_in_poly(p, C, b) for p in pts]
    assert got == want
    assert any(got) and not all(got)
    skew = polytope_membership(np.vstack([C, np.full((1, n), 2.0)]), np.append(b, 1.0))
    assert skew.py_func.__name__ == "inside"
