"""Calibration of the driving model from SUMO traffic, Section 4.5.4: the ego is driven by an exploring policy
over U = A x {keep, change lane}, every step's scene is logged, and the events are counted: theta given the binned
time gaps and the lane-change command, the speed pair's transition given theta, and the new gaps after theta
(:class:`dcoc.models.driving.DrivingCalibration` turns the counts into P_theta, P_W, init_c, init_o).

Observed speeds are binned to V by nearest neighbour (4.55); the time gaps T_g = s / v_m onto T the same way. The
counts depend only on the seed and the settings, so ``dcoc calibrate-traffic --seed S --steps N`` regenerates the
shipped file bit for bit (the same SUMO version, which ``source`` records).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..models.driving import (ACCELERATIONS, GAPS, N_THETA, SPEEDS, DrivingCalibration, nn_index,
                              speed_pair_index)
from ..progress import bar as progress_bar
from ..validation import check_int
from .scenes import Scene, classify_transition
from .simulation import TrafficSettings, TrafficSimulation

__all__ = ["ExploringPolicy", "TrafficLog", "collect", "calibrate", "calibrate_from_sumo"]

_FIELDS = ("episode", "lane", "s_c", "s_o", "v_m", "v_c", "v_o", "id_c", "id_o", "a", "l")


@dataclass
class ExploringPolicy:
    """An exploring ego driver: it holds an acceleration for a random number of steps (a new one from A with
    probability ``switch`` each step), keeps v_m in [v_low, v_high], brakes when T_g,c < ``brake_gap`` and asks for a
    lane change with probability ``lane_change`` (at most one every ``min_lane_gap`` steps), so that it visits every
    (T_g,c, T_g,o, l) cell of T x T x {0, 1}."""

    seed: int = 0
    switch: float = 0.3
    lane_change: float = 0.08
    min_lane_gap: int = 2
    brake_gap: float = 0.6
    v_low: float = float(SPEEDS[0])
    v_high: float = float(SPEEDS[-1])

    def __post_init__(self):
        self.rng = np.random.default_rng(check_int(self.seed, "seed", 0))
        self.a, self.since = 0.0, 10**9

    def __call__(self, scene: Scene) -> tuple[float, int]:
        rng = self.rng
        if rng.random() < self.switch:
            self.a = float(rng.choice(ACCELERATIONS))
        a = self.a
        if scene.s_c / scene.v_m < self.brake_gap:
            a = ACCELERATIONS[0]
        v1 = scene.v_m + a
        if v1 < self.v_low - 1e-6 or v1 > self.v_high + 1e-6:
            a = 0.0 if self.v_low - 1e-6 <= scene.v_m <= self.v_high + 1e-6 else float(np.sign(self.v_low - v1)) * 2.5
        l = int(self.since >= self.min_lane_gap and rng.random() < self.lane_change)
        self.since = 0 if l else self.since + 1
        return float(a), l


@dataclass
class TrafficLog:
    """One row per step: episode, the scene (lane, s_c, s_o, v_m, v_c, v_o, id_c, id_o) and the command (a, l)
    applied after it."""

    data: dict

    def __len__(self) -> int:
        return len(self.data["episode"])

    def transitions(self):
        """Index pairs (t, t + 1) inside one episode."""
        e = self.data["episode"]
        t = np.flatnonzero(e[:-1] == e[1:])
        return t, t + 1


def collect(steps: int, seed: int = 0, settings: TrafficSettings | None = None, episode_steps: int = 2000,
            policy: ExploringPolicy | None = None, progress: bool = False) -> TrafficLog:
    """Drive ``steps`` steps of SUMO traffic (episodes of ``episode_steps``, seeds seed, seed + 1, ...)."""
    rows = {k: [] for k in _FIELDS}
    for episode, scene, (a, l), _ in drive(steps, seed, settings or TrafficSettings(),
                                           policy or ExploringPolicy(seed=seed), episode_steps, progress):
        for k, v in zip(_FIELDS, (episode, scene.lane, scene.s_c, scene.s_o, scene.v_m, scene.v_c, scene.v_o,
                                  scene.id_c, scene.id_o, a, l)):
            rows[k].append(v)
    return TrafficLog({k: np.asarray(v) for k, v in rows.items()})


def drive(steps: int, seed: int, settings: TrafficSettings, driver, episode_steps: int = 2000,
          progress: bool = False, desc: str = "SUMO traffic"):
    """Drive the ego by ``driver(scene) -> (a, l)`` for ``steps`` steps of SUMO traffic, in episodes of
    ``episode_steps`` (seeds seed, seed + 1, ...; an episode also ends near the road's end); yields
    (episode, scene, (a, l), next scene) for every step."""
    steps = check_int(steps, "steps", 1)
    episode_steps = check_int(episode_steps, "episode_steps", 2)
    done, episode = 0, 0
    with (TrafficSimulation(settings) as sim,
          progress_bar(steps, enabled=progress, desc=desc, unit="step") as bar):
        while done < steps:
            scene = sim.reset(seed=seed + episode)
            for _ in range(min(episode_steps, steps - done)):
                u = driver(scene)
                nxt = sim.step(*u)
                yield episode, scene, u, nxt
                scene = nxt
                done += 1
                bar.update(1)
                if sim.near_road_end:
                    break
            episode += 1


def calibrate(log: TrafficLog, source: dict | None = None) -> DrivingCalibration:
    """Count the events of ``log`` (Section 4.5.4)."""
    d = log.data
    t0, t1 = log.transitions()
    scenes = [Scene(*(d[k][t] for k in _FIELDS[1:9])) for t in range(len(log))]
    theta = np.array([classify_transition(scenes[a], scenes[b]) for a, b in zip(t0, t1)], dtype=np.int64)
    i = nn_index(d["s_c"][t0] / d["v_m"][t0], GAPS)
    j = nn_index(d["s_o"][t0] / d["v_m"][t0], GAPS)
    l = d["l"][t0].astype(np.int64)
    nT, nW = len(GAPS), len(SPEEDS) ** 2
    theta_counts = np.zeros((nT, nT, 2, N_THETA))
    np.add.at(theta_counts, (i, j, l, theta - 1), 1)
    w0 = speed_pair_index(d["v_c"][t0], d["v_o"][t0])
    w1 = speed_pair_index(d["v_c"][t1], d["v_o"][t1])
    w_counts = np.zeros((N_THETA, nW, nW))
    np.add.at(w_counts, (theta - 1, w0, w1), 1)
    sums = {}
    for key, modes in (("c", (3, 4, 7)), ("o", (2, 3, 5))):
        k = np.isin(theta, modes)
        total, count = np.zeros((nT, nT, N_THETA)), np.zeros((nT, nT, N_THETA))
        np.add.at(total, (i[k], j[k], theta[k] - 1), d[f"s_{key}"][t1][k])
        np.add.at(count, (i[k], j[k], theta[k] - 1), 1)
        sums[key] = (total, count)
    return DrivingCalibration(theta_counts, w_counts, sums["c"][0], sums["c"][1], sums["o"][0], sums["o"][1],
                              source=dict(source or {}))


def calibrate_from_sumo(steps: int = 200_000, seed: int = 0, settings: TrafficSettings | None = None,
                        episode_steps: int = 2000, progress: bool = False) -> DrivingCalibration:
    """Collect and count; ``source`` records the command, the settings and SUMO's version."""
    from importlib.metadata import version

    settings = settings or TrafficSettings()
    log = collect(steps, seed, settings, episode_steps, progress=progress)
    src = {"command": f"dcoc calibrate-traffic --seed {seed} --steps {steps} --episode-steps {episode_steps}",
           "seed": int(seed), "steps": int(steps), "episode_steps": int(episode_steps),
           "sumo_version": version("eclipse-sumo"), "policy": asdict(ExploringPolicy(seed=seed)),
           "settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(settings).items()}}
    return calibrate(log, src)
