"""Model predictive control: the LP-based MPC of Algorithm 3.3."""

from .lp_mpc import LPMPCController, MPCResult, lp_mpc

__all__ = ["lp_mpc", "LPMPCController", "MPCResult"]
