"""Grid dynamic programming: value iteration (Section 2.3), stochastic value iteration (Section 4.4), base-trajectory
VI (Section 2.5), the backward layer pass and time-indexed backward induction, all on one engine
(:mod:`dcoc.dp.engine`), and approximate DP on training sets (Algorithms 2.1 and 4.1, :mod:`dcoc.dp.adp`), one
gain rule (:class:`GainRule`) and frozen settings (:mod:`dcoc.dp.settings`)."""

from .adp import ADPResult, adp_value_iteration, stochastic_training_set, training_set
from .analysis import adp_fixed_point, adp_gain_limit, adp_greedy_operator, greedy_operator, jacobi_gain_limit
from .backward import backward_induction
from .base_trajectory import base_trajectory_vi
from .gain import GainRule
from .layered import layered_value_iteration
from .result import GridResult, StochasticVIResult, TimeIndexedResult, TimeLayeredStochasticResult, VIResult
from .settings import ADPSettings, BaseTrajectorySettings, LayeredSettings, RunOptions, StochasticVISettings, VISettings
from .stochastic import stochastic_value_iteration
from .stochastic_backward import stochastic_backward_induction
from .value_iteration import value_iteration

__all__ = ["value_iteration", "VIResult", "backward_induction", "TimeIndexedResult", "jacobi_gain_limit",
           "adp_gain_limit", "adp_greedy_operator", "adp_fixed_point", "greedy_operator", "stochastic_value_iteration",
           "StochasticVIResult", "base_trajectory_vi", "layered_value_iteration", "stochastic_backward_induction",
           "TimeLayeredStochasticResult", "GridResult", "GainRule", "VISettings", "StochasticVISettings",
           "BaseTrajectorySettings", "LayeredSettings", "RunOptions", "adp_value_iteration", "ADPResult",
           "ADPSettings", "training_set", "stochastic_training_set"]
