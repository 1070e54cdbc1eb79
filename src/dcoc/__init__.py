"""dcoc: drift counteraction optimal control.

Maximize the time, or the total yield, before a system first leaves a set G (Jaeger's dissertation, eq. (2.3)).
"""

from ._version import __version__
from .disturbances import MarkovChain, ModeModel, StateDependentChain, nearest_neighbor
from .closed_loop import FunctionPlant, Trajectory, run_closed_loop
from .dp import (BaseTrajectorySettings, RunOptions, StochasticVISettings, VISettings, backward_induction,
                 stochastic_value_iteration, value_iteration)
from .dp.result import GridResult, StochasticVIResult, TimeIndexedResult, VIResult
from .grid import Grid, gd, lhs
from .interpolation import ValueFunction
from .io import SolutionFileError, read_solution, save_solution
from .policy import GreedyPolicy, StochasticGreedyPolicy, load_solution
from .problem import Problem, StochasticProblem
from .sets import Box, BoxControls, FiniteControls, Polytope, Predicate, control_product
from .montecarlo import MonteCarloResult, monte_carlo
from .simulation import delta_v_dis, exit_time, simulate
from .result import SolveResult, Status

__all__ = [
    "__version__", "Problem", "StochasticProblem", "MarkovChain", "stochastic_value_iteration", "Box", "Polytope",
    "Predicate", "FiniteControls", "BoxControls", "control_product",
    "Grid", "gd", "lhs", "ValueFunction", "value_iteration", "backward_induction", "GreedyPolicy", "simulate",
    "exit_time", "delta_v_dis", "save_solution", "read_solution", "load_solution", "StateDependentChain",
    "ModeModel", "nearest_neighbor", "monte_carlo", "MonteCarloResult", "StochasticGreedyPolicy", "SolveResult",
    "Status", "Trajectory", "FunctionPlant", "run_closed_loop", "VISettings", "StochasticVISettings",
    "BaseTrajectorySettings", "RunOptions", "SolutionFileError", "GridResult", "VIResult", "StochasticVIResult",
    "TimeIndexedResult",
]
