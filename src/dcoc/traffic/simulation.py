"""The traffic around the ego car in SUMO through ``libsumo``: a two-lane straight road, ``n_cars`` cars in the
ego's vicinity at the desired speeds V of Section 4.5.4, SUMO's own car-following (Krauss) and lane-change
(LC2013) models, a step of Delta t = 1 s, seeded.

The ego is commanded through libsumo: its speed is set to v + Delta t a (speed mode 0: no SUMO safety override, so
the ego moves as (4.51) says) and a lane change l = 1 is carried out within the step (lane-change mode 0: no lane
changes of its own, and a requested one is not refused for the other cars' sake), as the model assumes ("a lane
change, initiated at time instant t, is always considered to be completed at t + 1"); a change into a car alongside
gives s_c < 0 and so leaves G, in SUMO as in the model. Measured with "avoid immediate collisions" (mode 256)
instead: SUMO refused about half of an exploring driver's requests, even with T_g,o >= 2 s. The cars keep
to the ego's vicinity: a car more than ``behind`` metres behind the ego or ``ahead`` metres ahead of it (outside
the 90 m of detection) is taken off and put back at the far end of the window, with a new desired speed drawn from
V and a new identity (a new car for the transitions theta).

libsumo runs one simulation per process; a :class:`TrafficSimulation` is a context manager that closes it.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..validation import check_int, check_number
from .road import EDGE, build_road
from .scenes import Scene, closest_ahead

__all__ = ["TrafficSettings", "TrafficSimulation", "SPEEDS_KMH"]

SPEEDS_KMH = (62.0, 71.0, 80.0, 89.0, 98.0)
_open = [None]


@dataclass(frozen=True)
class TrafficSettings:
    """Settings of the SUMO traffic, field by field.

    speeds : the desired speeds V of the other cars [m/s] (Section 4.5.4: 62, 71, 80, 89, 98 km/h).
    n_cars : cars around the ego (15).
    car_length : every car's length d [m] (6).
    dt : the step [s] (1).
    ahead, behind : the window kept around the ego's front [m]; cars leaving it are put back at its other end.
    s_max : detection range [m] (90).
    road_length : length of the straight road [m]; an episode ends before the ego reaches its end.
    sigma : Krauss driver imperfection of the other cars (SUMO's default 0.5).
    min_spacing : the smallest distance between two cars placed in one lane [m].
    """

    speeds: tuple = tuple(v / 3.6 for v in SPEEDS_KMH)
    n_cars: int = 15
    car_length: float = 6.0
    dt: float = 1.0
    ahead: float = 250.0
    behind: float = 150.0
    s_max: float = 90.0
    road_length: float = 100_000.0
    sigma: float = 0.5
    min_spacing: float = 20.0

    def __post_init__(self):
        check_int(self.n_cars, "n_cars", 1)
        for name in ("car_length", "dt", "ahead", "behind", "s_max", "road_length", "min_spacing"):
            check_number(getattr(self, name), name, 0.0, low_inclusive=False)
        check_number(self.sigma, "sigma", 0.0)
        if self.ahead <= self.s_max:
            raise ValueError(f"ahead ({self.ahead}) must exceed s_max ({self.s_max}) so that cars are put back "
                             "outside the range of detection")
        if len(self.speeds) < 1 or min(self.speeds) <= 0:
            raise ValueError(f"speeds must be positive speeds in m/s, got {self.speeds!r}")


@dataclass
class _Car:
    sumo_id: str
    identity: int


class TrafficSimulation:
    """One SUMO simulation; ``reset(seed)`` starts an episode, ``scene()`` observes, ``step(a, l)`` advances.

    >>> with TrafficSimulation() as sim:            # doctest: +SKIP
    ...     scene = sim.reset(seed=0)
    ...     scene = sim.step(0.0, 0)
    """

    ego = "ego"

    def __init__(self, settings: TrafficSettings | None = None, folder=None):
        if settings is not None and not isinstance(settings, TrafficSettings):
            raise TypeError(f"settings must be a TrafficSettings or None, got {type(settings).__name__}")
        self.settings = settings or TrafficSettings()
        self._tmp = None if folder is not None else tempfile.TemporaryDirectory(prefix="dcoc-sumo-")
        self.folder = Path(folder if folder is not None else self._tmp.name)
        self.net = build_road(self.folder, self.settings.road_length)
        self._traci, self.cars, self.time, self._next_id = None, [], 0, 0
        self.rng = np.random.default_rng(0)

    # -- life cycle ---------------------------------------------------------------------------------------------
    def _start(self, seed: int) -> None:
        try:
            import libsumo
        except ImportError as exc:  # pragma: no cover
            raise ImportError("the traffic simulation needs libsumo: pip install 'dcoc[traffic]'") from exc
        args = ["sumo", "-n", str(self.net), "--step-length", f"{self.settings.dt:g}", "--seed", str(int(seed)),
                "--no-step-log", "true", "--no-warnings", "true", "--collision.action", "none",
                "--default.speeddev", "0", "--time-to-teleport", "-1"]
        if _open[0] is not None and _open[0] is not self:
            raise RuntimeError("libsumo runs one simulation per process: close the other TrafficSimulation first")
        if self._traci is None:
            libsumo.start(args)
        else:
            libsumo.load(args[1:])
        self._traci, _open[0] = libsumo, self
        t = libsumo
        t.route.add("straight", [EDGE])
        t.vehicletype.copy("DEFAULT_VEHTYPE", "car")
        t.vehicletype.setLength("car", self.settings.car_length)
        t.vehicletype.setImperfection("car", self.settings.sigma)
        t.vehicletype.copy("car", "egotype")

    def close(self) -> None:
        if self._traci is not None:
            self._traci.close()
            self._traci = None
        if _open[0] is self:
            _open[0] = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- episodes -----------------------------------------------------------------------------------------------
    def reset(self, seed: int = 0, ego_speed: float | None = None, ego_lane: int | None = None,
              warmup: int = 30) -> Scene:
        """Start an episode: the ego at 500 m, the cars placed at random in the window (at least ``min_spacing``
        apart in a lane) at their desired speeds, then ``warmup`` steps with the ego at constant speed."""
        seed = check_int(seed, "seed", 0)
        s = self.settings
        self._start(seed)
        self.rng = np.random.default_rng(seed)
        t, rng = self._traci, self.rng
        v0 = float(s.speeds[len(s.speeds) // 2]) if ego_speed is None else float(ego_speed)
        lane0 = int(rng.integers(2)) if ego_lane is None else int(ego_lane)
        start = 500.0 + s.behind
        t.vehicle.add(self.ego, "straight", typeID="egotype", depart="now", departLane=str(lane0),
                      departPos=f"{start:.3f}", departSpeed=f"{v0:.6f}")
        t.vehicle.setSpeedMode(self.ego, 0)
        t.vehicle.setLaneChangeMode(self.ego, 0)
        t.vehicle.setMaxSpeed(self.ego, 60.0)
        t.vehicle.setSpeed(self.ego, v0)
        self.cars, self.time, self._next_id = [], 0, 0
        slots = self._free_slots(start - s.behind + 10.0, start + s.ahead - 10.0, s.n_cars, occupied={lane0: [start]})
        for pos, lane in slots:
            self._insert(pos, lane)
        for _ in range(int(warmup)):
            t.vehicle.setSpeed(self.ego, v0)
            self._advance()
        return self.scene()

    def _free_slots(self, lo, hi, count, occupied):
        s, rng = self.settings, self.rng
        occupied = {k: list(v) for k, v in occupied.items()}
        out = []
        for _ in range(50 * count):
            if len(out) == count:
                break
            pos, lane = float(rng.uniform(lo, hi)), int(rng.integers(2))
            if all(abs(pos - q) >= s.min_spacing for q in occupied.get(lane, [])):
                occupied.setdefault(lane, []).append(pos)
                out.append((pos, lane))
        return out

    def _new_identity(self) -> int:
        self._next_id += 1
        return self._next_id

    def _insert(self, pos: float, lane: int) -> None:
        t = self._traci
        identity = self._new_identity()
        car = _Car(f"car{identity}", identity)
        v = float(self.rng.choice(self.settings.speeds))
        t.vehicle.add(car.sumo_id, "straight", typeID="car", depart="now", departLane=str(lane),
                      departPos=f"{pos:.3f}", departSpeed="max")
        t.vehicle.setMaxSpeed(car.sumo_id, v)
        self.cars.append(car)

    def _advance(self) -> None:
        self._traci.simulationStep()
        self.time += 1
        self._recycle()

    def _recycle(self) -> None:
        """Cars outside [ego - behind, ego + ahead] go to the far end with a new speed and identity."""
        s, t = self.settings, self._traci
        ego = t.vehicle.getLanePosition(self.ego)
        for car in list(self.cars):
            pos = t.vehicle.getLanePosition(car.sumo_id)
            if pos < -1e6 or ego - s.behind <= pos <= ego + s.ahead:  # not inserted yet, or in the window
                continue
            lo, hi = (ego + s.ahead - 60.0, ego + s.ahead) if pos < ego else (ego - s.behind, ego - s.behind + 60.0)
            occupied = {}
            for other in self.cars:
                if other is not car:
                    occupied.setdefault(t.vehicle.getLaneIndex(other.sumo_id), []).append(
                        t.vehicle.getLanePosition(other.sumo_id))
            slot = self._free_slots(lo, hi, 1, occupied)
            if not slot:
                continue
            self._replace(car, *slot[0])

    def _replace(self, car: _Car, pos: float, lane: int) -> None:
        """Take ``car`` off the road and insert a new car (new SUMO id, identity and desired speed)."""
        self._traci.vehicle.remove(car.sumo_id)
        self.cars.remove(car)
        self._insert(pos, lane)

    # -- observing and driving ----------------------------------------------------------------------------------
    def scene(self) -> Scene:
        """The scene of Section 4.5.1 now (gaps capped at s_max, raw speeds)."""
        t, s = self._traci, self.settings
        if t is None:
            raise RuntimeError("the simulation is not running: call reset() first")
        pos = [t.vehicle.getLanePosition(c.sumo_id) for c in self.cars]
        cars = [(c, p) for c, p in zip(self.cars, pos) if p > -1e6]  # cars not yet inserted have no position
        front = np.array([p for _, p in cars])
        lane = np.array([t.vehicle.getLaneIndex(c.sumo_id) for c, _ in cars])
        speed = np.array([t.vehicle.getSpeed(c.sumo_id) for c, _ in cars])
        identity = np.array([c.identity for c, _ in cars])
        return closest_ahead(t.vehicle.getLanePosition(self.ego), t.vehicle.getLaneIndex(self.ego),
                             t.vehicle.getSpeed(self.ego), front, lane, np.full(len(cars), s.car_length), speed,
                             identity, ego_length=s.car_length, s_max=s.s_max, free_speed=max(s.speeds))

    @property
    def ego_position(self) -> float:
        return float(self._traci.vehicle.getLanePosition(self.ego))

    @property
    def near_road_end(self) -> bool:
        """True when the window ahead of the ego would leave the road within the next 100 steps."""
        return self.ego_position + self.settings.ahead + 100 * 40.0 > self.settings.road_length

    def step(self, a: float, l: int) -> Scene:
        """Apply u = [a, l] for one step: v_{t+1} = v_t + Delta t a, and a lane change when l = 1."""
        t = self._traci
        if t is None:
            raise RuntimeError("the simulation is not running: call reset() first")
        v = t.vehicle.getSpeed(self.ego) + self.settings.dt * float(a)
        t.vehicle.setSpeed(self.ego, max(v, 0.0))
        if int(l) == 1:
            t.vehicle.changeLane(self.ego, 1 - t.vehicle.getLaneIndex(self.ego), 0.5 * self.settings.dt)
        self._advance()
        return self.scene()
