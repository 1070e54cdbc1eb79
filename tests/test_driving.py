"""The driving model of Section 4.5 and its SUMO calibration: the scene and the transition theta on hand-built
car configurations, the tables' rows and empty-cell rules, the transitions (4.52)-(4.53) and (4.65) case by case,
the Jacobi expectation shortcut against the NumPy reference kernel, and short SUMO episodes."""

import json

import numpy as np
import pytest

from dcoc.dp.stochastic import stochastic_value_iteration
from dcoc.models import driving
from dcoc.models.driving import GAPS, N_THETA, S_MAX, SPEEDS, DrivingCalibration

sumo = pytest.importorskip("libsumo")
from dcoc.traffic import (Scene, TrafficSettings, TrafficSimulation, calibrate_from_sumo,  # noqa: E402
                          classify_transition, closest_ahead, collect, sumo_closed_loop)
from dcoc.traffic.scenes import FREE_LANE  # noqa: E402


def scene(c, o, lane=0):
    return Scene(lane, 30.0, 40.0, 22.0, 22.0, 22.0, c, o)


@pytest.mark.parametrize("after, theta", [((1, 2), 1), ((1, 9), 2), ((8, 9), 3), ((8, 2), 4), ((2, 9), 5),
                                          ((2, 1), 6), ((8, 1), 7)])
def test_theta_classification_all_seven_transitions(after, theta):
    assert classify_transition(scene(1, 2), scene(*after)) == theta


def test_closest_ahead_rules():
    # ego front at 100 in lane 0; cars: lane 0 at front 150 (gap 44) and 130 (gap 24); lane 1: rear 5 m behind the
    # ego's front (gap -5 >= -6, counts), another 7 m behind (gap -7, does not)
    front = np.array([150.0, 130.0, 101.0, 99.0])
    sc = closest_ahead(100.0, 0, 20.0, front, np.array([0, 0, 1, 1]), np.full(4, 6.0), np.array([25, 24, 23, 22.]),
                       np.array([11, 12, 13, 14]))
    assert (sc.id_c, sc.s_c, sc.v_c) == (12, 24.0, 24.0)
    assert (sc.id_o, sc.s_o, sc.v_o) == (13, -5.0, 23.0)
    # beyond detection: the nearest car, capped at s_max; an empty lane: the free-lane identity at the top speed
    far = closest_ahead(0.0, 1, 20.0, np.array([206.0]), np.array([1]), np.array([6.0]), np.array([19.0]),
                        np.array([5]), free_speed=27.2)
    assert (far.id_c, far.s_c, far.v_c) == (5, S_MAX, 19.0)
    assert (far.id_o, far.s_o, far.v_o) == (FREE_LANE - 0, S_MAX, 27.2)
    # after a lane change into a free road the free lanes swap: theta = 6
    before = closest_ahead(0.0, 0, 20.0, [], [], [], [], [])
    after = closest_ahead(0.0, 1, 20.0, [], [], [], [], [])
    assert classify_transition(before, after) == 6


def _counts(fill=1.0):
    nT, nW = len(GAPS), len(SPEEDS) ** 2
    z = np.zeros((nT, nT, N_THETA))
    return DrivingCalibration(np.full((nT, nT, 2, N_THETA), fill), np.full((N_THETA, nW, nW), fill), z, z.copy(),
                              z.copy(), z.copy())


def test_shipped_tables_are_distributions():
    cal = driving.load_calibration()
    for table in (cal.p_theta(), cal.p_w()):
        assert np.all(table >= 0)
        np.testing.assert_allclose(table.sum(axis=-1), 1.0, atol=1e-12)
    assert cal.coverage()["empty_theta_cells"] == 0
    assert cal.source["command"].startswith("dcoc calibrate-traffic")
    assert np.all(cal.init_c() <= S_MAX) and np.all(cal.init_o() >= -6.0 - 1e-9)


def test_empty_cell_rules():
    cal = _counts(0.0)
    cal.theta_counts[0, 0, 0, 2] = 3          # only (0.5 s, 0.5 s, l = 0) observed, theta = 3
    cal.theta_counts[5, 5, 1, 5] = 1          # and (3 s, 3 s, l = 1), theta = 6
    cal.theta_counts[1, 0, 0, 0] = 2          # (1 s, 0.5 s, l = 0), theta = 1
    cal.w_counts[0, 3, 4] = 2
    cal.w_counts[2, 7, 8] = 1
    cal.init_c_sum[2, 2, 3], cal.init_c_count[2, 2, 3] = 50.0, 2
    P = cal.p_theta()
    assert P[0, 0, 1, 2] == 1.0                # l = 1 empty at (0, 0): pooled over l
    assert P[5, 4, 1, 5] == 1.0                # (5, 4, l = 1) empty everywhere: the nearest cell with counts
    assert P[1, 1, 0, 0] == 1.0                # nearest cell of (1 s, 1 s) for l = 0 is (1 s, 0.5 s)
    W = cal.p_w()
    assert W[0, 3, 4] == 1.0 and W[5, 3, 4] == 1.0   # another theta: the row pooled over theta
    assert W[1, 7, 8] == 1.0
    # pairs never observed: each car by its own chain (v_c index 1 was seen to stay, v_o index 3 to go to 4) ...
    np.testing.assert_array_equal(W[:, 8], np.tile(np.eye(25)[1 * 5 + 4], (7, 1)))
    # ... and a speed never observed at all stays (v_c index 2, v_o index 0)
    assert W[1, 10, 10] == 1.0
    c = cal.init_c()
    assert c[2, 2, 3] == 25.0 and c[0, 0, 3] == 25.0 and c[0, 0, 2] == S_MAX
    with pytest.raises(ValueError, match="theta_counts must have shape"):
        DrivingCalibration(np.zeros((2, 2)), cal.w_counts, c, c, c, c)


def test_the_pair_never_observed_is_not_absorbing_and_value_iteration_converges():
    """On the shipped counts (98, 98) km/h is never observed; its row is the product of the two cars' own chains,
    counted here from the raw transitions, so it is not absorbing (the earlier rule, w' = w, held an ego at 98 km/h
    in G for ever, and VI on the 2^3 grid needed 5565 sweeps)."""
    cal = driving.load_calibration()
    pooled = cal.w_counts.sum(axis=0)
    assert np.flatnonzero(pooled.sum(axis=-1) == 0).tolist() == [24]
    nV = len(SPEEDS)
    own_c, own_o = np.zeros((nV, nV)), np.zeros((nV, nV))
    for w, w1 in zip(*np.nonzero(pooled)):
        own_c[w // nV, w1 // nV] += pooled[w, w1]
        own_o[w % nV, w1 % nV] += pooled[w, w1]
    expected = np.outer(own_c[4] / own_c[4].sum(), own_o[4] / own_o[4].sum()).ravel()
    P = cal.p_w()
    for p in range(N_THETA):
        np.testing.assert_allclose(P[p, 24], expected, rtol=1e-12)
    assert P[0, 24, 24] < 0.9                    # it leaves (98, 98) km/h, as each car leaves 98 km/h
    sol = stochastic_value_iteration(driving.driving_problem(cal), driving.driving_grid(2), gain=1.0, eps=0.01,
                                     initial=0.0, sweep="jacobi", max_iter=2000)
    assert sol.success and sol.values.max() < 1000.0


def test_json_round_trip_and_foreign_file():
    cal = _counts(2.0)
    text = cal.to_json()
    assert DrivingCalibration.from_json(text).to_json() == text
    doc = json.loads(text)
    doc["format"] = "something else"
    with pytest.raises(ValueError, match="not a dcoc driving calibration"):
        DrivingCalibration.from_json(json.dumps(doc))


def test_transitions_case_by_case():
    cal = _counts(1.0)
    cal.init_c_sum[...], cal.init_c_count[...] = 33.0, 1.0
    cal.init_o_sum[...], cal.init_o_count[...] = 44.0, 1.0
    pr = driving.driving_problem(cal)
    x = np.array([[40.0, 20.0, SPEEDS[2], 7.0]])
    w = np.array([[SPEEDS[1], SPEEDS[3]]])
    dvc, dvo = SPEEDS[1] - SPEEDS[2], SPEEDS[3] - SPEEDS[2]
    keep_c, keep_o = min(S_MAX, 40.0 + dvc), min(S_MAX, 20.0 + dvo)
    expected = {1: (keep_c, keep_o), 2: (keep_c, 44.0), 3: (33.0, 44.0), 4: (33.0, keep_o), 5: (keep_o, 44.0),
                6: (keep_o, keep_c), 7: (33.0, keep_c)}
    for theta, (sc, so) in expected.items():
        for a, l, L1 in ((2.5, 0, 8.0), (-2.5, 1, 8.0 - 10.0)):
            y = pr.step(x, np.array([[a, l]]), w, np.array([theta - 1]))[0]
            np.testing.assert_allclose(y, [sc, so, SPEEDS[2] + a, L1], err_msg=f"theta = {theta}")
    # s_max caps the gap; L saturates at L_max (4.65)
    y = pr.step(np.array([[89.0, 89.0, SPEEDS[2], 10.0]]), np.array([[0.0, 0]]), np.array([[SPEEDS[4]] * 2]),
                np.array([0]))[0]
    assert y[0] == S_MAX and y[1] == S_MAX and y[3] == 10.0
    # G (4.66)
    assert pr.in_G(np.array([[0.5 * SPEEDS[1], 0, SPEEDS[1], 0.0]]))[0]
    assert not pr.in_G(np.array([[0.49 * SPEEDS[1], 0, SPEEDS[1], 0.0]]))[0]
    assert not pr.in_G(np.array([[50, 0, SPEEDS[1], -1.0]]))[0]
    assert not pr.in_G(np.array([[50, 0, SPEEDS[0], 5.0]]))[0]


def test_jacobi_expectation_shortcut_equals_reference_kernel():
    """The compiled Jacobi sweep takes E over w' at the nodes before interpolating; the NumPy reference does not."""
    pr = driving.driving_problem()
    grid = driving.driving_grid(2)
    fast = stochastic_value_iteration(pr, grid, gain=1.0, eps=0.01, initial=0.0, sweep="jacobi", max_iter=40)
    ref = stochastic_value_iteration(pr, grid, gain=1.0, eps=0.01, initial=0.0, sweep="jacobi", max_iter=40,
                                     backend="numpy")
    np.testing.assert_allclose(fast.values, ref.values, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(fast.max_error, ref.max_error, rtol=1e-10)


def test_sumo_traffic_is_seeded_and_calibration_regenerates():
    settings = TrafficSettings()
    a = calibrate_from_sumo(steps=300, seed=7, settings=settings, episode_steps=150)
    b = calibrate_from_sumo(steps=300, seed=7, settings=settings, episode_steps=150)
    assert a.to_json() == b.to_json()
    assert a.theta_counts.sum() == 298            # two episodes of 150 steps, 149 transitions each
    log = collect(40, seed=3)
    assert set(np.unique(log.data["l"])) <= {0, 1}
    assert np.all(np.isin(np.round(log.data["a"], 9), [-2.5, 0.0, 2.5]))


def test_sumo_closed_loop_and_commands():
    pr = driving.driving_problem()

    def brake_never_change(x, t, w):
        return np.tile([0.0, 0.0], (len(x), 1))

    ep = sumo_closed_loop(pr, brake_never_change, episodes=2, seed=11, max_steps=25)
    assert ep.exit_times.shape == (2,) and np.all(ep.exit_times <= 25)
    assert ep.lane_changes.sum() == 0 and ep.lane_change_period is None
    assert ep.fallbacks is None and ep.total_fallbacks is None   # a policy that records no steps

    from dcoc.smpc import StepRecord

    class EveryThirdFallsBack:
        """Records its steps as a tree SMPC does; every third answered by the LP."""

        def __init__(self):
            self.records = [StepRecord(0.0, "lp", "time_limit")]  # a step before the episodes: not counted

        def __call__(self, x, t, w):
            k = len(self.records)
            self.records.append(StepRecord(0.0, "lp" if k % 3 == 0 else "milp", "optimal"))
            return np.tile([0.0, 0.0], (len(x), 1))

    ctl = EveryThirdFallsBack()
    ep = sumo_closed_loop(pr, ctl, episodes=2, seed=11, max_steps=25)
    steps = np.cumsum(np.r_[1, ep.exit_times.astype(int)])   # record indices where each episode starts and ends
    expected = [sum(k % 3 == 0 for k in range(steps[i], steps[i + 1])) for i in range(2)]
    assert ep.fallbacks == expected and ep.total_fallbacks == sum(expected) > 0
    with TrafficSimulation() as sim:
        s0 = sim.reset(seed=2)
        v0, lane0 = s0.v_m, s0.lane
        s1 = sim.step(2.5, 1)
        assert s1.v_m == pytest.approx(v0 + 2.5) and s1.lane == 1 - lane0   # (4.51); the change is carried out
    with pytest.raises(TypeError, match="problem must be the driving problem"):
        sumo_closed_loop(object(), brake_never_change)
    with pytest.raises(ValueError, match="episodes"):
        sumo_closed_loop(pr, brake_never_change, episodes=0)
    with pytest.raises(ValueError, match="ahead"):
        TrafficSettings(ahead=50.0)
    with pytest.raises(TypeError, match="calibration"):
        driving.driving_problem(calibration="file.json")


def test_sumo_episodes_stopped_and_resumed_from_their_checkpoint(tmp_path):
    """Each finished episode is kept; a call stopped inside an episode resumes at it, with the results (and the
    controller's declared state) of the uninterrupted call; a checkpoint of another call is refused."""
    from dcoc.io import SolutionFileError

    pr = driving.driving_problem(lane_limit=False)

    class Weave:
        """Changes lane every 7th step and counts its calls in a declared state; stops at call ``stop_at``."""

        def __init__(self, stop_at=None):
            self.calls, self.made, self.stop_at = 0, 0, stop_at  # calls: declared (restored); made: by this object

        def __call__(self, x, t, w):
            self.calls += 1
            self.made += 1
            if self.calls == self.stop_at:
                raise KeyboardInterrupt
            return np.tile([0.0, float(t[0] % 7 == 6)], (len(x), 1))

        def checkpoint_state(self):
            return {"calls": self.calls}

        def restore_state(self, state):
            self.calls = state["calls"]

    kw = dict(episodes=3, seed=1000, max_steps=20)
    whole_ctl = Weave()
    whole = sumo_closed_loop(pr, whole_ctl, **kw)
    assert whole.lane_changes.sum() > 0 and whole.exit_times[0] > 0
    path = tmp_path / "sumo.npz"
    first = int(whole.exit_times[0])  # steps of the first episode (dt = 1 s)
    with pytest.raises(KeyboardInterrupt):  # inside a later episode
        sumo_closed_loop(pr, Weave(stop_at=first + 3), checkpoint=path, **kw)
    again_ctl = Weave()
    again = sumo_closed_loop(pr, again_ctl, checkpoint=path, resume=True, **kw)
    for name in ("exit_times", "censored", "lane_changes", "mean_abs_accel"):
        np.testing.assert_array_equal(getattr(again, name), getattr(whole, name))
    assert again.exit_reasons == whole.exit_reasons and len(again.step_times) == len(whole.step_times)
    # the first two episodes (7 + 2 steps) had ended before the stop: only the third is run again
    assert again_ctl.made == whole_ctl.calls - first - int(whole.exit_times[1])
    assert again_ctl.calls == whole_ctl.calls  # its state too
    with pytest.raises(SolutionFileError, match="another call"):
        sumo_closed_loop(pr, Weave(), checkpoint=path, resume=True, episodes=3, seed=1000, max_steps=21)
    with pytest.raises(ValueError, match="resume=True needs a checkpoint"):
        sumo_closed_loop(pr, Weave(), resume=True, **kw)


@pytest.mark.slow
def test_shipped_calibration_regenerates_bit_for_bit():
    cal = driving.load_calibration()
    src = cal.source
    again = calibrate_from_sumo(src["steps"], src["seed"], episode_steps=src["episode_steps"])
    assert again.to_json() == cal.to_json()
