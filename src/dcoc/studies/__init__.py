"""The case studies of the dissertation, each a model + solver settings + the dissertation's numbers."""

# importing the modules registers the studies
from . import (  # noqa: F401
    acc_dp, acc_smpc, attitude_linear, attitude_rw, driving_adp, driving_dp, driving_hybrid_smpc, driving_smpc,
    geo_mpc, geo_ns, glider, intro, leo1, leo2, lq_orbit, pendulum, rl_baseline, rocket_attitude, smpc_tree, vdp2,
    vdp_adp, vdp_dp, vdp_linear)
from ._base import REGISTRY, Study, run_study

__all__ = ["REGISTRY", "Study", "run_study"]
