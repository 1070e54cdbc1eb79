"""Gymnasium environments of the plants: they pass gymnasium's checker, are seeded, step the same model as the
closed-loop engine, and any dcoc controller acts in them."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from gymnasium.utils.env_checker import check_env

import dcoc
from dcoc.dp import stochastic_value_iteration, value_iteration
from dcoc.envs import ENVIRONMENTS, DCOCEnv, act, make_env, problem_of
from dcoc.lq import LQProblem
from dcoc.mathprog.linear_model import LinearDCOC
from dcoc.mathprog.model_base import ConstrainedModel
from dcoc.models.attitude_rw import attitude_rw
from dcoc.models.vdp_linear import X0 as VDPL_X0
from dcoc.models.vdp_linear import vdp_linear_model
from dcoc.mpc import LPMPCController, LQPreviewMPC, lp_mpc
from dcoc.mpc.lq_preview import first_order_hold_cost
from dcoc.models.intro import X0, intro_grid, intro_problem
from dcoc.models.pendulum import pendulum_grid, pendulum_problem


VARIANTS = [(env_id, {}) for env_id in sorted(ENVIRONMENTS)] + [
    ("dcoc/AttitudeRW-v0", {"wheels": 1, "time": "continuous"}), ("dcoc/GeoStation-v0", {"time": "onoff"}),
    ("dcoc/AttitudeLinear-v0", {"matrices": "printed"})]


@pytest.mark.parametrize("env_id, options", VARIANTS, ids=[f"{i}{o}" for i, o in VARIANTS])
def test_every_environment_passes_the_checker(env_id, options):
    env = gym.make(env_id, **options)
    with pytest.warns(UserWarning, match="infinity"):  # the states are unbounded outside G
        check_env(env.unwrapped, skip_render_check=True)
    model = problem_of(env)
    if isinstance(env.action_space, gym.spaces.Discrete):
        assert isinstance(model, dcoc.Problem) and env.action_space.n == len(model.U)
    elif isinstance(model, LQProblem):  # no U in (6.1): the stated bound u_max on [u(t_k), u(t_k+1)]
        assert env.action_space.shape == (2 * model.m,) and np.all(env.action_space.high == 1e-3)
    else:  # a programming model: the box of its U
        assert isinstance(model, ConstrainedModel)
        assert np.array_equal(env.action_space.low, model.control_box(0)[0])
        assert np.array_equal(env.action_space.high, model.control_box(0)[1])


def test_the_lp_mpc_acts_in_the_linear_env_as_in_its_own_closed_loop():
    """Algorithm 3.3 as a controller in the vdp-linear env exits where lp_mpc's closed loop exits, and zero control
    where the model's own exit time says (15, Table 3.1)."""
    env = gym.make("dcoc/VDPLinear-v0")
    model = problem_of(env)
    steps, ret = act(env, LPMPCController(model, 25))
    assert steps == ret == lp_mpc(model, VDPL_X0, 25).exit_time > 15
    assert act(env, lambda x, t: np.zeros((1, 1)))[0] == model.exit_time(VDPL_X0, []) == 15


def test_a_continuous_time_env_finds_the_exit_between_the_samples():
    """One wheel, u = 0: the env's exit time is that of one solve_ivp of (3.41) over the whole run with the
    boundary of G as events (an independent integration), and lies in the last sampling interval."""
    env = gym.make("dcoc/AttitudeRW-v0", wheels=1, time="continuous")
    sc, model = attitude_rw(1), problem_of(env)
    env.reset(seed=0)
    steps, info = 0, {}
    while "exit_time_continuous" not in info:
        *_, info = env.step(np.zeros(1))
        steps += 1
    C, b = model.membership_rows()
    events = []
    for r in range(len(b)):
        def ev(t, y, r=r):
            return C[r] @ y - b[r]
        ev.terminal, ev.direction = True, 1.0
        events.append(ev)
    sol = solve_ivp(lambda t, y: sc.rhs(y, np.zeros(1)), (0.0, 10 * steps * sc.dt), sc.x0(), method="DOP853",
                    rtol=1e-11, atol=1e-13, events=events)
    t_exit = min(t[0] for t in sol.t_events if len(t))
    assert (steps - 1) * sc.dt < info["exit_time_continuous"] <= steps * sc.dt
    assert info["exit_time_continuous"] == pytest.approx(t_exit, rel=1e-6)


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
    with pytest.raises(TypeError, match="carries its own U"):
        DCOCEnv(intro_problem(), X0, U=dcoc.Box([0.0], [1.0]))
    with pytest.raises(ValueError, match="env_id must be one of"):
        make_env("dcoc/Nothing-v0")
    with pytest.raises(ValueError, match="time must be one of"):
        make_env("dcoc/AttitudeRW-v0", time="hybrid")


@pytest.mark.parametrize("case", [1, 2])
def test_the_lq_env_returns_minus_the_cost_of_the_preview_mpc(case):
    """The preview MPC (d~ = 0) acting in the LQ env: the episode is the horizon and its return is -J (6.2) of the
    engine's closed loop of the same controller on the same plant (first_order_hold_cost)."""
    env = gym.make("dcoc/LQOrbit-v0", case=case)
    base = env.unwrapped
    ctrl = LQPreviewMPC(problem_of(env), base.dt * base.max_steps, None, dt=base.dt)
    steps, ret = act(env, ctrl)
    *_, trajs, _ = dcoc.run_closed_loop(base.plant, ctrl, base._x0[None], max_steps=ctrl.steps)
    assert steps == ctrl.steps == trajs[0].exit_time
    assert ret == pytest.approx(-first_order_hold_cost(problem_of(env), trajs[0], ctrl.dt), rel=1e-9)
    with pytest.raises(ValueError, match="episode is its horizon"):
        make_env("dcoc/LQOrbit-v0", max_steps=10)


def test_bad_box_actions_are_refused():
    model = vdp_linear_model()
    with pytest.raises(TypeError, match="U must be a dcoc.Box of the 1 controls"):
        DCOCEnv(model, VDPL_X0, U=dcoc.Box([0.0, 0.0], [1.0, 1.0]))
    env = DCOCEnv(model, VDPL_X0, max_steps=5)
    env.reset(seed=0)
    for bad in (np.array([12.5]), np.array([np.nan]), np.zeros(2)):
        with pytest.raises(ValueError, match=r"action must be a finite vector of shape \(1,\)"):
            env.step(bad)
    # U a polytope |u1| + |u2| <= 1: the action space is its bounding box, and a corner of the box is refused
    C = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
    diamond = LinearDCOC(np.eye(2), np.eye(2), dcoc.Box([-1.0, -1.0], [1.0, 1.0]), (C, np.ones(4)))
    env = DCOCEnv(diamond, np.zeros(2))
    assert np.allclose(env.action_space.low, -1.0) and np.allclose(env.action_space.high, 1.0)
    env.reset(seed=0)
    env.step(np.array([0.5, -0.5]))
    with pytest.raises(ValueError, match="in the box but not in U_1"):
        env.step(np.array([0.9, 0.9]))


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
