"""Open-loop DCOC by mathematical programming (Chapter 3): linear models, MILP/LP programs, HiGHS, Algorithms
3.1 and 3.2."""

from .linear_model import LinearDCOC
from .open_loop import OpenLoopResult, lp_iter, milp_iter, solve_direct, zero_control_exit_time
from .programs import Program, build_program
from .solver import HighsSolver, SolveOutcome

__all__ = ["LinearDCOC", "Program", "build_program", "HighsSolver", "SolveOutcome", "OpenLoopResult",
           "solve_direct", "lp_iter", "milp_iter", "zero_control_exit_time"]
