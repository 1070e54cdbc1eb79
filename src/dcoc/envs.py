"""Gymnasium environments of the dcoc plants, and the adapters both ways.

:class:`DCOCEnv` wraps a :class:`dcoc.Problem`, a :class:`dcoc.StochasticProblem`, a programming model or a
FunctionPlant: the observation is the state (and, on a stochastic plant, the value of the current disturbance w_t,
which the DCOC policy sees), the action space is U (``Discrete(|U|)`` for the finite U of the grid studies, action
i is ``problem.U.points[i]``; a ``Box`` for the programming models of Chapter 3 and their continuous-time plants,
the action is the control), the reward is the yield g(x_t, u_t) (1 per step for time maximization),
``terminated`` is the first exit from G and ``truncated`` the cap ``max_steps``. Stochastic transitions (the mode
theta_t and the next disturbance w_t+1) are drawn from the environment's ``np_random`` by the closed-loop engine's
own sampler, so the env and :func:`dcoc.run_closed_loop` step the same model. Seeded through ``reset(seed=...)``.

Registered ids: :data:`ENVIRONMENTS`, registered when this module is imported, so that
``gymnasium.make("dcoc.envs:dcoc/VDP-v0")`` works in a fresh interpreter (gymnasium 1.x imports the module named
before the colon; it no longer loads plugins from package entry points).

The other way: ``env.unwrapped.problem`` is the dcoc model (:func:`problem_of`), which the DP and MPC solvers
take, and :func:`act` runs any dcoc controller (``u = controller(x, t[, w])``) in any of these environments.
"""

from __future__ import annotations

import numpy as np

from .closed_loop import FunctionPlant, _plant
from .problem import Problem, StochasticProblem
from .sampled import SampledPlant
from .sets import Box
from .validation import check_choice, check_int, check_number

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as exc:  # pragma: no cover - the extra is installed by the test command
    raise ImportError("dcoc.envs needs gymnasium: pip install 'dcoc[rl]'") from exc

__all__ = ["DCOCEnv", "LQEnv", "ENVIRONMENTS", "register_envs", "problem_of", "act"]


class DCOCEnv(gym.Env):
    """A DCOC plant as a gymnasium environment (see the module docstring).

    problem : a :class:`dcoc.Problem` / :class:`dcoc.StochasticProblem` (action space ``Discrete(|U|)``), a
        programming model (:class:`dcoc.mathprog.LinearDCOC` / :class:`dcoc.mathprog.NonlinearDCOC`: ``step(x, u,
        t)``, ``in_G(x, t)``) or a :class:`dcoc.FunctionPlant` (e.g. a continuous-time plant of
        :func:`dcoc.sampled_plant`); the last two act on a ``Box`` action space.
    x0 : the initial state, or a callable ``x0(np_random) -> x`` that samples one.
    w0 : the initial disturbance index on a stochastic plant.
    max_steps : the cap at which an episode is truncated.
    U : the control box (a :class:`dcoc.Box`) of a model or FunctionPlant; a model's default is the bounding box of
        its U_0, and an action must also lie in the model's U_t.
    model : the dcoc model a FunctionPlant is sampled from (what :func:`problem_of` returns; default the plant).
    """

    metadata = {"render_modes": []}

    def __init__(self, problem, x0, w0: int = 0, max_steps: int = 10_000, *, U=None, model=None):
        from .mathprog.model_base import ConstrainedModel

        self.stochastic = isinstance(problem, StochasticProblem)
        self.max_steps = check_int(max_steps, "max_steps", low=1)
        if isinstance(problem, Problem):
            if U is not None or model is not None:
                raise TypeError("U and model are for programming models and FunctionPlants; a dcoc.Problem "
                                "carries its own U")
            self._adapter, self._U = _plant(problem), None
            self.action_space = spaces.Discrete(len(problem.U))
        elif isinstance(problem, (ConstrainedModel, FunctionPlant)):
            plant = problem if isinstance(problem, FunctionPlant) else FunctionPlant(
                step=problem.step, in_G=problem.in_G, n=problem.n, p=problem.p)
            if U is None and isinstance(problem, ConstrainedModel):
                U = Box(*problem.control_box(0))
            if not isinstance(U, Box) or U.ndim != problem.p:
                raise TypeError(f"U must be a dcoc.Box of the {problem.p} controls, got {U!r}")
            self._adapter, self._U = _plant(plant), U
            self.action_space = spaces.Box(U.lower, U.upper, dtype=np.float64)
        else:
            raise TypeError(f"problem must be a dcoc.Problem or dcoc.StochasticProblem, a programming model "
                            f"(LinearDCOC, NonlinearDCOC) or a FunctionPlant, got {type(problem).__name__}")
        self.problem = problem if model is None else model
        self.plant = problem
        self.n, self.p = problem.n, problem.p
        self._x0 = x0 if callable(x0) else np.asarray(x0, dtype=float).reshape(problem.n)
        nW = len(problem.disturbance) if self.stochastic else 1
        self.w0 = check_int(w0, "w0", low=0, high=nW - 1)
        self._w_values = (np.asarray(problem.disturbance.values, dtype=float).reshape(nW, -1) if self.stochastic
                          else np.zeros((1, 0)))
        dim = problem.n + self._w_values.shape[1]
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float64)
        self.x, self.w, self.t, self.u = None, self.w0, 0, None

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.x, self._w_values[self.w]]).astype(np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = np.array(self._x0(self.np_random) if callable(self._x0) else self._x0, dtype=float)
        self.w, self.t = self.w0, 0
        return self._obs(), {"w": self.w, "t": 0}

    def control(self, action) -> np.ndarray:
        """The control u (p,) of an action: ``U.points[action]`` (Discrete) or the action itself (Box)."""
        if self._U is None:
            if not self.action_space.contains(action):
                raise ValueError(f"action must be an index in 0 .. {self.action_space.n - 1}, got {action!r}")
            return self.problem.U.points[int(action)]
        u = np.asarray(action, dtype=float)
        if u.shape != (self.p,) or not np.isfinite(u).all() or not self.action_space.contains(u):
            raise ValueError(f"action must be a finite vector of shape ({self.p},) in the box "
                             f"[{self._U.lower.tolist()}, {self._U.upper.tolist()}], got {action!r}")
        check = getattr(self.plant, "check_control", None)
        if check is not None and not check(u, self.t):
            raise ValueError(f"action {u.tolist()} is in the box but not in U_{self.t} of {self.plant.name}")
        return u

    def step(self, action):
        if self.x is None:
            raise RuntimeError("call reset() before step()")
        self.u = self.control(action)  # the control this step applied
        u = self.u[None]
        X, T, W = self.x[None], np.array([self.t]), np.array([self.w])
        a = self._adapter
        reward = float(a.constant_yield if a.constant_yield is not None
                       else np.asarray(a.yields(X, u), dtype=float).reshape(-1)[0])
        r = self.np_random.random((1, 2)) if self.stochastic else None
        Y, Wn, _ = a.advance(X, u, T, W, r)
        self.x, self.w, self.t = Y[0], int(Wn[0]), self.t + 1
        terminated = not bool(a.in_G(Y, T + 1)[0])
        truncated = not terminated and self.t >= self.max_steps
        info = {"w": self.w, "t": self.t}
        if terminated and isinstance(self.plant, SampledPlant):  # the exit between the samples
            info["exit_time_continuous"] = float(self.plant.exit_time(self.x, self.t))
        return self._obs(), reward, terminated, truncated, info


class LQEnv(DCOCEnv):
    """The LQ problem (6.1)-(6.2) over the horizon [0, T] on a sampled plant with a first-order hold: the action is
    [u(t_k), u(t_k+1)] (2m; |u_i| <= ``u_max``, unbounded by default as in (6.1)), the reward is minus J's part on
    the interval, (dt/6)(a'Ra + a'Rb + b'Rb) for the control exactly and (dt/4)(x_k'Q x_k + x_k+1'Q x_k+1) for the
    state (trapezoid), and the episode terminates at t_nu = T with minus the terminal cost x'Sx / 2; so the return
    is -J of :func:`dcoc.mpc.lq_preview.first_order_hold_cost`. No G: the state is free."""

    def __init__(self, problem, plant: FunctionPlant, x0, steps: int, dt: float, u_max: float = np.inf):
        m = problem.m
        u_max = check_number(u_max, "u_max", low=0.0, low_inclusive=False, allow_inf=True)
        super().__init__(plant, x0, max_steps=steps, U=Box(np.full(2 * m, -u_max), np.full(2 * m, u_max)),
                         model=problem)
        self.dt = check_number(dt, "dt", low=0.0, low_inclusive=False)

    def step(self, action):
        x = self.x  # DCOCEnv.step replaces self.x, never writes into it
        obs, _, _, _, info = super().step(action)
        P, m, dt = self.problem, self.problem.m, self.dt
        a, b, y = self.u[:m], self.u[m:], self.x
        cost = dt / 6.0 * (a @ P.R @ a + a @ P.R @ b + b @ P.R @ b) + dt / 4.0 * (x @ P.Q @ x + y @ P.Q @ y)
        terminated = self.t >= self.max_steps
        if terminated:
            cost += 0.5 * y @ P.S @ y
        return obs, -float(cost), terminated, False, info


def problem_of(env):
    """The dcoc model behind a gymnasium environment (``env.unwrapped.problem``: a :class:`dcoc.Problem`, or the
    programming model of a Box-action plant, the LQProblem of :class:`LQEnv`), for the DP / MPC / LQ solvers."""
    from .lq import LQProblem
    from .mathprog.model_base import ConstrainedModel

    problem = getattr(getattr(env, "unwrapped", env), "problem", None)
    if not isinstance(problem, (Problem, ConstrainedModel, FunctionPlant, LQProblem)):
        raise TypeError("this environment has no dcoc model attached (env.unwrapped.problem)")
    return problem


def act(env, controller, seed=None, max_steps: int | None = None) -> tuple[int, float]:
    """Run a dcoc controller in ``env`` from reset(seed) until terminated or truncated; returns (steps, return).
    On a Discrete action space the controller's control is mapped to the index of the nearest control of U; on a
    Box it is the action, clipped to the box (a solver's control may overshoot a bound by its tolerance)."""
    problem_of(env)
    base = env.unwrapped
    n = base.n
    obs, info = env.reset(seed=seed)
    if hasattr(controller, "reset"):
        controller.reset(obs[None, :n], np.array([info["w"]]) if base.stochastic else None, 0)
    box = isinstance(base.action_space, spaces.Box)
    points = None if box else base.problem.U.points
    total, steps = 0.0, 0
    while max_steps is None or steps < max_steps:
        x = obs[None, :n]
        t = np.array([info["t"]])
        u = np.asarray(controller(x, t, np.array([info["w"]])) if base.stochastic else controller(x, t),
                       dtype=float).reshape(-1)
        a = (np.clip(u, base.action_space.low, base.action_space.high) if box
             else int(np.argmin(np.linalg.norm(points - u[None], axis=1))))
        obs, reward, terminated, truncated, info = env.step(a)
        total += reward
        steps += 1
        if terminated or truncated:
            break
    return steps, total


def _intro(max_steps):
    from .models.intro import X0, intro_problem

    return dict(problem=intro_problem(), x0=X0)


def _vdp(max_steps, mu: float = 1.0):
    from .models.vdp import X0, vdp_problem

    return dict(problem=vdp_problem(mu), x0=X0)


def _pendulum(max_steps):
    from .models.pendulum import pendulum_problem

    return dict(problem=pendulum_problem(), x0=np.zeros(2), w0=2)


def _leo(max_steps):
    from .models.leo import circular_orbit, leo_problem

    return dict(problem=leo_problem(), x0=circular_orbit(300e3))


def _smpc(max_steps):
    from .models import smpc_example as S

    return dict(problem=S.plant(), x0=np.r_[S.X0, 0.0], w0=S.W0)


def _acc(max_steps):
    from .models import acc
    from .studies.acc_dp import W0

    return dict(problem=acc.acc_problem(), x0=acc.acc_x0(), w0=W0)


def _glider(max_steps):
    from .models.glider import glider_problem
    from .studies.glider import W0, X0

    return dict(problem=glider_problem(), x0=X0, w0=W0)


def _vdp2(max_steps):
    from .models.vdp2 import X0, vdp2_problem

    return dict(problem=vdp2_problem(), x0=X0)


def _leo2(max_steps):
    from .models.leo import M2_0, circular_orbit, leo2_problem

    return dict(problem=leo2_problem(), x0=circular_orbit(300e3, M2_0))


def _rocket(max_steps):
    from .models.rocket_attitude import X0, RocketAttitudeModel

    return dict(problem=RocketAttitudeModel().problem(), x0=X0)


def _geo_ns(max_steps):
    from .models.geo_ns import X0, GeoNSModel

    return dict(problem=GeoNSModel().problem(), x0=X0)


def _driving(max_steps):
    from .models import driving

    return dict(problem=driving.driving_problem(), x0=driving.driving_x0(), w0=driving.driving_w0())


def _vdp_linear(max_steps):
    from .models.vdp_linear import X0, vdp_linear_model

    return dict(problem=vdp_linear_model(), x0=X0)


def _attitude_linear(max_steps, matrices: str = "physical"):
    from .models.attitude import X0, attitude_linear_model

    return dict(problem=attitude_linear_model(matrices), x0=X0)


def _attitude_rw(max_steps, wheels: int = 3, time: str = "discrete"):
    from .models.attitude_rw import attitude_rw_models
    from .studies.attitude_rw import continuous_plant

    check_choice(time, "time", ("discrete", "continuous"))
    sc, model, _ = attitude_rw_models(wheels)
    plant = model if time == "discrete" else continuous_plant(sc, model)
    return dict(problem=plant, x0=sc.x0(), U=sc.U(), model=model)


def _geo_station(max_steps, time: str = "discrete", dv_max: float = 1.0):
    from .models.geo_station import X0_CONTINUOUS, GeoStation, geo_station_models
    from .studies.geo_mpc import station_plant

    check_choice(time, "time", ("discrete", "continuous", "onoff"))
    station = GeoStation(dv_max=dv_max)
    model, _ = geo_station_models(station, max_steps + 1)
    plant = model if time == "discrete" else station_plant(station, model, "zero" if time == "continuous" else
                                                           "pulse", (max_steps + 1) * station.dt)
    return dict(problem=plant, x0=X0_CONTINUOUS, U=station.U(), model=model)


def _lq_orbit(max_steps, case: int = 1, u_max: float = 1e-3):
    from .lq import time_grid
    from .studies.lq_orbit import CASES, MODES, MPC_DT, case_problem, sampled_orbit_plant

    if case not in CASES:
        raise ValueError(f"case must be one of {sorted(CASES)}, got {case!r}")
    orbit, model, problem = case_problem(case)
    t, dt = time_grid(orbit.period, dt=MPC_DT)
    return dict(env_class=LQEnv, problem=problem, plant=sampled_orbit_plant(orbit, model, dt, MODES["full"]),
                x0=np.array(CASES[case]["x0"], dtype=float), steps=len(t) - 1, dt=dt, u_max=u_max)


# id -> (builder, default max_steps); a builder(max_steps, **options) returns the keyword arguments of DCOCEnv.
# Discrete actions: the plants of the studies intro, vdp-dp / vdp-adp (option mu, 1 by default: the reading that fits
# Table 2.1; 2 is the printed model), vdp2, leo1, leo2, pendulum, glider, acc-dp
# (and acc-smpc), smpc-tree, rocket-attitude, geo-ns (its decision steps) and driving-dp (and driving-adp,
# driving-smpc, driving-hybrid-smpc: the hybrid driving model with the lane-change limit, the shipped SUMO
# calibration). Box actions: the programming models of vdp-linear, attitude-linear (option matrices="physical" or
# "printed"), attitude-rw (wheels=1, 2, 3; time="discrete" or "continuous") and geo-mpc (time="discrete",
# "continuous" or "onoff" thrusters; dv_max in m/s), the continuous-time ones integrated by solve_ivp with the
# studies' tolerances, their exit between the samples in ``info["exit_time_continuous"]`` (seconds). LQ (no G, an
# :class:`LQEnv` whose episode is the horizon, one orbital period): lq-orbit's nonlinear plant (6.41) with the
# first-order hold (case=1 or 2, dt = T / round(T / 100 s)). Its actions are bounded by u_max = 1e-3 km/s^2, which
# Chapter 6 does not have (the LQ problem is unconstrained): 4x the largest control of the preview MPC in either
# case (2.4e-4 km/s^2, case 2), so that the samples of an untrained agent stay physical. All from the studies'
# initial states.
ENVIRONMENTS = {"dcoc/Intro-v0": (_intro, 1_000), "dcoc/VDP-v0": (_vdp, 2_000), "dcoc/VDP2-v0": (_vdp2, 5_000),
                "dcoc/LEO-v0": (_leo, 400 * 86400), "dcoc/LEO2-v0": (_leo2, 45 * 43200),
                "dcoc/Pendulum-v0": (_pendulum, 20_000), "dcoc/Glider-v0": (_glider, 100_000),
                "dcoc/ACC-v0": (_acc, 200_000), "dcoc/SMPCExample-v0": (_smpc, 300),
                "dcoc/RocketAttitude-v0": (_rocket, 1_000), "dcoc/GeoNS-v0": (_geo_ns, 20_000),
                "dcoc/Driving-v0": (_driving, 100_000), "dcoc/VDPLinear-v0": (_vdp_linear, 1_000),
                "dcoc/AttitudeLinear-v0": (_attitude_linear, 2_000), "dcoc/AttitudeRW-v0": (_attitude_rw, 2_000),
                "dcoc/GeoStation-v0": (_geo_station, 1_000), "dcoc/LQOrbit-v0": (_lq_orbit, None)}


def make_env(env_id: str, max_steps: int | None = None, **options) -> DCOCEnv:
    """The environment ``env_id`` of :data:`ENVIRONMENTS` (what gymnasium.make calls); ``options`` go to its
    builder (see the comment on :data:`ENVIRONMENTS`)."""
    if env_id not in ENVIRONMENTS:
        raise ValueError(f"env_id must be one of {sorted(ENVIRONMENTS)}, got {env_id!r}")
    builder, cap = ENVIRONMENTS[env_id]
    if cap is None and max_steps is not None:
        raise ValueError(f"{env_id}'s episode is its horizon: max_steps cannot be set")
    cap = cap if max_steps is None else check_int(max_steps, "max_steps", low=1)
    kwargs = builder(cap, **options)
    env_class = kwargs.pop("env_class", DCOCEnv)
    return env_class(**kwargs) if cap is None else env_class(max_steps=cap, **kwargs)


def register_envs() -> None:
    """Register :data:`ENVIRONMENTS` with gymnasium (idempotent)."""
    for env_id in ENVIRONMENTS:
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="dcoc.envs:make_env", kwargs={"env_id": env_id})


register_envs()
