"""Tree-based stochastic MPC (Chapter 5): scenario trees (Algorithm 5.1), the tree MILP (5.27) and LP (5.41), and
the SMPC loop (Algorithm 5.2)."""

from .controller import SMPCController, StepRecord
from .programs import TreeProgram, build_tree_program
from .tree import ScenarioTree, TreeCache, build_tree

__all__ = ["ScenarioTree", "build_tree", "TreeCache", "build_tree_program", "TreeProgram", "SMPCController",
           "StepRecord"]
