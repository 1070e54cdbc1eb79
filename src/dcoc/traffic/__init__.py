"""Traffic in Eclipse SUMO (through libsumo) around an ego car, and the calibration of the driving model of Section
4.5 from it. Needs the ``traffic`` extra (``eclipse-sumo``, ``libsumo``)."""

from .calibration import ExploringPolicy, TrafficLog, calibrate, calibrate_from_sumo, collect
from .closed_loop import SumoEpisodes, sumo_closed_loop
from .road import build_road
from .scenes import TRANSITIONS, Scene, classify_transition, closest_ahead
from .simulation import TrafficSettings, TrafficSimulation

__all__ = ["ExploringPolicy", "TrafficLog", "calibrate", "calibrate_from_sumo", "collect", "build_road",
           "SumoEpisodes", "sumo_closed_loop",
           "TRANSITIONS", "Scene", "classify_transition", "closest_ahead", "TrafficSettings", "TrafficSimulation"]
