"""dcoc: drift counteraction optimal control.

Maximize the time, or the total yield, before a system first leaves a set G (Jaeger's dissertation, eq. (2.3)).
"""

from ._version import __version__
from .dp import backward_induction, value_iteration
from .grid import Grid, gd, lhs
from .interpolation import ValueFunction
from .io import read_solution, save_solution
from .policy import GreedyPolicy, load_solution
from .problem import Problem
from .sets import Box, BoxControls, FiniteControls, Polytope, Predicate, control_product
from .simulation import delta_v_dis, exit_time, simulate

__all__ = [
    "__version__", "Problem", "Box", "Polytope", "Predicate", "FiniteControls", "BoxControls", "control_product",
    "Grid", "gd", "lhs", "ValueFunction", "value_iteration", "backward_induction", "GreedyPolicy", "simulate",
    "exit_time", "delta_v_dis", "save_solution", "read_solution", "load_solution",
]
