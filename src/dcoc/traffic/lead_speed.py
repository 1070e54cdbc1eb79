"""The lead-vehicle speed chain of ACC (Sections 4.6.3 and 5.5.2) counted in SUMO traffic.

The dissertation's chain on the 21 speeds W = {26.4, 26.645, ..., 31.3} m/s is "similar to [37], based on
experimental data" and printed nowhere. Here it is counted in the traffic of :mod:`dcoc.traffic.simulation` (the
same road, SUMO's Krauss car following with driver imperfection sigma, 15 cars, Delta t = 1 s): the ego follows the
closest car ahead in its lane, and every step in which that car stays the same gives one transition of its speed,
both speeds binned to the nearest speed of W (4.55).

Reading (recorded in the shipped file's ``source``): the driving study's desired speeds V = {62, ..., 98} km/h lie
below W (98 km/h = 27.2 m/s, W starts at 26.4 m/s), so binned to W almost every observation would fall into its two
lowest speeds. The other cars' desired speeds are therefore five speeds spread over W (``ACC_TRAFFIC``); everything
else is the driving study's traffic. Rows of speeds never observed hold the lead's speed (p = 1 of staying), and
the counts per row are shipped with the matrix.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import numpy as np

from ..models.acc import LEAD_SPEEDS, chain_from_counts
from ..models.driving import nn_index
from .calibration import drive
from .simulation import TrafficSettings

__all__ = ["ACC_TRAFFIC", "FollowingDriver", "collect_lead_speeds", "lead_speed_counts", "calibrate_lead_speed",
           "chain_from_counts"]  # chain_from_counts: from dcoc.models.acc, the rule the model applies

ACC_TRAFFIC = TrafficSettings(speeds=tuple(float(v) for v in np.linspace(LEAD_SPEEDS[0], LEAD_SPEEDS[-1], 5)))


@dataclass(frozen=True)
class FollowingDriver:
    """The ego's driver while the lead is observed: a = k_s (s_c - h v_m) + k_v (v_c - v_m), saturated at
    +-a_max, and no lane change; with no car within s_max it speeds up to ``v_free``."""

    headway_s: float = 1.5
    k_s: float = 0.1
    k_v: float = 0.5
    a_max: float = 2.5
    v_free: float = float(LEAD_SPEEDS[-1])
    s_max: float = 90.0

    def __call__(self, scene) -> tuple[float, int]:
        if scene.id_c < 0 or scene.s_c >= self.s_max:
            a = self.k_v * (self.v_free - scene.v_m)
        else:
            a = self.k_s * (scene.s_c - self.headway_s * scene.v_m) + self.k_v * (scene.v_c - scene.v_m)
        return float(np.clip(a, -self.a_max, self.a_max)), 0


def collect_lead_speeds(steps: int, seed: int = 0, settings: TrafficSettings | None = None,
                        episode_steps: int = 2000, driver: FollowingDriver | None = None,
                        progress: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Speeds (v_t, v_{t+1}) [m/s] of the same car ahead over consecutive steps, from ``steps`` steps of SUMO
    traffic in episodes of ``episode_steps`` (seeds seed, seed + 1, ...)."""
    settings = settings or ACC_TRAFFIC
    driver = driver or FollowingDriver(s_max=settings.s_max)
    before, after = [], []
    for _, scene, _, nxt in drive(steps, seed, settings, driver, episode_steps, progress, "SUMO lead speeds"):
        if scene.id_c >= 0 and nxt.id_c == scene.id_c and scene.s_c < settings.s_max:
            before.append(scene.v_c)
            after.append(nxt.v_c)
    return np.asarray(before, dtype=float), np.asarray(after, dtype=float)


def lead_speed_counts(v0, v1, speeds=LEAD_SPEEDS) -> np.ndarray:
    """Transition counts between the nearest speeds of ``speeds`` (rows: the speed now)."""
    speeds = np.asarray(speeds, dtype=float)
    counts = np.zeros((len(speeds), len(speeds)))
    np.add.at(counts, (nn_index(v0, speeds), nn_index(v1, speeds)), 1)
    return counts


def calibrate_lead_speed(steps: int = 50_000, seed: int = 0, episode_steps: int = 2000,
                         settings: TrafficSettings | None = None, progress: bool = False) -> str:
    """Collect and count; the JSON text of the shipped file (counts, the speeds, and the command, settings and SUMO
    version that regenerate it), deterministic for a seed."""
    from importlib.metadata import version

    settings = settings or ACC_TRAFFIC
    driver = FollowingDriver(s_max=settings.s_max)
    v0, v1 = collect_lead_speeds(steps, seed, settings, episode_steps, driver, progress=progress)
    counts = lead_speed_counts(v0, v1)
    half_bin = 0.5 * (LEAD_SPEEDS[1] - LEAD_SPEEDS[0])
    outside = float(np.mean((v0 < LEAD_SPEEDS[0] - half_bin) | (v0 > LEAD_SPEEDS[-1] + half_bin))) if v0.size else 0.0
    source = {"command": f"dcoc calibrate-traffic --acc-lead --seed {seed} --steps {steps} "
                         f"--episode-steps {episode_steps}",
              "sumo": version("eclipse-sumo"), "settings": asdict(settings), "driver": asdict(driver),
              "observations": int(v0.size), "fraction_outside_W": round(outside, 6),
              "reading": "desired speeds spread over W (the driving study's V lies below W); rows never observed "
                         "keep the speed"}
    return json.dumps({"speeds": LEAD_SPEEDS.tolist(), "counts": counts.astype(int).tolist(), "source": source},
                      indent=1, sort_keys=True)
