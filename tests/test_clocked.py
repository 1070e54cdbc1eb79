"""The per-level base-trajectory pass run by the nodes of a clock (``clock_axis``, :mod:`dcoc.dp.clocked`): the
level-by-level pass's values bit for bit, a checkpoint resumed, and the cases where it does not apply."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcoc import Box, FiniteControls, Grid, Problem
from dcoc.dp.base_trajectory import base_trajectory_vi
from dcoc.grid import gd
from dcoc.kernels import get_backend, jit
from dcoc.kernels.clock_source import _next_step, line_table
from dcoc.kernels.compiled import _clock_table
from dcoc.kernels.staged_source import _along_last
from dcoc.models.geo_ns import GeoNSModel


def _geo(nodes=(9, 9, 4, 13)):
    """geo-ns on a short horizon (12,000 steps, 120 decisions): r, v, fuel levels, t."""
    model = GeoNSModel(horizon=12_000)
    qr, qv, nf, qt = nodes
    grid = Grid([gd(-7400.0, 7400.0, qr), gd(-0.65, 0.65, qv), np.arange(float(nf)), gd(0.0, 12_000.0, qt)])
    return model.problem(), grid


class _WithoutClock:
    """The numba backend without its record and replay kernels (the level-by-level pass then runs)."""

    def __init__(self):
        self._be = get_backend("numba")

    def __getattr__(self, name):
        if name in ("clock_record", "clock_replay"):
            raise AttributeError(name)
        return getattr(self._be, name)


class _WithoutJump(_WithoutClock):
    """The numba backend whose replays check every successor in turn (``jump=False``)."""

    def __getattr__(self, name):
        return getattr(self._be, name)

    def clock_replay(self, *args, **kw):
        return self._be.clock_replay(*args, jump=False, **kw)


def test_the_jump_changes_what_is_looked_at_not_the_values():
    """Without the jump every successor of the levels above the lowest is looked at, and the values are the jump's
    bit for bit."""
    p, g = _geo()
    kw = dict(stage_axis=2, clock_axis=3, max_steps=400)
    jumped = base_trajectory_vi(p, g, **kw)
    each = base_trajectory_vi(p, g, backend=_WithoutJump(), **kw)
    np.testing.assert_array_equal(np.asarray(each.values), np.asarray(jumped.values))
    assert each.info["replayed_successors"] == each.info["successors"] == jumped.info["successors"] > 0
    assert jumped.info["replayed_successors"] < each.info["replayed_successors"]


@pytest.mark.parametrize("nodes", [(9, 9, 4, 13), (7, 11, 3, 20)])
@pytest.mark.parametrize("values", ["float64", "float32"])
def test_the_clocked_pass_gives_the_level_by_level_values(nodes, values):
    """On two grids (the clock's nodes not multiples of the decision step: successors between nodes), in float64
    and float32: every value of the level-by-level pass, bit for bit, and the same longest base trajectory."""
    p, g = _geo(nodes)
    plain = base_trajectory_vi(p, g, stage_axis=2, max_steps=400, values=values)
    clocked = base_trajectory_vi(p, g, stage_axis=2, clock_axis=3, max_steps=400, values=values)
    assert clocked.success and clocked.iterations == g.shape[3] and clocked.info["clock_axis"] == 3
    assert clocked.info["level_passes"] == g.shape[2]
    assert np.asarray(plain.values).max() > 10  # switching pays: the levels differ
    np.testing.assert_array_equal(np.asarray(clocked.values), np.asarray(plain.values))
    assert clocked.info["longest_base_trajectory"] == plain.info["longest_base_trajectory"]
    # the saturated starts pass over the steps whose line bounds cannot raise them: most successors unseen
    assert 0 < clocked.info["replayed_successors"] < 0.5 * clocked.info["successors"]


def test_an_interrupted_clocked_pass_resumes(tmp_path):
    """Interrupted after 5 clock nodes, resumed from its checkpoint (the final nodes' values in the clock-major file
    beside it, the bounds of the nodes already final rebuilt): the uninterrupted values bit for bit, the resumed
    run doing the nodes left only."""
    p, g = _geo()
    kw = dict(stage_axis=2, clock_axis=3, max_steps=400)
    whole = base_trajectory_vi(p, g, **kw)
    ck, seen = tmp_path / "clock.npz", []

    def stop_at_5(n, e):
        seen.append(n)
        if n == 5:
            raise KeyboardInterrupt

    cut = base_trajectory_vi(p, g, checkpoint=ck, checkpoint_every=1e9, callback=stop_at_5, **kw)
    assert cut.status == "interrupted" and cut.iterations == 5
    later = []
    rest = base_trajectory_vi(p, g, checkpoint=ck, resume=True, callback=lambda n, e: later.append(n), **kw)
    assert rest.success and later == list(range(6, g.shape[3] + 1))
    np.testing.assert_array_equal(np.asarray(rest.values), np.asarray(whole.values))
    with pytest.raises(ValueError, match="other settings"):  # a level-by-level checkpoint counts levels, not nodes
        base_trajectory_vi(p, g, checkpoint=ck, resume=True, stage_axis=2, max_steps=400)


def test_the_clocked_checkpoint_keeps_the_final_nodes_clock_major(tmp_path):
    """The values stay in memory (a node's values lie one in every nt: written through a mapped file, each node
    would touch all its pages); at each checkpoint the nodes final since the last are copied into
    CHECKPOINT.nodes.npy, row i = node i. After 5 nodes the file holds exactly those nodes' values of the whole
    solve, and the rows not final are zero; a damaged or missing file is refused by name."""
    p, g = _geo()
    kw = dict(stage_axis=2, clock_axis=3, max_steps=400)
    whole = np.asarray(base_trajectory_vi(p, g, **kw).values).reshape(g.shape)
    ck = tmp_path / "clock.npz"

    def stop_at_5(n, e):
        if n == 5:
            raise KeyboardInterrupt

    cut = base_trajectory_vi(p, g, checkpoint=ck, checkpoint_every=0.0, callback=stop_at_5, **kw)
    assert not isinstance(cut.values, np.memmap)
    rows = np.load(f"{ck}.nodes.npy")
    nt = g.shape[3]
    assert rows.shape == (nt, g.size // nt)
    np.testing.assert_array_equal(rows[nt - 5:], np.moveaxis(whole, 3, 0)[nt - 5:].reshape(5, -1))
    assert np.abs(rows[nt - 5:]).max() > 10 and not rows[: nt - 5].any()
    bad = rows.copy()
    bad[nt - 2, 3] = np.nan
    np.save(f"{ck}.nodes.npy", bad)
    with pytest.raises(ValueError, match=r"nodes.npy holds NaN or inf \(node 11\)"):
        base_trajectory_vi(p, g, checkpoint=ck, resume=True, **kw)
    np.save(f"{ck}.nodes.npy", rows[:, :-1])
    with pytest.raises(ValueError, match=r"nodes.npy holds float64 .*, expected float64"):
        base_trajectory_vi(p, g, checkpoint=ck, resume=True, **kw)
    (tmp_path / "clock.npz.nodes.npy").unlink()
    with pytest.raises(ValueError, match="its values file .*nodes.npy cannot be opened"):
        base_trajectory_vi(p, g, checkpoint=ck, resume=True, **kw)


def test_a_backend_without_the_kernels_runs_level_by_level():
    p, g = _geo()
    with pytest.warns(UserWarning, match="no clock_record; the pass runs level by level"):
        res = base_trajectory_vi(p, g, stage_axis=2, clock_axis=3, max_steps=400, backend=_WithoutClock())
    np.testing.assert_array_equal(np.asarray(res.values),
                                  np.asarray(base_trajectory_vi(p, g, stage_axis=2, max_steps=400).values))


def test_clock_axis_refuses_what_it_cannot_order():
    p, g = _geo()
    with pytest.raises(ValueError, match="clock_axis needs stage_axis"):
        base_trajectory_vi(p, g, clock_axis=3)
    with pytest.raises(ValueError, match="clock_axis must differ from stage_axis"):
        base_trajectory_vi(p, g, stage_axis=2, clock_axis=2)
    with pytest.raises(ValueError, match="clock_axis must be state 3, the last state besides stage_axis, got 1"):
        base_trajectory_vi(p, g, stage_axis=2, clock_axis=1)
    with pytest.raises(ValueError, match="clock_axis must be a state index in 0 .. 3, got 7"):
        base_trajectory_vi(p, g, stage_axis=2, clock_axis=7)
    with pytest.raises(ValueError, match="clock_axis"):
        base_trajectory_vi(p, g, stage_axis=2, clock_axis=-1)


def _drifting(clock_step, fuel_drag):
    """x' = (x + 0.3 - 0.5 u (1 + fuel_drag b), b - |u|, t + clock_step): a drift out of [0, 4] in x, a budget b
    of whole units, a clock t; the drift depends on the budget where fuel_drag."""
    @jit
    def step(x, u, t, out):
        out[0] = x[0] + 0.3 - 0.5 * u[0] * (1.0 + fuel_drag * x[1])
        out[1] = x[1] - abs(u[0])
        out[2] = x[2] + clock_step

    f = (lambda x, u: np.stack([x[..., 0] + 0.3 - 0.5 * u[..., 0] * (1.0 + fuel_drag * x[..., 1]),
                                x[..., 1] - np.abs(u[..., 0]), x[..., 2] + clock_step + 0.0 * x[..., 0]], axis=-1))
    p = Problem(f, Box([0.0, 0.0, -10.0], [4.0, 3.0, 10.0]), FiniteControls([[0.0], [1.0]]), jit_dynamics=step)
    return p, Grid([np.linspace(0.0, 4.0, 9), np.arange(4.0), np.linspace(-10.0, 10.0, 11)])


def test_the_clock_must_run_forward_and_the_levels_move_alike():
    """A clock that runs backwards, and dynamics of the other axes that depend on the level, are refused; a forward
    clock on the same problem gives the level-by-level values."""
    p, g = _drifting(0.7, 0.0)
    plain = base_trajectory_vi(p, g, stage_axis=1, max_steps=200)
    clocked = base_trajectory_vi(p, g, stage_axis=1, clock_axis=2, max_steps=200)
    np.testing.assert_array_equal(np.asarray(clocked.values), np.asarray(plain.values))
    back, _ = _drifting(-0.7, 0.0)
    with pytest.raises(ValueError, match="clock_axis=2 does not apply: a successor of a start at node"):
        base_trajectory_vi(back, g, stage_axis=1, clock_axis=2, max_steps=200)
    drag, _ = _drifting(0.7, 0.5)
    with pytest.raises(ValueError, match="clock_axis does not apply: control"):
        base_trajectory_vi(drag, g, stage_axis=1, clock_axis=2, max_steps=200)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-5.0, 5.0), min_size=2, max_size=9), st.integers(1, 40), st.integers(0, 2**31),
       st.floats(-2.0, 50.0), st.integers(0, 45))
def test_the_jump_finds_the_first_step_whose_line_bound_may_raise(line, K, seed, v, k):
    """_next_step over line_table against a scan of every step: the first step k' >= k (none: K) whose line bound
    (k' + 1 + the line interpolated at its node and fraction, -inf where the step has no successor) exceeds v."""
    rng = np.random.default_rng(seed)
    line = np.asarray(line)
    tct = rng.integers(-1, line.size - 1, K)
    tft = np.where(rng.random(K) < 0.3, 0.0, rng.random(K))
    table = line_table(line, tct, tft, 0, 1)
    cix, frac = np.zeros(1, dtype=np.int64), np.zeros(1)

    def bound(j):
        if tct[j] < 0:
            return -np.inf
        cix[0], frac[0] = tct[j], tft[j]
        return _along_last(j + 1.0, line, 0, 1, 0, cix, frac)

    bounds = [bound(j) for j in range(K)]
    assert table[0].tolist() == bounds
    want = next((j for j in range(k, K) if bounds[j] > v), max(K, k))
    assert _next_step(table, k, v) == want


def test_the_clock_table_merges_the_threads_and_sees_disagreement():
    """Threads that saw different steps merge into one table (a step no thread saw ends it); a thread whose
    successors of a step differed, or two threads that saw a step differently, make the clock not the same."""
    tct = np.array([[3, -1, 5, -1, -1], [3, 4, -1, 6, -1]])
    tft = np.array([[0.5, 0.0, 0.25, 0.0, 0.0], [0.5, 0.75, 0.0, 0.125, 0.0]])
    t = _clock_table(tct, tft, np.array([True, True]))
    assert t["same_clock"] and t["tct"].tolist() == [3, 4, 5, 6] and t["tft"].tolist() == [0.5, 0.75, 0.25, 0.125]
    assert not _clock_table(tct, tft, np.array([True, False]))["same_clock"]
    other = tft.copy()
    other[1, 0] = 0.625
    assert not _clock_table(tct, other, np.array([True, True]))["same_clock"]
    none = _clock_table(np.full((2, 3), -1), np.zeros((2, 3)), np.array([True, True]))
    assert none["same_clock"] and none["tct"].size == 0
