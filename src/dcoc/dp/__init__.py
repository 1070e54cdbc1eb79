"""Grid dynamic programming: value iteration (Section 2.3) and time-indexed backward induction."""

from .analysis import greedy_operator, jacobi_gain_limit
from .backward import TimeIndexedResult, backward_induction
from .result import VIResult
from .value_iteration import value_iteration

__all__ = ["value_iteration", "VIResult", "backward_induction", "TimeIndexedResult", "jacobi_gain_limit",
           "greedy_operator"]
