"""Reinforcement-learning baselines: an agent of stable-baselines3 trained on a :mod:`dcoc.envs` environment, and the
trained agent as a dcoc controller, so that the same Monte Carlo (:func:`dcoc.monte_carlo`, with the same seeds,
hence the same random numbers) or :func:`dcoc.simulate` evaluates it beside the DCOC policy.

What a practitioner tries first: PPO, and DQN where U is finite, with stable-baselines3's default hyperparameters
and an MLP policy; the observations normalized by a running mean and variance (``VecNormalize``, frozen after
training; rewards left as they are: 1 per step in G). Training episodes are truncated at ``train_max_steps``; the
return the agent maximizes is then the discounted time in G (gamma = 0.99), the RL reading of (2.2).

Needs the extra ``dcoc[rl]`` (gymnasium, stable-baselines3 and PyTorch; the CPU build is enough).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .progress import bar
from .validation import check_choice, check_int

try:
    import gymnasium as gym
    import stable_baselines3 as sb3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
except ImportError as exc:  # pragma: no cover - the extra is installed by the test command
    raise ImportError("dcoc.rl needs stable-baselines3 and PyTorch: pip install 'dcoc[rl]'") from exc

__all__ = ["ALGORITHMS", "TrainedAgent", "train_agent", "load_agent"]

ALGORITHMS = ("PPO", "DQN")


@dataclass
class TrainedAgent:
    """A trained agent and its budget. Called as ``u = agent(x (N, n), t (N,)[, w (N,)])``: the greedy
    (deterministic) action of the policy at the normalized observations [x, w value], as a control of U."""

    model: object
    normalizer: VecNormalize
    problem: object
    algorithm: str
    env_id: str
    env_options: dict
    env_steps: int
    train_time_s: float
    seed: int

    vectorized = True

    def __post_init__(self):
        chain = getattr(self.problem, "disturbance", None)  # the w values the observations carry
        self._w_values = None if chain is None else np.asarray(chain.values, dtype=float).reshape(len(chain), -1)

    def __call__(self, x, t, w=None) -> np.ndarray:
        X = np.atleast_2d(np.asarray(x, dtype=float))
        obs = X
        if w is not None:
            obs = np.hstack([X, self._w_values[np.asarray(w, dtype=np.int64).reshape(-1)]])
        actions, _ = self.model.predict(self.normalizer.normalize_obs(obs), deterministic=True)
        return self.problem.U.points[np.asarray(actions, dtype=np.int64).reshape(-1)]

    def save(self, path: str) -> None:
        """The model (``path``.zip), the frozen observation statistics (``path``.vecnormalize.pkl) and what the agent
        is (``path``.json: algorithm, environment, budget, seed, the dcoc version); :func:`load_agent` reads them."""
        from . import __version__

        meta = {"algorithm": self.algorithm, "env_id": self.env_id, "env_options": self.env_options,
                "env_steps": self.env_steps, "train_time_s": self.train_time_s, "seed": self.seed,
                "dcoc_version": __version__}
        self.model.save(path)
        self.normalizer.save(f"{path}.vecnormalize.pkl")
        tmp = Path(f"{path}.json.tmp")
        tmp.write_text(json.dumps(meta, indent=1))
        os.replace(tmp, f"{path}.json")


def load_agent(path: str) -> TrainedAgent:
    """The agent that :meth:`TrainedAgent.save` wrote at ``path``, acting on the environment it was trained on."""
    from .envs import make_env

    meta_path = Path(f"{path}.json")
    if not meta_path.exists():
        raise FileNotFoundError(f"{meta_path} does not exist: save the agent with TrainedAgent.save({path!r})")
    meta = json.loads(meta_path.read_text())
    env = make_env(meta["env_id"], **meta["env_options"])
    normalizer = VecNormalize.load(f"{path}.vecnormalize.pkl", DummyVecEnv([lambda: env]))
    normalizer.training = False
    model = getattr(sb3, meta["algorithm"]).load(path, device="cpu")
    return TrainedAgent(model=model, normalizer=normalizer, problem=env.problem, algorithm=meta["algorithm"],
                        env_id=meta["env_id"], env_options=meta["env_options"], env_steps=meta["env_steps"],
                        train_time_s=meta["train_time_s"], seed=meta["seed"])


class _Progress(BaseCallback):
    def __init__(self, pbar):
        super().__init__()
        self.pbar = pbar

    def _on_step(self) -> bool:
        self.pbar.update(self.training_env.num_envs)
        return True


def train_agent(env_id: str, algorithm: str = "PPO", *, steps: int, seed: int = 0, train_max_steps: int = 2000,
                threads: int = 1, progress: bool = False, env_options: dict | None = None,
                **hyperparameters) -> TrainedAgent:
    """Train ``algorithm`` ("PPO" or "DQN", stable-baselines3's defaults unless ``hyperparameters`` say otherwise)
    for ``steps`` environment steps on the registered environment ``env_id`` (a Discrete action space; its builder's
    ``env_options``), its episodes truncated at ``train_max_steps``. PyTorch runs on ``threads`` threads while it
    trains (1: these small networks train faster on one core than on two that the environment shares). Seeded: the
    same call gives the same agent on the same machine and versions."""
    import torch

    from .envs import make_env

    check_choice(algorithm, "algorithm", ALGORITHMS)
    steps = check_int(steps, "steps", low=1)
    seed = check_int(seed, "seed", low=0)
    cap = check_int(train_max_steps, "train_max_steps", low=1)
    threads = check_int(threads, "threads", low=1)
    options = dict(env_options or {})
    venv = DummyVecEnv([lambda: make_env(env_id, max_steps=cap, **options)])
    env = venv.envs[0]
    if not isinstance(env.action_space, gym.spaces.Discrete):
        raise ValueError(f"{env_id} has a Box action space; train_agent takes the Discrete ones (finite U)")
    venv.seed(seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=False)
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        model = getattr(sb3, algorithm)("MlpPolicy", venv, seed=seed, verbose=0, device="cpu", **hyperparameters)
        start = time.perf_counter()
        with bar(steps, enabled=progress, desc=f"{algorithm} on {env_id}", unit="step") as pbar:
            model.learn(total_timesteps=steps, callback=_Progress(pbar))
        elapsed = time.perf_counter() - start
    finally:
        torch.set_num_threads(before)
    venv.training = False
    return TrainedAgent(model=model, normalizer=venv, problem=env.problem, algorithm=algorithm, env_id=env_id,
                        env_options=options, env_steps=int(model.num_timesteps), train_time_s=elapsed, seed=seed)
