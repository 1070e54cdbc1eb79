"""Open-loop MILP/LP and LP-based MPC (Chapter 3) against brute-force enumeration and each other."""


import numpy as np
import pytest

from dcoc import Box
from dcoc.mathprog import LinearDCOC, build_program, lp_iter, milp_iter, solve_direct, zero_control_exit_time
from dcoc.mpc import lp_mpc


def _random_instance(seed, integer=True):
    """x' = A x + B u + d in 2-D on G = [-1, 1]^2: |(A - I) x| <= 0.1, |B u| <= 0.15 and d_1 >= 0.45 give r1 a net
    drift of at least 0.2 per step, so every sequence leaves G within 8 steps from r1 = -0.5."""
    rng = np.random.default_rng(seed)
    A = np.eye(2) + rng.uniform(-0.05, 0.05, size=(2, 2))
    B = rng.uniform(-0.15, 0.15, size=(2, 1))
    d = np.array([0.5, 0.15]) + rng.uniform(-0.05, 0.05, size=2)
    return LinearDCOC(A, B, Box([-1.0, -1.0], [1.0, 1.0]), Box([-1.0], [1.0]), d, integer_controls=integer)


def _brute_force(model, x0, horizon):
    """max over u_t in {-1, 0, 1} of the exit time, by depth-first enumeration (capped at horizon + 1)."""
    best = 0

    def dfs(x, t):
        nonlocal best
        for u in (-1.0, 0.0, 1.0):
            y = model.step(x, [u], t)
            if not model.in_G(y, t + 1):
                best = max(best, t + 1)
            elif t + 1 >= horizon:
                best = max(best, horizon + 1)
            else:
                dfs(y, t + 1)

    dfs(np.asarray(x0, dtype=float), 0)
    return best


@pytest.mark.parametrize("seed", range(8))
def test_milp_optimum_equals_brute_force(seed):
    model = _random_instance(seed)
    x0 = np.array([-0.5, -0.5])
    horizon = 11
    exact = _brute_force(model, x0, horizon)
    assert exact <= horizon, "instance drifts too slowly for the enumeration"
    res = solve_direct(model, x0, horizon, "milp")
    assert res.status == "optimal"
    assert res.exit_time == exact
    assert res.tau_program == res.exit_time  # the program's exit time is the simulated one
    it = milp_iter(model, x0, 3, alpha_lp=3)
    assert it.exit_time == exact
    assert np.all(np.isin(it.controls, [-1.0, 0.0, 1.0]))


@pytest.mark.parametrize("seed", range(6))
def test_lp_iter_never_beats_milp_iter(seed):
    model = _random_instance(seed, integer=False)
    x0 = np.array([-0.5, -0.5])
    lp = lp_iter(model, x0, 5)
    milp = milp_iter(model, x0, 5, alpha_lp=5)
    assert 1 <= lp.exit_time <= milp.exit_time
    assert milp.exit_time >= zero_control_exit_time(model, x0)
    mpc = lp_mpc(model, x0, 5)
    assert zero_control_exit_time(model, x0) <= mpc.exit_time <= milp.exit_time


def test_vdp_table_3_1_and_mpc_reuse_agree():
    from dcoc.models.vdp_linear import X0, vdp_linear_model

    m = vdp_linear_model()
    assert zero_control_exit_time(m, X0) == 15
    assert milp_iter(m, X0, 5, alpha_lp=25).exit_time == 44
    assert solve_direct(m, X0, 75, "lp").exit_time == 41
    a, b = lp_mpc(m, X0, 15, reuse=True), lp_mpc(m, X0, 15, reuse=False)
    assert a.reuse and not b.reuse
    assert a.exit_time == b.exit_time
    np.testing.assert_allclose(a.controls, b.controls, atol=1e-6)


def test_normalization_is_invisible():
    """The same problem posed with another normalization range gives the same optimum."""
    from dcoc.models.vdp_linear import A, B, X0, vdp_linear_disturbance

    G, U = Box([1.0, 1.0], [2.0, 3.0]), Box([-12.0], [12.0])
    m1 = LinearDCOC(A, B, G, U, vdp_linear_disturbance)
    m2 = LinearDCOC(A, B, G, U, vdp_linear_disturbance, scale=([-50.0, 7.0], [3.0, 9.0]))
    assert milp_iter(m1, X0, 10).exit_time == milp_iter(m2, X0, 10).exit_time == 44


def test_control_penalty_and_accumulated_delta_v():
    """zeta >= |u| (3.32)-(3.34): with B_abs the accumulated |u| is a state, bounded by G; the penalty (3.35)
    lowers the control effort without changing the exit time when effort is free to spend."""
    # x = [position, accumulated |u|]; drift +0.1 per step, control pushes back; budget 1.0 of |u|
    A = np.eye(2)
    B = np.array([[-1.0], [0.0]])
    B_abs = np.array([[0.0], [1.0]])
    d = np.array([0.1, 0.0])
    m = LinearDCOC(A, B, Box([-1.0, 0.0], [1.0, 0.5]), Box([-0.05], [0.05]), d, B_abs=B_abs)
    res = milp_iter(m, [0.0, 0.0], 5, alpha_lp=5)
    # closed form: x_t = 0.1 t - sum u <= 1 with sum |u| <= 0.5 gives t <= 15, exit at 16; u = 0 exits at 11
    used = np.abs(res.controls[:res.exit_time - 1]).sum()
    assert used <= 0.5 + 1e-6
    assert zero_control_exit_time(m, [0.0, 0.0]) == 11 and res.exit_time == 16
    pen = milp_iter(m, [0.0, 0.0], 5, alpha_lp=5, weight=1e-3)
    assert pen.exit_time == res.exit_time


def test_time_limit_reports_honestly():
    from dcoc.models.attitude import X0, attitude_linear_model

    m = attitude_linear_model()
    res = solve_direct(m, X0, 225, "milp", time_limit=0.02)
    assert res.status == "time_limit"
    assert "time" in res.message.lower()


def test_bad_inputs_name_the_argument():
    G, U = Box([0.0, 0.0], [1.0, 1.0]), Box([-1.0], [1.0])
    with pytest.raises(ValueError, match="A must be square"):
        LinearDCOC(np.ones((2, 3)), np.ones((2, 1)), G, U)
    with pytest.raises(ValueError, match=r"B must have shape \(n, p\) = \(2, p\)"):
        LinearDCOC(np.eye(2), np.ones((3, 1)), G, U)
    with pytest.raises(ValueError, match="G: C must have 2 columns"):
        LinearDCOC(np.eye(2), np.ones((2, 1)), (np.ones((2, 3)), np.ones(2)), U)
    with pytest.raises(ValueError, match="U is empty"):
        LinearDCOC(np.eye(2), np.ones((2, 1)), G, ([[1.0], [-1.0]], [-1.0, -1.0]))
    with pytest.raises(ValueError, match="d must have shape"):
        LinearDCOC(np.eye(2), np.ones((2, 1)), G, U, d=np.ones(3))
    m = LinearDCOC(np.eye(2), np.ones((2, 1)), G, U, d=[0.1, 0.1])
    with pytest.raises(ValueError, match="not in G_0"):
        milp_iter(m, [2.0, 0.5], 5)
    with pytest.raises(ValueError, match=r"tau_lb \(with N = 5\) must be an integer in 1 .. 5"):
        build_program(m, [0.5, 0.5], 5, tau_lb=7)
    with pytest.raises(ValueError, match="alpha"):
        lp_iter(m, [0.5, 0.5], 0)


def test_intro_example_by_milp():
    from dcoc.models.intro import X0

    m = LinearDCOC(np.eye(2), np.array([[-1.0], [-0.1]]), Box([-3.0, 0.0], [3.0, 1.0]), Box([0.0], [1.0]),
                   [1.0, 0.0])
    assert zero_control_exit_time(m, X0) == 7
    assert milp_iter(m, X0, 5).exit_time == 17


def test_milp_iter_with_integer_controls_starts_from_an_admissible_bound():
    """The relaxed LP holds u = 0.5 and the state in G for 6 steps; no control in {0, 1} survives one step. The
    MILP phase must not start from the LP's exit time (it used to report 'infeasible' with exit time 0)."""
    from dcoc.mathprog import milp_iter, solve_direct

    m = LinearDCOC(np.eye(2), [[-2.0], [-1.0]], Box([0, 0], [0.5, 3]), Box([0], [1]), [1.0, 0.0],
                   integer_controls=True)
    assert solve_direct(m, [0, 3], 5, "milp").exit_time == 1
    res = milp_iter(m, [0, 3], 3, alpha_lp=3)
    assert res.success and res.exit_time == 1


@pytest.mark.parametrize("N", [11, 12, 20, 40])
def test_big_m_follows_unstable_dynamics(N):
    """x' = 1.5 x + u + 2, G = U = [-1, 1]: the best is 2 steps for every horizon; a fixed M = 100 made N >= 12
    'infeasible' (the states after the exit grow like 1.5^t)."""
    from dcoc.mathprog import solve_direct

    m = LinearDCOC([[1.5]], [[1.0]], Box([-1], [1]), Box([-1], [1]), [2.0])
    brute = max(m.exit_time([0.0], [u], max_steps=3) for u in np.linspace(-1, 1, 201))
    res = solve_direct(m, [0.0], N, "milp")
    assert brute == 2 and res.success and res.exit_time == 2


def test_mpc_recovers_where_step_11_would_repeat_an_infeasible_lp():
    # [position, fuel]: the position drifts by 0.1 a step, a thrust u pushes it back and burns |u| of fuel. With the
    # fuel 1e-9 above its bound (inside G only within the membership tolerance) no plan keeps the fuel row for even
    # one step, LP (3.19) is infeasible for every tau_lb >= 2, and Step 11 would give tau_lb = tau(x, {0}) = 11 again.
    from dcoc.mpc import LPMPCController

    model = LinearDCOC(np.eye(2), [[1.0], [0.0]], Box([-1.0, 0.0], [1.0, 1.0]), Box([-0.5], [0.5]),
                       d=[0.1, 0.0], B_abs=[[0.0], [1.0]])
    x = np.array([0.0, 1.0 + 1e-9])
    assert model.in_G(x) and zero_control_exit_time(model, x) == 11
    ctl = LPMPCController(model, 5, tau_lb0=5, weight=0.01)
    ctl.reset(x)
    u = ctl.control(x, 0)
    assert ctl.infeasible == 1 and ctl.recoveries == 1 and ctl.lps == [2]
    assert abs(u[0]) < 1e-9  # the recovery LP spends no fuel it does not have


def test_mpc_recovers_and_reports_where_highs_fails_on_lp_3_19(monkeypatch):
    from dcoc.mathprog.solver import SolveOutcome
    from dcoc.mpc import LPMPCController

    model = LinearDCOC(np.eye(2), [[1.0], [0.0]], Box([-1.0, 0.0], [1.0, 1.0]), Box([-0.5], [0.5]),
                       d=[0.1, 0.0], B_abs=[[0.0], [1.0]])
    ctl = LPMPCController(model, 5, tau_lb0=5, weight=0.01)
    ctl.reset(np.array([0.0, 0.0]))
    failed = SolveOutcome(status="error", message="HiGHS: model status Unknown", wall_time=0.0)
    monkeypatch.setattr(ctl, "_solve", lambda x, t, N, tau_lb: (failed, None, None))
    u = ctl.control(np.array([0.0, 0.0]), 3)
    assert ctl.failures == [(3, "HiGHS: model status Unknown")] and ctl.recoveries == 1
    assert model.check_control(u, 3)


def test_a_time_limit_holds_for_each_solve_of_a_kept_model():
    """HiGHS counts its time limit over all runs of one model; a kept model solved again and again (the LP-MPC's
    reuse) must get the whole limit on every solve, not hit it once the runs add up to it."""
    from types import SimpleNamespace

    import scipy.sparse as sp

    from dcoc.mathprog.solver import HighsSolver

    rng = np.random.default_rng(0)
    n, m = 300, 200
    A = sp.random(m, n, density=0.1, random_state=1, format="csr")
    prog = SimpleNamespace(c=-np.ones(n), A=A, row_lower=np.full(m, -np.inf), row_upper=np.full(m, 5.0),
                           col_lower=np.zeros(n), col_upper=np.full(n, 10.0), integrality=np.zeros(n, dtype=bool),
                           n_vars=n)  # what HighsSolver reads of a Program
    limit = 0.25
    sol = HighsSolver(time_limit=limit)
    assert sol.solve(prog).status == "optimal"
    for _ in range(400):
        sol.change_col_costs(np.arange(n), -rng.random(n))
        out = sol.resolve()
        assert out.status == "optimal", out.message
        if sol.h.getRunTime() > 3 * limit:  # the runs add up to well past the limit
            break
    assert sol.h.getRunTime() > 3 * limit


def test_a_stalled_kept_lp_is_solved_afresh_under_its_own_limit(monkeypatch):
    """The kept model of LP (3.19) runs its warm-started solves under reuse_time_limit, fresh ones (and its own
    first, cold solve) under time_limit; a kept solve that ends
    at its limit (a stall) is replaced by a fresh solve, which gives the control a controller without reuse gives."""
    from dcoc.mathprog.solver import SolveOutcome
    from dcoc.mpc import LPMPCController
    import importlib

    lp_mpc_module = importlib.import_module("dcoc.mpc.lp_mpc")  # the module (dcoc.mpc.lp_mpc is also a function)

    model = LinearDCOC(np.eye(2), [[1.0], [0.0]], Box([-1.0, 0.0], [1.0, 1.0]), Box([-0.5], [0.5]),
                       d=[0.1, 0.0], B_abs=[[0.0], [1.0]])
    x = np.array([0.2, 0.1])
    plain = LPMPCController(model, 5, tau_lb0=5, weight=0.01, reuse=False)
    plain.reset(x)
    ctl = LPMPCController(model, 5, tau_lb0=5, weight=0.01, time_limit=50.0, reuse_time_limit=2.0)
    ctl.reset(x)
    ctl.control(x, 0)  # builds the kept model: its first solve is cold, under the fresh LPs' limit
    assert ctl.reused.limits == (50.0, 2.0) and ctl.solver.time_limit == 50.0
    ctl.control(x, 1)
    assert ctl.reused.solves > 1 and ctl.reused.solver.time_limit == 2.0  # the warm-started ones under their own
    stalled = SolveOutcome(status="time_limit", message="Time limit reached (no feasible point found)",
                           wall_time=2.0)
    monkeypatch.setattr(lp_mpc_module._ReusedLP, "solve", lambda self, *a: (stalled, None, None))
    ctl.tau_lb0 = plain.tau_lb0 = 5
    np.testing.assert_allclose(ctl.control(x, 1), plain.control(x, 1), atol=1e-9)
    assert ctl.fallbacks >= 1 and not ctl.failures


def test_after_a_failed_kept_lp_the_next_steps_are_solved_afresh_for_doubling_spans(monkeypatch):
    """A kept model that fails again and again is tried at steps 0, 2, 5, 10, ... (1, 2, 4, ... fresh steps
    between its tries), and every step still gets the control of a controller without reuse; a kept solve that
    succeeds ends the spans."""
    from dcoc.mathprog.solver import SolveOutcome
    from dcoc.mpc import LPMPCController
    import importlib

    mod = importlib.import_module("dcoc.mpc.lp_mpc")
    model = LinearDCOC(np.eye(2), [[1.0], [0.0]], Box([-1.0, 0.0], [1.0, 1.0]), Box([-0.5], [0.5]),
                       d=[0.1, 0.0], B_abs=[[0.0], [1.0]])
    x = np.array([0.2, 0.1])
    plain = LPMPCController(model, 5, tau_lb0=5, weight=0.01, reuse=False)
    ctl = LPMPCController(model, 5, tau_lb0=5, weight=0.01)
    tried, real = [], mod._ReusedLP.solve
    stalled = SolveOutcome(status="time_limit", message="Time limit reached", wall_time=2.0)
    fail = [True]

    def kept(self, x0, t0, N, tau_lb):
        tried.append(t0)
        return (stalled, None, None) if fail[0] else real(self, x0, t0, N, tau_lb)

    monkeypatch.setattr(mod._ReusedLP, "solve", kept)
    for t in range(12):
        ctl.tau_lb0 = plain.tau_lb0 = 5
        np.testing.assert_allclose(ctl.control(x, t), plain.control(x, t), atol=1e-9)
    assert sorted(set(tried)) == [0, 2, 5, 10]
    fail[0] = False
    for t in range(12, 40):
        ctl.control(x, t)
    # after the try at 10, 8 fresh steps; the try at 19 succeeds and the kept model serves every step after it
    assert sorted(set(tried)) == [0, 2, 5, 10] + list(range(19, 40)) and ctl.fresh_steps == 0


def test_a_kept_lp_that_stalls_only_when_warm_started_is_still_tried_ever_more_rarely(monkeypatch):
    """As measured on the GEO year with all fuel spent: each rebuilt kept model solves its first (cold) LP and
    stalls on the next; its first solves do not end the doubling spans of fresh steps."""
    from dcoc.mathprog.solver import SolveOutcome
    from dcoc.mpc import LPMPCController
    import importlib

    mod = importlib.import_module("dcoc.mpc.lp_mpc")
    model = LinearDCOC(np.eye(2), [[1.0], [0.0]], Box([-1.0, 0.0], [1.0, 1.0]), Box([-0.5], [0.5]),
                       d=[0.1, 0.0], B_abs=[[0.0], [1.0]])
    x = np.array([0.2, 0.1])
    ctl = LPMPCController(model, 5, tau_lb0=5, weight=0.01)
    warm, real = [], mod._ReusedLP.solve
    stalled = SolveOutcome(status="time_limit", message="Time limit reached", wall_time=2.0)

    def kept(self, x0, t0, N, tau_lb):
        if self.solves == 0:
            return real(self, x0, t0, N, tau_lb)
        warm.append(t0)
        self.solves += 1
        return stalled, None, None

    monkeypatch.setattr(mod._ReusedLP, "solve", kept)
    for t in range(60):
        ctl.tau_lb0 = 5
        ctl.control(x, t)
    assert len(set(warm)) <= 6 and np.all(np.diff(sorted(set(warm))) >= 1)
    gaps = np.diff(sorted(set(warm)))
    assert np.all(gaps[1:] > gaps[:-1])  # ever longer spans between the stalls
