"""Grid dynamic programming: value iteration (Section 2.3) and time-indexed backward induction."""

from .backward import TimeIndexedResult, backward_induction
from .result import VIResult
from .value_iteration import value_iteration

__all__ = ["value_iteration", "VIResult", "backward_induction", "TimeIndexedResult"]
