"""Model predictive control: the LP-based MPC of Algorithm 3.3, the LQ MPC with a previewed disturbance of Section
6.4.3, and a quadratic-cost MPC baseline with do-mpc (imported on first use)."""

from .lp_mpc import LPMPCController, MPCResult, lp_mpc
from .lq_preview import LQPreviewMPC
from .quadratic import QuadraticMPCController

__all__ = ["lp_mpc", "LPMPCController", "MPCResult", "LQPreviewMPC", "QuadraticMPCController"]
