"""The case studies of the dissertation, each a model + solver settings + the dissertation's numbers."""

from . import acc_dp, attitude_linear, glider, intro, leo1, pendulum, vdp_dp, vdp_linear  # noqa: F401  (registers the studies)
from ._base import REGISTRY, Study, run_study

__all__ = ["REGISTRY", "Study", "run_study"]
