"""Gymnasium environments of the dcoc plants, and the adapters both ways.

:class:`DCOCEnv` wraps a :class:`dcoc.Problem` or :class:`dcoc.StochasticProblem`: the observation is the state
(and, on a stochastic plant, the value of the current disturbance w_t, which the DCOC policy sees), the action
space is U (``Discrete(|U|)``: the studies' U are finite; action i is ``problem.U.points[i]``), the reward is the
yield g(x_t, u_t) (1 per step for time maximization), ``terminated`` is the first exit from G and ``truncated``
the cap ``max_steps``. Stochastic transitions (the mode theta_t and the next disturbance w_t+1) are drawn from
the environment's ``np_random`` by the closed-loop engine's own sampler, so the env and
:func:`dcoc.run_closed_loop` step the same model. Seeded through ``reset(seed=...)``.

Registered ids: :data:`ENVIRONMENTS`, registered when this module is imported, so that
``gymnasium.make("dcoc.envs:dcoc/VDP-v0")`` works in a fresh interpreter (gymnasium 1.x imports the module named
before the colon; it no longer loads plugins from package entry points).

The other way: ``env.unwrapped.problem`` is the dcoc model (:func:`problem_of`), which the DP and MPC solvers
take, and :func:`act` runs any dcoc controller (``u = controller(x, t[, w])``) in any of these environments.
"""

from __future__ import annotations

import numpy as np

from .closed_loop import _plant
from .problem import Problem, StochasticProblem
from .validation import check_int

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as exc:  # pragma: no cover - the extra is installed by the test command
    raise ImportError("dcoc.envs needs gymnasium: pip install 'dcoc[rl]'") from exc

__all__ = ["DCOCEnv", "ENVIRONMENTS", "register_envs", "problem_of", "act"]


class DCOCEnv(gym.Env):
    """A DCOC plant as a gymnasium environment (see the module docstring). x0: the initial state (or a callable
    ``x0(np_random) -> x`` to sample one); w0: the initial disturbance index on a stochastic plant."""

    metadata = {"render_modes": []}

    def __init__(self, problem: Problem, x0, w0: int = 0, max_steps: int = 10_000):
        if not isinstance(problem, Problem):
            raise TypeError(f"problem must be a dcoc.Problem or dcoc.StochasticProblem, got {type(problem).__name__}")
        self.problem = problem
        self.stochastic = isinstance(problem, StochasticProblem)
        self.max_steps = check_int(max_steps, "max_steps", low=1)
        self._x0 = x0 if callable(x0) else np.asarray(x0, dtype=float).reshape(problem.n)
        nW = len(problem.disturbance) if self.stochastic else 1
        self.w0 = check_int(w0, "w0", low=0, high=nW - 1)
        self._adapter = _plant(problem)
        self._w_values = (np.asarray(problem.disturbance.values, dtype=float).reshape(nW, -1) if self.stochastic
                          else np.zeros((1, 0)))
        dim = problem.n + self._w_values.shape[1]
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float64)
        self.action_space = spaces.Discrete(len(problem.U))
        self.x, self.w, self.t = None, self.w0, 0

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.x, self._w_values[self.w]]).astype(np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = np.array(self._x0(self.np_random) if callable(self._x0) else self._x0, dtype=float)
        self.w, self.t = self.w0, 0
        return self._obs(), {"w": self.w, "t": 0}

    def step(self, action):
        if self.x is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an index in 0 .. {self.action_space.n - 1}, got {action!r}")
        u = self.problem.U.points[int(action)][None]
        X, T, W = self.x[None], np.array([self.t]), np.array([self.w])
        reward = float(np.asarray(self.problem.yield_value(X, u), dtype=float).reshape(-1)[0])
        r = self.np_random.random((1, 2)) if self.stochastic else None
        Y, Wn, _ = self._adapter.advance(X, u, T, W, r)
        self.x, self.w, self.t = Y[0], int(Wn[0]), self.t + 1
        terminated = not bool(self._adapter.in_G(Y, T + 1)[0])
        truncated = not terminated and self.t >= self.max_steps
        return self._obs(), reward, terminated, truncated, {"w": self.w, "t": self.t}


def problem_of(env) -> Problem:
    """The dcoc model behind a gymnasium environment (``env.unwrapped.problem``), for the DP / MPC solvers."""
    problem = getattr(getattr(env, "unwrapped", env), "problem", None)
    if not isinstance(problem, Problem):
        raise TypeError("this environment has no dcoc model attached (env.unwrapped.problem)")
    return problem


def act(env, controller, seed=None, max_steps: int | None = None) -> tuple[int, float]:
    """Run a dcoc controller in ``env`` from reset(seed) until terminated or truncated; returns (steps, return).
    The controller's control is mapped to the action index of the nearest control of U."""
    problem = problem_of(env)
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    if hasattr(controller, "reset"):
        controller.reset(obs[None, :problem.n], np.array([info["w"]]) if base.stochastic else None, 0)
    points = problem.U.points
    total, steps = 0.0, 0
    while max_steps is None or steps < max_steps:
        x = obs[None, :problem.n]
        t = np.array([info["t"]])
        u = controller(x, t, np.array([info["w"]])) if base.stochastic else controller(x, t)
        a = int(np.argmin(np.linalg.norm(points - np.asarray(u, dtype=float).reshape(1, -1), axis=1)))
        obs, reward, terminated, truncated, info = env.step(a)
        total += reward
        steps += 1
        if terminated or truncated:
            break
    return steps, total


def _intro():
    from .models.intro import X0, intro_problem

    return intro_problem(), X0


def _vdp():
    from .models.vdp import X0, vdp_problem

    return vdp_problem(1.0), X0


def _pendulum():
    from .models.pendulum import pendulum_problem

    return pendulum_problem(), np.zeros(2), 2


def _leo():
    from .models.leo import circular_orbit, leo_problem

    return leo_problem(), circular_orbit(300e3)


def _smpc():
    from .models import smpc_example as S

    return S.plant(), np.r_[S.X0, 0.0], S.W0


def _acc():
    from .models import acc
    from .studies.acc_dp import W0

    return acc.acc_problem(), acc.acc_x0(), W0


def _glider():
    from .models.glider import glider_problem
    from .studies.glider import W0, X0

    return glider_problem(), X0, W0


def _vdp2():
    from .models.vdp2 import X0, vdp2_problem

    return vdp2_problem(), X0


def _leo2():
    from .models.leo import M2_0, circular_orbit, leo2_problem

    return leo2_problem(), circular_orbit(300e3, M2_0)


def _rocket():
    from .models.rocket_attitude import X0, RocketAttitudeModel

    return RocketAttitudeModel().problem(), X0


def _geo_ns():
    from .models.geo_ns import X0, GeoNSModel

    return GeoNSModel().problem(), X0


def _driving():
    from .models import driving

    return driving.driving_problem(), driving.driving_x0(), driving.driving_w0()


# id -> (builder, default max_steps); a builder returns (problem, x0[, w0]): the plants of the studies intro,
# vdp-dp / vdp-adp, vdp2, leo1, leo2, pendulum, glider, acc-dp, smpc-tree, rocket-attitude, geo-ns (its decision
# steps) and driving-dp (the hybrid driving model with the lane-change limit, the shipped SUMO calibration), from
# the studies' initial states
ENVIRONMENTS = {"dcoc/Intro-v0": (_intro, 1_000), "dcoc/VDP-v0": (_vdp, 2_000), "dcoc/VDP2-v0": (_vdp2, 5_000),
                "dcoc/LEO-v0": (_leo, 400 * 86400), "dcoc/LEO2-v0": (_leo2, 45 * 43200),
                "dcoc/Pendulum-v0": (_pendulum, 20_000), "dcoc/Glider-v0": (_glider, 100_000),
                "dcoc/ACC-v0": (_acc, 200_000), "dcoc/SMPCExample-v0": (_smpc, 300),
                "dcoc/RocketAttitude-v0": (_rocket, 1_000), "dcoc/GeoNS-v0": (_geo_ns, 20_000),
                "dcoc/Driving-v0": (_driving, 100_000)}


def make_env(env_id: str, max_steps: int | None = None) -> DCOCEnv:
    """The environment ``env_id`` of :data:`ENVIRONMENTS` (what gymnasium.make calls)."""
    builder, cap = ENVIRONMENTS[env_id]
    problem, x0, *w0 = builder()
    return DCOCEnv(problem, x0, w0[0] if w0 else 0, max_steps=cap if max_steps is None else max_steps)


def register_envs() -> None:
    """Register :data:`ENVIRONMENTS` with gymnasium (idempotent)."""
    for env_id in ENVIRONMENTS:
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="dcoc.envs:make_env", kwargs={"env_id": env_id})


register_envs()
