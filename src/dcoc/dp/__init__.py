"""Grid dynamic programming: value iteration (Section 2.3), stochastic value iteration (Section 4.4) and
time-indexed backward induction."""

from .analysis import greedy_operator, jacobi_gain_limit
from .base_trajectory import base_trajectory_vi
from .backward import TimeIndexedResult, backward_induction
from .result import VIResult
from .stochastic import StochasticVIResult, stochastic_value_iteration
from .value_iteration import value_iteration

__all__ = ["value_iteration", "VIResult", "backward_induction", "TimeIndexedResult", "jacobi_gain_limit",
           "greedy_operator", "stochastic_value_iteration", "StochasticVIResult", "base_trajectory_vi"]
