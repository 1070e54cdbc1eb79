"""Gymnasium environments of the plants: they pass gymnasium's checker, are seeded, step the same model as the
closed-loop engine, and any dcoc controller acts in them."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dcoc
from dcoc.dp import stochastic_value_iteration, value_iteration
from dcoc.envs import ENVIRONMENTS, DCOCEnv, act, problem_of
from dcoc.models.intro import X0, intro_grid, intro_problem
from dcoc.models.pendulum import pendulum_grid, pendulum_problem


@pytest.mark.parametrize("env_id", sorted(ENVIRONMENTS))
def test_every_environment_passes_the_checker(env_id):
    env = gym.make(env_id)
    with pytest.warns(UserWarning, match="infinity"):  # the states are unbounded outside G
        check_env(env.unwrapped, skip_render_check=True)
    assert isinstance(problem_of(env), dcoc.Problem)


def test_make_in_a_fresh_interpreter_by_module_prefix():
    code = "import gymnasium as g; e = g.make('dcoc.envs:dcoc/VDP-v0'); print(e.reset(seed=1)[0].shape)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "(3,)"


def test_a_dp_policy_in_the_env_matches_the_closed_loop():
    problem = intro_problem()
    res = value_iteration(problem, intro_grid(), initial=0.0, eps=1e-9, max_iter=1000)
    env = gym.make("dcoc/Intro-v0")
    steps, ret = act(env, res.policy(), seed=0)
    assert steps == dcoc.simulate(problem, res.policy(), X0, 1000).exit_time == 17 and ret == 17.0


def test_stochastic_env_is_seeded_and_is_the_engines_model():
    p = pendulum_problem()
    policy = stochastic_value_iteration(p, pendulum_grid(), learning_rate=0.00375, damping=0.95).policy()
    env = DCOCEnv(p, [0.0, 0.0], w0=2, max_steps=300)
    a = act(env, policy, seed=7)
    assert act(env, policy, seed=7) == a  # seeded
    obs, info = env.reset(seed=3)
    assert obs.shape == (3,) and obs[2] == p.disturbance.values.reshape(-1)[2] and info["w"] == 2
    # the same law as the closed-loop engine: the empirical next-disturbance frequencies from w = 2 under u = 0
    zero = int(np.argmin(np.linalg.norm(p.U.points, axis=1)))
    counts = np.zeros(5)
    for s in range(2000):
        env.reset(seed=s)
        counts[env.step(zero)[4]["w"]] += 1
    assert np.allclose(counts / counts.sum(), p.disturbance.P[2], atol=0.04)


def test_bad_env_input_is_refused():
    with pytest.raises(TypeError, match="problem must be a dcoc.Problem"):
        DCOCEnv("pendulum", [0.0, 0.0])
    with pytest.raises(ValueError, match="w0 must be an integer in 0 .. 4"):
        DCOCEnv(pendulum_problem(), [0.0, 0.0], w0=5)
    env = DCOCEnv(intro_problem(), X0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be an index"):
        env.step(99)
    with pytest.raises(TypeError, match="no dcoc model"):
        problem_of(object())


@pytest.mark.parametrize("env_id", ["dcoc/RocketAttitude-v0", "dcoc/GeoNS-v0"])
def test_the_spacecraft_envs_step_the_studies_models(env_id):
    """A constant control in the env exits when the closed-loop engine's run of the same model exits."""
    env = gym.make(env_id)
    problem = problem_of(env)
    u = problem.U.points[len(problem.U) // 3]
    hold = (lambda x, t: np.broadcast_to(u, (len(x), problem.p)))
    steps, ret = act(env, hold, seed=0)
    tr = dcoc.simulate(problem, hold, env.unwrapped._x0, env.unwrapped.max_steps)
    assert steps == tr.exit_time == ret and 0 < steps < env.unwrapped.max_steps


def test_the_driving_env_is_the_hybrid_model():
    env = gym.make("dcoc/Driving-v0")
    problem = problem_of(env)
    assert isinstance(problem, dcoc.StochasticProblem) and problem.modes is not None
    obs, info = env.reset(seed=4)
    assert obs.shape == (problem.n + np.asarray(problem.disturbance.values).reshape(len(problem.disturbance), -1)
                         .shape[1],)
    keep = int(np.argmin(np.linalg.norm(problem.U.points, axis=1)))
    runs = [act(env, lambda x, t, w: np.broadcast_to(problem.U.points[keep], (len(x), problem.p)), seed=s)
            for s in (1, 1, 2)]
    assert runs[0] == runs[1] and all(0 < n < env.unwrapped.max_steps for n, _ in runs)
