"""Open-loop DCOC by mathematical programming (Chapter 3): linear models, MILP/LP programs, HiGHS, Algorithms
3.1 and 3.2; nonlinear models, their linearization and NLP (3.17) / MINLP (3.16) by CasADi (IPOPT, Bonmin)."""

from .linear_model import LinearDCOC
from .nonlinear import nlp_iter, solve_nonlinear
from .nonlinear_model import NonlinearDCOC, linearize
from .open_loop import OpenLoopResult, lp_iter, milp_iter, solve_direct, zero_control_exit_time
from .programs import Program, build_program
from .solver import HighsSolver, SolveOutcome

__all__ = ["LinearDCOC", "Program", "build_program", "HighsSolver", "SolveOutcome", "OpenLoopResult",
           "solve_direct", "lp_iter", "milp_iter", "zero_control_exit_time", "NonlinearDCOC", "linearize",
           "solve_nonlinear", "nlp_iter"]
