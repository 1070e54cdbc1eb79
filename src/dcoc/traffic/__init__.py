"""Traffic in Eclipse SUMO (through libsumo) around an ego car, and the calibration of the driving model of Section
4.5 from it. Needs the ``traffic`` extra (``eclipse-sumo``, ``libsumo``)."""

from .calibration import ExploringPolicy, TrafficLog, calibrate, calibrate_from_sumo, collect
from .closed_loop import SumoEpisodes, sumo_closed_loop
from .lead_speed import ACC_TRAFFIC, calibrate_lead_speed, chain_from_counts, collect_lead_speeds, lead_speed_counts
from .road import build_road
from .scenes import TRANSITIONS, Scene, classify_transition, closest_ahead
from .simulation import TrafficSettings, TrafficSimulation

__all__ = ["ExploringPolicy", "TrafficLog", "calibrate", "calibrate_from_sumo", "collect", "build_road",
           "SumoEpisodes", "sumo_closed_loop", "ACC_TRAFFIC", "calibrate_lead_speed", "chain_from_counts",
           "collect_lead_speeds", "lead_speed_counts",
           "TRANSITIONS", "Scene", "classify_transition", "closest_ahead", "TrafficSettings", "TrafficSimulation"]
