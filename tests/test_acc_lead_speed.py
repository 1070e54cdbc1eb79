"""The ACC lead-speed chains: counted in SUMO traffic (dcoc.traffic.lead_speed), shipped, and made persistent."""

import json
import shlex

import numpy as np
import pytest

from dcoc.models import acc
from dcoc.traffic import calibrate_lead_speed, chain_from_counts, collect_lead_speeds, lead_speed_counts


def test_counts_bin_to_the_nearest_speed_of_W():
    rng = np.random.default_rng(0)
    v0, v1 = rng.uniform(25.0, 32.5, 500), rng.uniform(25.0, 32.5, 500)
    nearest = lambda v: np.argmin(np.abs(v[:, None] - acc.LEAD_SPEEDS[None, :]), axis=1)  # brute force
    expected = np.zeros((21, 21))
    for i, j in zip(nearest(v0), nearest(v1)):
        expected[i, j] += 1
    assert np.array_equal(lead_speed_counts(v0, v1), expected)


def test_rows_sum_to_one_and_unobserved_speeds_stay():
    counts = np.array([[2.0, 2.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 3.0]])
    P = chain_from_counts(counts)
    assert np.allclose(P.sum(axis=1), 1.0)
    assert np.allclose(P, [[0.5, 0.5, 0.0], [0.0, 1.0, 0.0], [0.25, 0.0, 0.75]])
    for bad in (np.ones((2, 3)), -np.eye(2)):
        with pytest.raises(ValueError, match="counts"):
            chain_from_counts(bad)


def test_shipped_chains_and_the_persistent_variant():
    for name in ("reconstructed", "sumo", "persistent-0.5"):
        P = acc.lead_speed_matrix(name)
        assert P.shape == (21, 21) and np.all(P >= 0) and np.allclose(P.sum(axis=1), 1.0)
    B, P = 0.8, acc.lead_speed_matrix()
    assert np.allclose(acc.lead_speed_matrix(f"persistent-{B}"), (1 - B) * P + B * np.eye(21))
    shipped = acc.sumo_lead_speed_file()
    assert np.allclose(shipped["speeds"], acc.LEAD_SPEEDS)
    assert np.allclose(acc.lead_speed_matrix("sumo"), chain_from_counts(shipped["counts"]))
    assert acc.acc_problem(chain="sumo").disturbance.P.shape == (21, 21)
    assert np.allclose(acc.acc_problem(chain="sumo").disturbance.P, acc.lead_speed_matrix("sumo"))
    for bad in ("persistent-1", "persistent-x", "measured"):
        with pytest.raises(ValueError, match="chain"):
            acc.lead_speed_matrix(bad)


def test_sumo_lead_speeds_are_seeded_and_the_command_is_recorded():
    a = calibrate_lead_speed(steps=300, seed=3, episode_steps=150)
    assert a == calibrate_lead_speed(steps=300, seed=3, episode_steps=150)
    data = json.loads(a)
    assert 0 < np.sum(data["counts"]) <= 298          # at most one pair per transition of the same car ahead
    args = shlex.split(data["source"]["command"])
    assert args[:3] == ["dcoc", "calibrate-traffic", "--acc-lead"] and "--seed" in args
    v0, v1 = collect_lead_speeds(60, seed=1)
    assert v0.shape == v1.shape and v0.size > 0 and np.all((v0 >= 0) & (v1 >= 0) & (v1 <= 40.0))
    for bad in ({"steps": 0}, {"steps": 10, "episode_steps": 1}):
        with pytest.raises(ValueError, match="steps"):
            collect_lead_speeds(**bad)


@pytest.mark.slow
def test_shipped_sumo_chain_regenerates_bit_for_bit():
    shipped = acc.sumo_lead_speed_file()
    args = shlex.split(shipped["source"]["command"])
    kw = {k.lstrip("-").replace("-", "_"): int(v) for k, v in zip(args[3::2], args[4::2])}
    assert json.loads(calibrate_lead_speed(**kw))["counts"] == shipped["counts"]
