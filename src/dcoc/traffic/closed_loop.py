"""A driving controller in SUMO traffic: the ego car is commanded through libsumo by any controller of the
controller protocol (``u = controller(x (N, n), t (N,), w (N,))``, e.g. the greedy policy (4.61) of a stochastic
VI), with the state x = [s_c, s_o, v_m, L] and the disturbance index of the binned speeds [v_c, v_o] observed in
SUMO, L following (4.65). An episode ends at the first exit from G (4.66) (the first T_g,c < 0.5 s, or a speed or
lane-change limit broken) or at ``max_steps`` (censored). The gap between this mean exit time and the Markov
model's Monte Carlo is the model error, measured."""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import asdict, dataclass

import numpy as np

from ..checkpoint_files import check_checkpoint_args, read_state_file, restore_controller, write_state_file
from ..models.driving import L_MAX, speed_pair_index
from ..montecarlo import normal_interval95
from ..parallel import current_executor
from ..parallel.executor import task_copy
from ..problem import StochasticProblem
from ..progress import bar as progress_bar
from ..validation import check_int
from .simulation import TrafficSettings, TrafficSimulation

__all__ = ["SumoEpisodes", "sumo_closed_loop"]


@dataclass
class SumoEpisodes:
    """Exit times [s], censored flags, lane changes and mean |a| per episode, the controller's step times; for a
    controller that records its steps (a tree SMPC), the steps per episode that a fallback answered (a MILP cut
    by its time limit, so the episode depends on the machine's speed), else None."""

    exit_times: np.ndarray
    censored: np.ndarray
    lane_changes: np.ndarray
    mean_abs_accel: np.ndarray
    step_times: np.ndarray
    exit_reasons: list
    wall_time: float
    fallbacks: list | None = None

    @property
    def total_fallbacks(self) -> int | None:
        """Fallback steps over all episodes (None where the controller records none, or a checkpoint written
        before they were counted holds some of the episodes)."""
        if self.fallbacks is None or any(f is None for f in self.fallbacks):
            return None
        return int(sum(self.fallbacks))

    @property
    def mean(self) -> float:
        return float(self.exit_times.mean())

    def ci95(self) -> tuple[float, float]:
        return normal_interval95(self.exit_times)

    @property
    def lane_change_period(self) -> float | None:
        """Seconds of driving per lane change (None without any)."""
        n = self.lane_changes.sum()
        return float(self.exit_times.sum() / n) if n else None


class _EpisodeCheckpoint:
    """The finished episodes of a :func:`sumo_closed_loop` call, each written (atomically) as it ends, with the
    controller's declared state; refused by a call of another problem, controller, horizon or traffic."""

    FORMAT = "dcoc-sumo-episodes-1"

    def __init__(self, path, problem, controller, max_steps, L_max, settings):
        self.path, self.controller, self.episodes = path, controller, {}
        traffic = asdict(settings) if settings is not None else "default"
        self.signature = json.loads(json.dumps({"problem": problem.fingerprint(), "controller": type(
            controller).__name__, "max_steps": int(max_steps), "L_max": float(L_max), "traffic": traffic},
            default=str))

    def read(self) -> dict:
        """The episodes kept in the file (none where there is no file), the controller's state restored."""
        import os

        if not os.path.exists(self.path):
            return {}
        meta, _ = read_state_file(self.path, self.FORMAT, self.signature, "SUMO episodes")
        self.episodes = {int(k): v for k, v in meta["episodes"].items()}
        restore_controller(self.path, meta, self.controller)
        return self.episodes

    def add(self, seed: int, result: dict, step_times) -> None:
        self.episodes[seed] = {**result, "steps": [float(v) for v in step_times]}
        write_state_file(self.path, self.FORMAT, self.signature, self.controller,
                         {"episodes": {str(k): v for k, v in self.episodes.items()}})

    def results(self, seeds) -> tuple[dict, list]:
        """The episodes of ``seeds`` as :func:`_episodes` returns them: results by name and the step times."""
        rows = [self.episodes[int(s)] for s in seeds]
        return ({k: [r.get(k) for r in rows] for k in _KEYS}, [v for r in rows for v in r["steps"]])


_KEYS = ("t", "c", "lc", "a", "why", "fb")  # an episode's results; "fb": its fallback steps (None: not counted)


def _reason(x: np.ndarray) -> str:
    if x[0] < 0.5 * x[2]:
        return "T_g,c < 0.5 s"
    if len(x) > 3 and x[3] < 0:
        return "lane-change limit"
    return "speed limit"


def _worker_episodes(seeds, *, controller, **common):
    """:func:`_episodes` on a worker, with the task's own controller (:func:`dcoc.parallel.executor.task_copy`)."""
    return _episodes(seeds, controller=task_copy(controller), **common)


def _episodes(seeds, *, problem, controller, max_steps, L_max, settings, tick=None, done=None):
    """The episodes of ``seeds`` in one :class:`TrafficSimulation`: their results by name, the controller's step
    times, and the controller if it records its steps (a copy on a Dask worker, merged by the caller).
    ``done(seed, result, step_times)`` is called after each episode (the checkpoint's writer)."""
    lane_limit = problem.n == 4
    reset = getattr(controller, "reset", None)
    records = getattr(controller, "records", None)
    out = {k: [] for k in _KEYS}
    steps = []
    with TrafficSimulation(settings) as sim:
        for seed in seeds:
            if callable(reset):
                reset()
            scene = sim.reset(seed=int(seed))
            n0 = len(records) if isinstance(records, list) else None
            L = float(L_max)
            n_lc, acc, why = 0, [], None
            for t in range(max_steps):
                x = np.array([scene.s_c, scene.s_o, scene.v_m] + ([L] if lane_limit else []))
                if not problem.in_G(x[None])[0]:
                    why = _reason(x)
                    break
                if sim.near_road_end:
                    break
                w = int(speed_pair_index(scene.v_c, scene.v_o))
                c0 = time.perf_counter()
                u = np.asarray(controller(x[None], np.array([t]), np.array([w])), dtype=float).reshape(-1)
                steps.append(time.perf_counter() - c0)
                a, l = float(u[0]), int(round(u[1]))
                L = min(L_max, L + sim.settings.dt) - L_max * l
                n_lc += l
                acc.append(abs(a))
                scene = sim.step(a, l)
            else:
                t = max_steps
            out["t"].append(float(t) * sim.settings.dt)
            out["c"].append(why is None)
            out["lc"].append(n_lc)
            out["a"].append(float(np.mean(acc)) if acc else 0.0)
            out["why"].append(why or "censored")
            out["fb"].append(None if n0 is None else sum(getattr(r, "program", "milp") != "milp" for r in records[n0:]))
            if done is not None:
                done(int(seed), {k: v[-1] for k, v in out.items()}, steps[len(steps) - len(acc):])
            if tick is not None:
                tick.update(1)
    return out, steps, (controller if callable(getattr(controller, "merge", None)) else None)


def sumo_closed_loop(problem: StochasticProblem, controller, *, episodes: int = 10, seed: int = 0,
                     max_steps: int = 3000, L_max: float = L_MAX, settings: TrafficSettings | None = None,
                     progress: bool = False, checkpoint=None, resume: bool = False) -> SumoEpisodes:
    """Run ``controller`` for ``episodes`` seeded SUMO episodes (seeds seed, seed + 1, ...). Inside
    :func:`dcoc.parallel.use_cluster` the episodes go to the workers in batches (each worker runs its own SUMO),
    with the same results: an episode depends only on its seed. ``checkpoint`` (a local run): a .npz file where
    each finished episode is kept (with the controller's ``checkpoint_state()``, e.g. an SMPC's step records);
    with ``resume`` the episodes found there are not run again."""
    if not isinstance(problem, StochasticProblem) or problem.n not in (3, 4):
        raise TypeError("problem must be the driving problem of dcoc.models.driving (a StochasticProblem with "
                        f"x = [s_c, s_o, v_m(, L)]), got {problem!r}")
    episodes = check_int(episodes, "episodes", 1)
    max_steps = check_int(max_steps, "max_steps", 1)
    if not callable(controller):
        raise TypeError("controller must be callable as controller(x, t, w)")
    common = dict(problem=problem, controller=controller, max_steps=max_steps, L_max=float(L_max), settings=settings)
    seeds = np.arange(seed, seed + episodes)
    executor = current_executor()
    t0 = time.perf_counter()
    check_checkpoint_args(checkpoint, resume)
    if executor.name == "local" or episodes < 2:
        ck = None if checkpoint is None else _EpisodeCheckpoint(checkpoint, problem, controller, max_steps, L_max,
                                                                 settings)
        kept = ck.read() if ck is not None and resume else {}
        left = [int(s) for s in seeds if int(s) not in kept]
        with progress_bar(episodes, enabled=progress, desc="SUMO episodes") as bar:
            bar.update(episodes - len(left))
            part = _episodes(left, tick=bar, done=None if ck is None else ck.add, **common)[:2]
        parts = [part if ck is None else ck.results(seeds)]
    else:  # a few batches per worker, so that long and short episodes even out; each batch starts one SUMO
        if checkpoint is not None:
            warnings.warn(f"sumo_closed_loop on the cluster {executor.name!r}: the episodes are not checkpointed "
                          f"({checkpoint} is not written)", stacklevel=2)
        batches = [b.tolist() for b in np.array_split(seeds, min(episodes, 4 * len(executor.workers)))]
        with progress_bar(len(batches), enabled=progress, desc="SUMO episodes (batches)", unit="batch") as bar:
            done = executor.map(_worker_episodes, batches, tick=bar, **common)
        for *_, copy in done:  # in the order of the episodes, as a local run would have recorded them
            if copy is not None:
                controller.merge(copy)
        parts = [d[:2] for d in done]
    out = {k: [v for part, _ in parts for v in part[k]] for k in _KEYS}
    steps = [v for _, st in parts for v in st]
    fb = None if all(f is None for f in out["fb"]) else out["fb"]
    return SumoEpisodes(np.array(out["t"]), np.array(out["c"]), np.array(out["lc"]), np.array(out["a"]),
                        np.array(steps), out["why"], time.perf_counter() - t0, fb)
