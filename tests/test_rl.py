"""The RL baseline (dcoc.rl): a short PPO / DQN training on a dcoc environment gives a seeded agent that acts as a
dcoc controller with controls of U, in the same closed loop and Monte Carlo as the DCOC policies, and that is saved
and loaded. A few thousand steps guarantee nothing about the exit times, so nothing is asserted of them beyond their
range."""

import numpy as np
import pytest

import dcoc
from dcoc.models.pendulum import pendulum_problem
from dcoc.rl import load_agent, train_agent


@pytest.fixture(scope="module")
def ppo_pendulum():
    return train_agent("dcoc/Pendulum-v0", "PPO", steps=1024, seed=3, train_max_steps=300, n_steps=256,
                       batch_size=64)


def test_a_short_training_gives_an_agent_with_controls_of_U(ppo_pendulum):
    agent = ppo_pendulum
    assert agent.env_steps >= 1024 and agent.train_time_s > 0 and agent.algorithm == "PPO"
    p = pendulum_problem()
    rng = np.random.default_rng(0)
    X = rng.uniform([-0.4, -1.2], [0.4, 1.2], size=(50, 2))
    W = rng.integers(0, len(p.disturbance), size=50)
    U = agent(X, np.zeros(50, dtype=np.int64), W)
    assert U.shape == (50, 1) and all(any(np.array_equal(u, v) for v in p.U.points) for u in U)
    mc = dcoc.monte_carlo(p, agent, np.zeros(2), 2, runs=8, seed=2, max_steps=200, record=1)
    assert np.all((mc.exit_times >= 1) & (mc.exit_times <= 200))
    again = dcoc.monte_carlo(p, agent, np.zeros(2), 2, runs=8, seed=2, max_steps=200, record=1)
    assert np.array_equal(mc.exit_times, again.exit_times)  # a deterministic agent, the same random numbers


def test_training_is_seeded_and_the_agent_is_saved_and_loaded(ppo_pendulum, tmp_path):
    twin = train_agent("dcoc/Pendulum-v0", "PPO", steps=1024, seed=3, train_max_steps=300, n_steps=256,
                       batch_size=64)
    X = np.random.default_rng(1).uniform([-0.4, -1.2], [0.4, 1.2], size=(30, 2))
    W = np.arange(30) % 5
    t = np.zeros(30, dtype=np.int64)
    assert np.array_equal(twin(X, t, W), ppo_pendulum(X, t, W))
    ppo_pendulum.save(str(tmp_path / "agent"))
    loaded = load_agent(str(tmp_path / "agent"))
    assert loaded.env_id == "dcoc/Pendulum-v0" and loaded.env_steps == ppo_pendulum.env_steps
    assert np.array_equal(loaded(X, t, W), ppo_pendulum(X, t, W))


def test_dqn_trains_on_a_deterministic_plant_and_acts_in_simulate():
    from dcoc.models.vdp import X0, vdp_problem

    agent = train_agent("dcoc/VDP-v0", "DQN", steps=500, seed=0, learning_starts=100)
    tr = dcoc.simulate(vdp_problem(1.0), agent, X0, 500)
    assert 1 <= tr.exit_time <= 500 and agent.env_steps >= 500


def test_bad_rl_input_is_refused(tmp_path):
    with pytest.raises(ValueError, match="algorithm must be one of"):
        train_agent("dcoc/VDP-v0", "SAC", steps=10)
    with pytest.raises(ValueError, match="Box action space"):
        train_agent("dcoc/VDPLinear-v0", "PPO", steps=10)
    with pytest.raises(ValueError, match="steps must be"):
        train_agent("dcoc/VDP-v0", "PPO", steps=0)
    with pytest.raises(FileNotFoundError, match="save the agent"):
        load_agent(str(tmp_path / "nothing"))
