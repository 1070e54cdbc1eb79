"""The backend seam: every kernel of every backend against the NumPy/SciPy reference backend on random problems
(deterministic, stochastic, hybrid, base-trajectory stored and per-level), one sweep at a time, from random values,
gains and previous errors, for every gain rule and both sweep orders. The reference itself is checked against the
definitions elsewhere (closed forms and exact linear systems in the other test files)."""

import numpy as np
import pytest

from dcoc import (Box, FiniteControls, Grid, MarkovChain, ModeModel, Problem, StochasticProblem, kernels,
                  value_iteration)
from dcoc.dp import GainRule
from dcoc.interpolation import method_code
from dcoc.kernels.common import GridArrays
from dcoc.kernels import get_backend
from dcoc.operator import StencilOperator
from dcoc.sets import polytope_form
from dcoc.stochastic_operator import StochasticOperator

from backend_wrappers import WithoutCellMaxima

REF = get_backend("numpy")


def _assert_rounding_below(got, plain, d, levels=1):
    """``got`` (a bounded pass's maxima) is ``plain`` (the plain pass's) or below it by at most the rounding of an
    interpolation over d axes per level, (2^d + 2d + 5) u |plain| (dcoc.kernels.base_trajectory._may_raise): a
    skipped candidate is never worth more than that above the best."""
    got, plain = np.asarray(got, dtype=float), np.asarray(plain, dtype=float)
    assert np.all(got <= plain)
    tol = levels * (2.0**d + 2 * d + 5) * 2.0**-53 * np.abs(plain)
    bad = plain - got > tol
    assert not bad.any(), f"{int(bad.sum())} maxima lower by up to {float(np.max(plain - got)):.3g}"
BACKENDS = [b for b in kernels.available_backends() if b != "numpy"]
RULES = [GainRule(1.0), GainRule(1.3), GainRule(0.8, 0.05, bounds=(0.5, 1.6)), GainRule(1.1, 0.02, 0.9), "per-state"]
RULE_IDS = ["k1", "k1.3", "adaptive", "damped", "k-per-state"]


def _problem(rng, yield_kind):
    A = np.eye(2) + 0.15 * rng.standard_normal((2, 2))
    B = rng.standard_normal((2, 1))
    c = 0.1 * rng.standard_normal(2)

    def f(x, u):
        return x @ A.T + u @ B.T + c + 0.05 * np.sin(3 * x[..., ::-1])

    g = None if yield_kind == "time" else (lambda x, u: 1.0 + 0.3 * np.abs(u[..., 0]) + 0.1 * x[..., 0] ** 2)
    return Problem(f, Box([-1.0, -1.2], [1.0, 0.9]), FiniteControls([[-0.4], [0.0], [0.3]]), g)


def _grid():
    return Grid([np.linspace(-1.0, 1.0, 7), np.array([-1.2, -0.7, -0.1, 0.4, 0.9])])


def _state(rng, rule, size):
    """Random gains of ``rule``'s shape: one for all states under a constant rule (as GainRule.state makes them),
    one per state under the adaptive rules; ``"per-state"``: a constant rule with a gain per state."""
    gain = GainRule(1.0).state(size) if rule == "per-state" else rule.state(size)
    if rule == "per-state":
        gain.K = np.ones(size)
    gain.K[:] = (1.0 if rule == "per-state" else rule.k0) + 0.1 * rng.standard_normal(gain.K.size)
    gain.e_prev[:] = rng.standard_normal(gain.e_prev.size)
    return gain


def _one_sweep(op, backend, V0, sweep, active, gain):
    """One sweep of ``op`` on ``backend`` from copies of V0 and the gains: (written values, (max |e|, dv), gains)."""
    V = V0.copy()
    W = V if sweep == "inplace" else np.full_like(V, -7.0)
    gs = kernels.GainState(gain.K.copy(), gain.e_prev.copy(), gain.mode, gain.delta, gain.zeta, gain.kmin, gain.kmax)
    out = op.sweep(backend, V, W, active, gs)
    return W.copy(), out, gs


def _compare(a, b):
    (fast, out_fast, g_fast), (ref, out_ref, g_ref) = a, b
    np.testing.assert_allclose(out_fast[0], out_ref[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out_fast[1], out_ref[1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g_fast.K, g_ref.K, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g_fast.e_prev, g_ref.e_prev, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("yield_kind", ["time", "state"])
@pytest.mark.parametrize("rule", RULES, ids=RULE_IDS)
@pytest.mark.parametrize("sweep", ["jacobi", "inplace"])
def test_deterministic_sweep_matches_reference(backend, seed, yield_kind, rule, sweep):
    rng = np.random.default_rng(seed)
    p, g = _problem(rng, yield_kind), _grid()
    op = StencilOperator(p, g)
    active = op.in_G & (rng.random(g.size) > 0.1)
    V0 = np.where(op.in_G, rng.random(g.size) * 5, 0.0)
    gain = _state(rng, rule, g.size)
    _compare(*(_one_sweep(op, b, V0, sweep, active, gain) for b in (get_backend(backend), REF)))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", range(3))
def test_backup_matches_reference(backend, seed):
    rng = np.random.default_rng(seed)
    p, g = _problem(rng, "state"), _grid()
    _compare_backups(StencilOperator(p, g), backend, rng.random(g.size))


def _compare_backups(op, backend, Vn):
    """One backup of ``op`` from Vn on ``backend`` and on the reference: the same values."""
    outs = []
    for b in (get_backend(backend), REF):
        out = np.full(Vn.size, np.nan)
        b.backup(Vn, out, 0, op.block, op.in_G)
        outs.append(out)
    np.testing.assert_allclose(outs[0], outs[1], rtol=1e-12, atol=1e-12)


def _coasting(rng, yield_kind):
    """x = [position, speed, fuel, stage]: the coast (u = 0) keeps the fuel on its node and moves the stage up one
    node (at the top node: fraction 1 on the last cell), a burn spends a non-node amount of fuel; the speed axis has
    one point (always exact)."""
    a = 0.2 + 0.1 * rng.random()

    def f(x, u):
        y = np.array(x, dtype=float, copy=True)
        y[..., 0] = x[..., 0] + a * (1.0 - x[..., 2]) - 0.3 * u[..., 0]
        y[..., 2] = x[..., 2] - 0.37 * np.abs(u[..., 0])
        y[..., 3] = np.minimum(x[..., 3] + 1.0, 3.0)
        return y

    g = None if yield_kind == "time" else (lambda x, u: 1.0 + 0.3 * np.abs(u[..., 0]) + 0.1 * x[..., 0] ** 2)
    p = Problem(f, Box([0.0, 0.0, 0.0, 0.0], [2.0, 0.0, 2.0, 3.0]), FiniteControls([[0.0], [1.0], [-1.0]]), g)
    return p, Grid([np.linspace(0.0, 2.0, 9), np.zeros(1), np.linspace(0.0, 2.0, 6), np.arange(4.0)])


def test_exact_axes_found_per_control():
    """The coast's successors lie on the fuel and stage nodes (and on the single speed node); a burn's only on the
    stage and speed nodes."""
    from dcoc.kernels.cpu import exact_axes

    op = StencilOperator(*_coasting(np.random.default_rng(0), "time"))
    assert exact_axes(op.block.base, op.block.frac) == ((1, 2, 3), (1, 3), (1, 3))
    assert exact_axes(op.block.base, op.block.frac, chunk=7) == ((1, 2, 3), (1, 3), (1, 3))
    frac = op.block.frac.copy()
    frac[5, 0, 2] = 0.25  # one successor off a node: that axis is no longer exact for that control
    assert exact_axes(op.block.base, frac) == ((1, 3), (1, 3), (1, 3))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("yield_kind", ["time", "state"])
@pytest.mark.parametrize("sweep", ["jacobi", "inplace"])
def test_sweep_without_exact_axes_matches_reference(backend, seed, yield_kind, sweep):
    """The stencils that leave out the corners of exact axes (per control) give the reference's full multilinear
    interpolation, in sweeps and in the backup."""
    rng = np.random.default_rng(seed)
    p, g = _coasting(rng, yield_kind)
    op = StencilOperator(p, g)
    V0 = np.where(op.in_G, rng.random(g.size) * 5, 0.0)
    active = op.in_G & (rng.random(g.size) < 0.9)
    gain = _state(rng, RULES[2], g.size)
    _compare(*(_one_sweep(op, b, V0, sweep, active, gain) for b in (get_backend(backend), REF)))
    _compare_backups(op, backend, V0)


def _stochastic(rng, modes):
    P = rng.random((3, 3)) + 0.1
    P /= P.sum(axis=1, keepdims=True)
    chain = MarkovChain(np.array([-0.2, 0.0, 0.25]), P)
    mm = None
    if modes:
        P2 = rng.random((3, 3)) + 0.1
        P2 /= P2.sum(axis=1, keepdims=True)
        mm = ModeModel(2, lambda x, u, w: np.stack([np.where(x[:, 0] > 0, 0.6, 1.0),
                                                    np.where(x[:, 0] > 0, 0.4, 0.0)], axis=1), np.stack([P, P2]))

    def f(x, u, w, theta=None):
        y = np.stack([0.9 * x[..., 0] + 0.3 * x[..., 1] + w[..., 0], x[..., 1] + u[..., 0] - 0.1 * x[..., 0]], axis=-1)
        return y if theta is None else y - 0.3 * (theta == 1)[..., None]

    dyn = f if modes else (lambda x, u, w: f(x, u, w))
    return StochasticProblem(dyn, Box([-1.0, -1.2], [1.0, 0.9]), FiniteControls([[-0.3], [0.0], [0.2]]), chain,
                             modes=mm)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("modes", [False, True], ids=["stochastic", "hybrid"])
@pytest.mark.parametrize("rule", RULES, ids=RULE_IDS)
@pytest.mark.parametrize("sweep", ["jacobi", "inplace"])
def test_stochastic_sweep_matches_reference(backend, modes, rule, sweep):
    rng = np.random.default_rng(5 + modes)
    p, g = _stochastic(rng, modes), _grid()
    op = StochasticOperator(p, g)
    size = op.value_in_G.size
    active = op.value_in_G & (rng.random(size) > 0.1)
    V0 = np.where(op.value_in_G, rng.random(size) * 5, 0.0)
    gain = _state(rng, rule, size)
    _compare(*(_one_sweep(op, b, V0, sweep, active, gain) for b in (get_backend(backend), REF)))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("method", ["linear", "nearest", "cubic"])
def test_interpolation_matches_reference(backend, method):
    rng = np.random.default_rng(3)
    g = Grid([np.linspace(-1.0, 1.0, 7), np.linspace(0.0, 2.0, 5), np.linspace(3.0, 4.0, 2)])
    ga = GridArrays.from_grid(g)
    V = rng.standard_normal(g.size)
    X = np.column_stack([rng.uniform(-1.2, 1.2, 500), rng.uniform(-0.1, 2.1, 500), rng.uniform(3.0, 4.0, 500)])
    X[:10, 0] = g.axes[0][:10 % 7 + 3][:1]  # on grid nodes too
    a = get_backend(backend).interpolate(V, ga, X, method_code(method))
    b = REF.interpolate(V, ga, X, method_code(method))
    np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("d", [1, 2, 3])
def test_interpolate_rows_matches_reference_and_the_interpolant_per_column(backend, d):
    """A stochastic policy's F(x, w') for every w' at once: bit for bit the reference's, and each column the
    scalar interpolant of that column (points inside the grid, some on nodes)."""
    from dcoc.interpolation import locate

    rng = np.random.default_rng(d)
    g = Grid([np.linspace(-1.0, 1.0, 7), np.array([0.0, 0.3, 1.1, 2.0]), np.linspace(3.0, 4.0, 3)][:d])
    ga = GridArrays.from_grid(g)
    V = rng.standard_normal((g.size, 5))
    X = np.column_stack([rng.uniform(a[0], a[-1], 400) for a in g.axes])
    X[:40, 0] = g.axes[0][rng.integers(0, 7, 40)]  # on nodes of the first axis: zero fractions
    base, frac = locate(g, X)
    offsets = kernels.corner_offsets(g.strides, g.shape)
    a = get_backend(backend).interpolate_rows(V, base, frac, offsets)
    b = REF.interpolate_rows(V, base, frac, offsets)
    assert a.shape == (400, 5) and np.array_equal(a, b)
    for j in range(5):
        column = REF.interpolate(np.ascontiguousarray(V[:, j]), ga, X, method_code("linear"))
        np.testing.assert_allclose(a[:, j], column, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_base_trajectory_sweep_matches_reference(backend):
    from dcoc.dp.base_trajectory import _base_trajectories
    from dcoc.interpolation import locate

    rng = np.random.default_rng(7)
    f = (lambda x, u: np.stack([x[..., 0] + 0.37 + 0.1 * x[..., 1], x[..., 1] - 0.6 * u[..., 0]], axis=-1))
    p = Problem(f, Box([0.0, -1.0], [4.0, 1.0]), FiniteControls([[0.0], [1.0], [-1.0]]))
    g = Grid([np.linspace(0.0, 4.0, 9), np.linspace(-1.0, 1.0, 5)])
    ptr, pts, tsteps, V0 = _base_trajectories(p, g.points(), np.zeros(1), 1000)
    U = p.U.points[1:]
    base = np.full((len(pts), 2), -1, dtype=np.int32)
    frac = np.zeros((len(pts), 2, 2), dtype=np.float32)
    for j, u in enumerate(U):
        Y = f(pts, np.broadcast_to(u, (len(pts), 1)))
        b, fr = locate(g, Y)
        b[~p.in_G(Y)] = -1
        base[:, j], frac[:, j] = b, fr
    active = p.in_G(g.points())
    V = V0 + rng.random(g.size)
    for frozen in (np.zeros(g.size, bool), np.ones(g.size, bool), rng.random(g.size) < 0.5):  # per state
        outs = []
        best0 = rng.integers(0, 2, g.size) + ptr[:-1] * 2
        for b in (get_backend(backend), REF):
            W = np.zeros(g.size)
            best = best0.copy()
            e = b.base_trajectory_sweep(V, W, ptr, tsteps, base, frac, g_offsets(g), active, best, frozen)
            outs.append((W, best, e))
        np.testing.assert_allclose(outs[0][0], outs[1][0], rtol=1e-12)
        np.testing.assert_array_equal(outs[0][1], outs[1][1])
        assert outs[0][2] == pytest.approx(outs[1][2], rel=1e-12)
        order = rng.permutation(g.size)  # in place, in a given order: each state sees the values so far
        outs = []
        for b in (get_backend(backend), REF):
            W = V.copy()
            best = best0.copy()
            e = b.base_trajectory_sweep(W, W, ptr, tsteps, base, frac, g_offsets(g), active, best, frozen, order)
            outs.append((W, best, e))
        np.testing.assert_allclose(outs[0][0], outs[1][0], rtol=1e-12)
        np.testing.assert_array_equal(outs[0][1], outs[1][1])
        assert outs[0][2] == pytest.approx(outs[1][2], rel=1e-12)


def g_offsets(g):
    return kernels.corner_offsets(g.strides, g.shape)


@pytest.mark.parametrize("backend", BACKENDS)
def test_staged_level_matches_reference(backend):
    """A resource level pass with compiled dynamics: x = [position, fuel]; the base control coasts, a burn spends one
    fuel level and pushes back."""
    from dcoc.kernels import jit

    @jit
    def step(x, u, t, out):
        out[0] = x[0] + 0.3
        out[1] = x[1] - u[0]
        if u[0] > 0:
            out[0] = x[0] - 0.9

    f = (lambda x, u: np.stack([np.where(u[..., 0] > 0, x[..., 0] - 0.9, x[..., 0] + 0.3), x[..., 1] - u[..., 0]],
                               axis=-1))
    p = Problem(f, Box([0.0, 0.0], [3.0, 3.0]), FiniteControls([[0.0], [1.0]]), jit_dynamics=step)
    g = Grid([np.linspace(0.0, 3.0, 13), np.arange(4.0)])
    V = np.random.default_rng(2).random(g.size)
    pts = np.column_stack([g.axes[0], np.full(13, 2.0)])
    a = get_backend(backend).staged_level(p, pts, p.U.points[1:], np.zeros(1), V, g, "clamp", 1000)
    b = REF.staged_level(p, pts, p.U.points[1:], np.zeros(1), V, g, "clamp", 1000)
    np.testing.assert_allclose(a[0], b[0], rtol=1e-12)
    assert a[1] == b[1]


def _exact_axes_case(seed):
    """Four axes, two of them (a non-uniform one and the level) hit exactly by some successors and not by others;
    the compiled step made anew at each call (a new dispatcher, as a new model instance gives)."""
    from dcoc.kernels import jit

    @jit
    def step(x, u, t, out):
        out[0] = x[0] + 0.13 + 0.29 * u[0] - 0.07 * u[1]
        out[1] = x[1] if u[1] == 0 else x[1] - 0.35 * u[1]
        out[2] = x[2] - abs(u[0]) - abs(u[1])
        out[3] = x[3] + 0.05 * x[0] + 0.2 * u[0]

    def f(x, u):
        y = np.array(x, dtype=float, copy=True)
        y[..., 0] = x[..., 0] + 0.13 + 0.29 * u[..., 0] - 0.07 * u[..., 1]
        y[..., 1] = np.where(u[..., 1] == 0, x[..., 1], x[..., 1] - 0.35 * u[..., 1])
        y[..., 2] = x[..., 2] - np.abs(u[..., 0]) - np.abs(u[..., 1])
        y[..., 3] = x[..., 3] + 0.05 * x[..., 0] + 0.2 * u[..., 0]
        return y

    U = FiniteControls([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [1.0, -1.0]])
    p = Problem(f, Box([0.0, -1.0, 0.0, -1.0], [4.0, 1.0, 3.0, 1.0]), U, jit_dynamics=step)
    g = Grid([np.linspace(0.0, 4.0, 9), np.array([-1.0, -0.3, 0.05, 0.4, 1.0]), np.arange(4.0),
              np.linspace(-1.0, 1.0, 6)])
    rng = np.random.default_rng(seed)
    V = rng.random(g.size)
    pts = np.column_stack([rng.uniform(0.0, 1.5, 40), rng.choice(g.axes[1], 40), np.full(40, 3.0),
                           rng.uniform(-0.5, 0.5, 40)])
    return p, g, V, pts


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_staged_level_skips_only_exact_axes(backend, seed):
    """Four axes, two of them (a non-uniform one and the level) hit exactly by some successors and not by others:
    the compiled pass, which leaves out the corners of exact axes and reuses an axis's cell between controls, gives
    the reference's full multilinear interpolation."""
    p, g, V, pts = _exact_axes_case(seed)
    U = p.U
    a = get_backend(backend).staged_level(p, pts, U.points[1:], np.zeros(2), V, g, "clamp", 1000)
    b = REF.staged_level(p, pts, U.points[1:], np.zeros(2), V, g, "clamp", 1000)
    np.testing.assert_allclose(a[0], b[0], rtol=1e-12)
    assert a[1] == b[1]


def _level_bound(be, V, g, axis, level, block=1):
    """``cell_maxima`` of one level's slice of V along every axis of the slice but the last, over blocks of
    ``block`` cells."""
    from dcoc.kernels.common import block_maxima

    shape = [q for i, q in enumerate(g.shape) if i != axis]
    below = np.take(V.reshape(g.shape), level, axis=axis).reshape(-1)
    return block_maxima(be.cell_maxima(below, shape, range(len(shape) - 1)), shape, block)


def test_block_maxima_is_the_largest_value_of_each_block():
    """Against the blocks' maxima taken directly, on shapes that blocks do not divide; block 1 is the identity."""
    from dcoc.kernels.common import block_maxima, block_shape

    rng = np.random.default_rng(5)
    for shape in [(5,), (7, 3), (4, 9, 6), (3, 1, 5, 2)]:
        M = rng.random(shape)
        np.testing.assert_array_equal(block_maxima(M.reshape(-1), shape, 1), M.reshape(-1))
        for block in (2, 4):
            got = block_maxima(M.reshape(-1), shape, block).reshape(block_shape(shape, block))
            for idx in np.ndindex(*got.shape):
                sel = tuple(slice(b * block, (b + 1) * block) for b in idx[:-1]) + (idx[-1],)
                assert got[idx] == M[sel].max()


@pytest.mark.skipif("numba" not in BACKENDS, reason="the compiled backend")
@pytest.mark.parametrize("values", ["float64", "float32"])
@pytest.mark.parametrize("plateaus", [False, True])
@pytest.mark.parametrize("seed,block", [(0, 1), (1, 1), (2, 1), (0, 2), (1, 4)])
def test_staged_level_with_bounds_skips_nothing_that_counts(seed, block, plateaus, values):
    """The per-level pass given level 2's cell maxima, over blocks of ``block`` cells (successors on level 2 that
    cannot raise a start's maximum skipped; the switch [1, -1] lands on level 1, never skipped), gives the plain
    pass's numbers to within the rounding of an interpolation and never above them, on values with plateaus
    (ties, attained bounds) too, and on float32 values; and where the bound is lowered below every value (no
    longer a bound), it does not."""
    p, g, V, pts = _exact_axes_case(seed)
    if plateaus:
        V = np.floor(4.0 * V)
    V = V.astype(values)
    be = get_backend("numba")
    U_switch = p.U.points[1:]
    plain = be.staged_level(p, pts, U_switch, np.zeros(2), V, g, "clamp", 1000)
    bound = _level_bound(be, V, g, 2, 2, block)
    got = be.staged_level(p, pts, U_switch, np.zeros(2), V, g, "clamp", 1000, bound=bound, stage=(2, 2), block=block)
    _assert_rounding_below(got[0], plain[0], 3)
    assert got[1] == plain[1]
    low = be.staged_level(p, pts, U_switch, np.zeros(2), V, g, "clamp", 1000, bound=bound - float(V.max()) - 1.0,
                          stage=(2, 2), block=block)
    assert np.any(low[0] < plain[0])


@pytest.mark.skipif("numba" not in BACKENDS, reason="the compiled backend")
@pytest.mark.parametrize("block", [1, 2])
def test_staged_level_slice_bound_follows_the_values_along_the_last_axis(block):
    """Values that rise steeply along the last axis (the bound's line of slice maxima between two nodes is well
    above the lower node's): the pass that skips by the line, and then by the cells, still gives the plain pass's
    numbers to within rounding (a line taken at the lower node only would skip successors that count)."""
    p, g, V, pts = _exact_axes_case(3)
    V = (10.0 * np.indices(g.shape)[3] + 0.01 * V.reshape(g.shape)).reshape(-1)
    be = get_backend("numba")
    args = (p, pts, p.U.points[1:], np.zeros(2), V, g, "clamp", 1000)
    plain = be.staged_level(*args)
    got = be.staged_level(*args, bound=_level_bound(be, V, g, 2, 2, block), stage=(2, 2), block=block)
    _assert_rounding_below(got[0], plain[0], 3)


@pytest.mark.skipif("numba" not in BACKENDS, reason="the compiled backend")
def test_staged_level_refuses_a_bound_it_cannot_place():
    p, g, V, pts = _exact_axes_case(0)
    be = get_backend("numba")
    bound = _level_bound(be, V, g, 2, 2)
    args = (p, pts, p.U.points[1:], np.zeros(2), V, g, "clamp", 1000)
    with pytest.raises(ValueError, match="stage"):
        be.staged_level(*args, bound=bound)
    with pytest.raises(ValueError, match="bound must hold one value per block of 1 cells of a level of state 2"):
        be.staged_level(*args, bound=bound[:-1], stage=(2, 2))
    with pytest.raises(ValueError, match="bound must hold one value per block of 2 cells"):
        be.staged_level(*args, bound=bound, stage=(2, 2), block=2)
    with pytest.raises(ValueError, match="block must be a power of 2, got 3"):
        be.staged_level(*args, bound=bound, stage=(2, 2), block=3)


@pytest.mark.skipif("numba" not in BACKENDS, reason="the compiled backend")
def test_the_per_level_pass_with_bounds_gives_every_value_of_the_plain_one(monkeypatch):
    """A whole per-level solve (four fuel levels, a switch that drops two) through the compiled backend, which
    skips by the level below's cell maxima (per cell, and over blocks of 4 cells), equals the one through the same
    backend without ``cell_maxima`` to within a rounding of the interpolation per level, never above it."""
    from dcoc.dp import base_trajectory as bt

    p, g, _, _ = _exact_axes_case(1)
    be = get_backend("numba")
    b = bt.base_trajectory_vi(p, g, stage_axis=2, backend=WithoutCellMaxima(be), shared_successors=False)
    assert b.success and np.asarray(b.values).max() > 3
    for limit in (bt.LEVEL_BOUND_BYTES, 8 * 36):  # cells; blocks of 4 cells (a level's 9 x 5 x 6 nodes: 3 x 2 x 6)
        monkeypatch.setattr(bt, "LEVEL_BOUND_BYTES", limit)
        a = bt.base_trajectory_vi(p, g, stage_axis=2, backend=be, shared_successors=False)
        assert a.success
        _assert_rounding_below(a.values, b.values, 3, levels=4)


def test_level_bound_takes_the_smallest_block_that_fits():
    """The smallest power of 2 whose bound fits the limit, but never blocks of more than LEVEL_BLOCK_MAX (4) cells
    along an axis: with 8 bytes (one value) the bound is blocks of 4 (3 x 2 x 6 values), not one block covering
    the 9 x 5 cells; and each entry the largest of its block's cells (a brute-force maximum)."""
    from dcoc.dp.base_trajectory import LEVEL_BLOCK_MAX, level_bound

    assert LEVEL_BLOCK_MAX == 4
    maxima = np.random.default_rng(3).random(9 * 5 * 6)
    for limit, block, size in [(8 * 270, 1, 270), (8 * 269, 2, 5 * 3 * 6), (8 * 36, 4, 3 * 2 * 6), (8, 4, 36)]:
        bound, got = level_bound(maxima, (9, 5, 6), limit)
        assert (got, bound.size) == (block, size)
        A, B = maxima.reshape(9, 5, 6), bound.reshape(-(-9 // block), -(-5 // block), 6)
        for i, j in np.ndindex(B.shape[:2]):
            np.testing.assert_array_equal(B[i, j], A[i * block:(i + 1) * block, j * block:(j + 1) * block].max(
                axis=(0, 1)))


def _simulate_case(returns: bool = False):
    """A greedy closed loop of the problem (1.1) on a fine grid, its compiled step made anew at each call (returning
    1.0 where ``returns``, which the first-class signature does not fit); the arguments of ``simulate_greedy``."""
    from dcoc.kernels import jit

    @jit
    def step(x, u, t, out):
        out[0] = x[0] + 1.0 - u[0]
        out[1] = x[1] - 0.1 * u[0]

    @jit
    def step_returning(x, u, t, out):
        step(x, u, t, out)
        return 1.0

    f = (lambda x, u: np.stack([x[..., 0] - u[..., 0] + 1, x[..., 1] - 0.1 * u[..., 0]], axis=-1))
    p = Problem(f, Box([-3, 0], [3, 1], atol=1e-9), FiniteControls(np.linspace(0, 1, 11)[:, None]),
                jit_dynamics=step)
    g = Grid([np.linspace(-3, 3, 61), np.linspace(0, 1, 101)])
    res = value_iteration(p, g, initial=0.0, eps=1e-9)
    vf = res.value_function()
    C, b = polytope_form(p.G)
    return (step_returning if returns else step, np.array([-3.0, 1.0]), 0, p.U.points, res.policy().order, 1.0,
            vf.values, vf.arrays, 0, C, b, C, b, 100, 1, 1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_simulate_greedy_matches_reference(backend):
    args = _simulate_case()
    out_a = get_backend(backend).simulate_greedy(*args)
    out_b = REF.simulate_greedy(*args)
    assert out_a[0] == out_b[0] == 17 and out_a[1] == out_b[1]
    np.testing.assert_allclose(out_a[2], out_b[2])
    np.testing.assert_array_equal(out_a[4], out_b[4])


@pytest.mark.skipif("numba" not in BACKENDS, reason="the compiled backend")
def test_the_first_class_closed_loop_serves_every_model_and_the_direct_one_gives_its_numbers():
    """Two models' steps run the closed loop compiled once for a first-class step (the form with the step compiled
    in is not compiled for them); a step that does not fit that signature runs the direct form, with the same
    trajectory bit for bit."""
    from dcoc.kernels import cpu

    direct = cpu._point_kernels(2)[2]
    before = len(direct.signatures)
    first = [get_backend("numba").simulate_greedy(*_simulate_case()) for _ in range(2)]
    assert len(direct.signatures) == before
    other = get_backend("numba").simulate_greedy(*_simulate_case(returns=True))
    assert len(direct.signatures) == before + 1
    for out in (first[1], other):
        assert out[:2] == first[0][:2]
        for a, b in zip(out[2:], first[0][2:]):
            np.testing.assert_array_equal(a, b)


def test_whole_solves_agree_across_backends():
    """A full value iteration on each backend: the same iterations and values (the contract at the solver level)."""
    f = (lambda x, u: np.stack([x[..., 0] - u[..., 0] + 1, x[..., 1] - 0.1 * u[..., 0]], axis=-1))  # (1.1)
    p = Problem(f, Box([-3, 0], [3, 1], atol=1e-9), FiniteControls(np.linspace(0, 1, 5)[:, None]),
                lambda x, u: 1.0 + 0.2 * u[..., 0])
    g = Grid([np.linspace(-3, 3, 13), np.linspace(0, 1, 11)])
    runs = [value_iteration(p, g, gain=0.9, learning_rate=0.001, gain_bounds=(0.5, 1.05), sweep=s,
                            eps=1e-8, initial=0.0, backend=b)
            for s in ("jacobi", "inplace") for b in (*BACKENDS, "numpy")]
    for a, b in zip(runs[::2], runs[1::2]):
        assert a.success and a.iterations == b.iterations
        np.testing.assert_allclose(a.values, b.values, rtol=1e-10, atol=1e-10)


def test_backend_names_and_objects_are_checked():
    with pytest.raises(ValueError, match="backend must be one of"):
        value_iteration(_problem(np.random.default_rng(0), "time"), _grid(), backend="cuda-please")
    with pytest.raises(TypeError, match="lacks"):
        get_backend(object())
    with pytest.raises(TypeError, match="lacks"):
        kernels.register_backend("half", type("Half", (), {"sweep": staticmethod(lambda *a: None)})())
    kernels.register_backend("mine", REF)
    try:
        assert get_backend("mine") is REF and "mine" in kernels.available_backends()
    finally:
        kernels._REGISTERED.pop("mine")


def test_nothing_outside_kernels_imports_numba():
    import pathlib
    import re

    root = pathlib.Path(__import__("dcoc").__file__).parent
    offenders = [str(f.relative_to(root)) for f in root.rglob("*.py") if "kernels" not in f.parts
                 and re.search(r"^\s*(import numba|from numba)", f.read_text(), re.M)]
    assert offenders == []


@pytest.mark.skipif("numba" not in BACKENDS, reason="the compiled backend")
@pytest.mark.parametrize("values", ["float64", "float32"])
def test_the_first_class_staged_pass_serves_every_model_without_compiling_the_pass_again(values):
    """Two model instances (two dispatchers) run the pass compiled once for first-class functions: the form with
    the dynamics compiled in is not compiled for either."""
    from dcoc.kernels import staged_source

    before = len(staged_source.staged_pass.signatures)
    for seed in (0, 1):
        p, g, V, pts = _exact_axes_case(seed)
        a = get_backend("numba").staged_level(p, pts, p.U.points[1:], np.zeros(2), V.astype(values), g, "clamp", 1000)
        b = REF.staged_level(p, pts, p.U.points[1:], np.zeros(2), V.astype(values), g, "clamp", 1000)
        np.testing.assert_allclose(a[0], b[0], rtol=1e-12)
    assert len(staged_source.staged_pass.signatures) == before


@pytest.mark.skipif("numba" not in BACKENDS, reason="the compiled backend")
def test_the_direct_staged_pass_gives_the_first_class_numbers_bit_for_bit(monkeypatch):
    """The form with the dynamics compiled in runs for a step that does not fit the first-class signature (it
    returns a value) and on grids from DIRECT_MIN_STATES states up; its numbers are the first-class form's, bit for
    bit."""
    from dcoc.kernels import base_trajectory, jit

    p, g, V, pts = _exact_axes_case(2)
    be = get_backend("numba")
    first_class = be.staged_level(p, pts, p.U.points[1:], np.zeros(2), V, g, "clamp", 1000)
    inner = p.jit_dynamics

    @jit
    def step(x, u, t, out):
        inner(x, u, t, out)
        return 1.0

    p.jit_dynamics = step
    direct = be.staged_level(p, pts, p.U.points[1:], np.zeros(2), V, g, "clamp", 1000)
    np.testing.assert_array_equal(direct[0], first_class[0])
    assert direct[1] == first_class[1]

    def refuse(values):
        raise AssertionError("the first-class form was tried on a grid above DIRECT_MIN_STATES")

    monkeypatch.setattr(base_trajectory, "_first_class_pass", refuse)
    monkeypatch.setattr(base_trajectory, "DIRECT_MIN_STATES", g.size)
    again = be.staged_level(p, pts, p.U.points[1:], np.zeros(2), V, g, "clamp", 1000)
    np.testing.assert_array_equal(again[0], first_class[0])


def _shared_case(d, seed, plateaus=False):
    """Random stored successors over a window W of 2 rows of a d-axis slice (a fifth of the fractions on a node);
    with ``plateaus`` W takes a few whole values only, so that many successors tie and bounds are attained."""
    from dcoc.kernels import corner_offsets

    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(2, 5, d))
    D = 2
    W = (rng.integers(0, 4, (D,) + shape) * 10.0) if plateaus else rng.uniform(0, 50, (D,) + shape)
    size = int(np.prod(shape))
    strides = np.array([int(np.prod(shape[k + 1:])) for k in range(d)], dtype=np.int64)
    S = 40
    counts = rng.integers(0, 6, S)
    ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    E = int(ptr[-1])
    row = rng.integers(0, D, E)
    cell = np.stack([rng.integers(0, n - 1, E) for n in shape], axis=1)
    frac = rng.uniform(0, 1, (E, d)).astype(np.float32)
    frac[rng.random((E, d)) < 0.2] = 0.0  # on a node
    base = (row * size + cell @ strides).astype(np.int32)
    q0 = rng.integers(1, 9, E).astype(np.float32)
    L = rng.uniform(0, 60, S)
    return W, shape, ptr, base, q0, frac, L, corner_offsets(strides, shape), row, cell


@pytest.mark.parametrize("d", [1, 3, 5, 7])
def test_shared_level_is_the_maximum_of_interpolated_successors(d):
    """``shared_level`` of every backend that has it (the NumPy form and the compiled one, unrolled up to 6 axes,
    generic beyond) against SciPy's multilinear interpolation of each row of the window W at each stored
    successor's point: per start the larger of its base exit time and the best q0 + F; a start without successors
    keeps its exit time."""
    from scipy.interpolate import RegularGridInterpolator

    W, shape, ptr, base, q0, frac, L, offsets, row, cell = _shared_case(d, d)
    F = np.empty(base.size)
    for r in range(W.shape[0]):
        interp = RegularGridInterpolator([np.arange(n, dtype=float) for n in shape], W[r])
        on = row == r
        F[on] = interp(cell[on] + frac[on].astype(np.float64))
    expect = L.copy()
    for s in range(L.size):
        for e in range(ptr[s], ptr[s + 1]):
            expect[s] = max(expect[s], q0[e] + F[e])
    for name in ["numpy"] + BACKENDS:
        be = get_backend(name)
        if not callable(getattr(be, "shared_level", None)):
            continue
        got = be.shared_level(W.reshape(-1), ptr, base, q0, frac, L, offsets)
        np.testing.assert_allclose(got, expect, rtol=0, atol=1e-11)


@pytest.mark.parametrize("d", [1, 2, 5, 7])
def test_cell_maxima_is_the_largest_corner_value(d):
    """``cell_maxima`` of every backend that has it against the maximum over the cell's corners taken directly
    (clamped to the grid; an axis of one node included), row by row, along every axis and along all but the
    last; a row of the wrong size is refused."""
    import itertools

    rng = np.random.default_rng(10 + d)
    shape = tuple(int(n) for n in rng.integers(1, 5, d))
    values = rng.normal(size=(3,) + shape)
    nodes = np.indices(shape).reshape(d, -1).T
    for axes in (None, range(d - 1)):
        along = list(range(d)) if axes is None else list(axes)
        expect = np.full(values.shape, -np.inf)
        for bits in itertools.product((0, 1), repeat=len(along)):
            step = np.zeros(d, dtype=int)
            step[along] = bits
            corner = np.minimum(nodes + step, np.array(shape) - 1)
            expect = np.maximum(expect, values[(slice(None),) + tuple(corner.T)].reshape(values.shape))
        for name in ["numpy"] + BACKENDS:
            be = get_backend(name)
            if not callable(getattr(be, "cell_maxima", None)):
                continue
            got = be.cell_maxima(values.reshape(-1), shape, axes).reshape(values.shape)
            np.testing.assert_array_equal(got, expect)
            with pytest.raises(ValueError, match="whole rows"):
                be.cell_maxima(np.zeros(7), (2, 2), axes)


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("plateaus", [False, True])
@pytest.mark.parametrize("d", [1, 3, 5, 7])
def test_shared_level_with_bounds_skips_nothing_that_counts(d, plateaus, dtype):
    """``shared_level`` given the cells' largest corner values and leads (the successors to evaluate first) gives
    the unbounded level's numbers to within the rounding of an interpolation, never above them: on a first level
    (no leads), again with the leads it returned, and with leads that are out of range; on values with plateaus
    (ties, attained bounds) too, and on float32 values. The leads returned name the successor of the maximum
    returned wherever one beats the base exit time."""
    W, shape, ptr, base, q0, frac, L, offsets, row, cell = _shared_case(d, 20 + d, plateaus)
    W = W.astype(dtype)
    for name in BACKENDS:
        be = get_backend(name)
        if not callable(getattr(be, "cell_maxima", None)):
            continue
        flat = W.reshape(-1)
        plain = be.shared_level(flat, ptr, base, q0, frac, L, offsets)
        bound = be.cell_maxima(flat, shape, range(d - 1))  # the faces across the last axis
        lead = np.full(L.size, -1, dtype=np.int32)
        first = be.shared_level(flat, ptr, base, q0, frac, L, offsets, bound=bound, lead=lead)
        _assert_rounding_below(first, plain, d)
        counts = np.diff(ptr)
        assert np.all((lead >= 0) == (counts > 0))
        for s in np.flatnonzero(first > L):
            e = ptr[s] + lead[s]
            one = be.shared_level(flat, np.array([0, 1]), base[[e]], q0[[e]], frac[[e]],
                                  np.full(1, -1.0), offsets)
            assert one[0] == first[s]
        _assert_rounding_below(be.shared_level(flat, ptr, base, q0, frac, L, offsets, bound=bound, lead=lead),
                               plain, d)
        wild = np.random.default_rng(d).integers(-3, 9, L.size).astype(np.int32)
        _assert_rounding_below(be.shared_level(flat, ptr, base, q0, frac, L, offsets, bound=bound, lead=wild),
                               plain, d)


def test_shared_successors_compiled_as_by_the_numpy_step():
    """The compiled construction of the successors shared by every level against the NumPy one on a small
    rocket-attitude grid: the same successors per start, window rows and q0, fractions to float32 rounding (the
    two steps may round differently in the last bit), the same exit times; and both refuse a switch that does not
    land on a level."""
    from dcoc.dp.base_trajectory import SharedSuccessors
    from dcoc.dp.settings import BaseTrajectorySettings
    from dcoc.models.rocket_attitude import RocketAttitudeModel, RocketParameters, rocket_grid

    problem = RocketAttitudeModel().problem()
    grid = rocket_grid(5, 3, 160, 4)
    U = problem.U.points
    U_switch = np.ascontiguousarray(U[np.any(U != 0, axis=1)])
    settings = BaseTrajectorySettings(stage_axis=4, max_steps=700)
    a = SharedSuccessors(problem, grid, 4, np.zeros(2), U_switch, settings, get_backend("numba"))
    b = SharedSuccessors(problem, grid, 4, np.zeros(2), U_switch, settings, REF)
    assert a.base.size > 1000 and a.drop == b.drop == 2
    for name in ("ptr", "base", "q0", "L", "flat", "sidx"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_allclose(a.frac, b.frac, rtol=0, atol=1e-6)
    half = RocketAttitudeModel(RocketParameters(c_m=0.5 * RocketParameters().c_m)).problem()  # half a level a step
    for be in (get_backend("numba"), REF):
        with pytest.raises(ValueError, match="between the levels of state 4"):
            SharedSuccessors(half, grid, 4, np.zeros(2), U_switch, settings, be)


@pytest.mark.parametrize("backend", [*BACKENDS, "numpy"])
def test_gains_the_kernels_would_index_past_their_end_are_refused(backend):
    rng = np.random.default_rng(5)
    p, g = _problem(rng, "time"), _grid()
    op = StencilOperator(p, g)
    V = np.where(op.in_G, 1.0, 0.0)
    adaptive = kernels.GainState(np.ones(1), np.zeros(1), kernels.GAIN_ADAPTIVE, 0.05)
    with pytest.raises(ValueError, match="gain.K has 1 entries; expected 35 \\(one per state\\)$"):
        op.sweep(get_backend(backend), V, V.copy(), op.in_G, adaptive)
    with pytest.raises(ValueError, match="or 1 \\(a uniform constant gain\\)"):
        op.sweep(get_backend(backend), V, V.copy(), op.in_G, kernels.GainState(np.ones(3), np.zeros(1)))
    damped = kernels.GainState(np.ones(g.size), np.zeros(1), kernels.GAIN_DAMPED, 0.05, 0.9)
    with pytest.raises(ValueError, match="e_prev has 1 entries"):
        op.sweep(get_backend(backend), V, V.copy(), op.in_G, damped)
