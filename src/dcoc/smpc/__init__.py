"""Tree-based stochastic MPC (Chapter 5): scenario trees (Algorithm 5.1), the tree MILP (5.27) and LP (5.41), the
SMPC loop (Algorithm 5.2), and the driving SMPC of Section 5.5.3 (Algorithms 5.3 and 5.4)."""

from .controller import SMPCController, StepRecord, TreeControllerLoop
from .driving import HybridLaneSMPC, LaneChangeSMPC
from .programs import TemplateCache, TreeProgram, TreeProgramTemplate, build_tree_program, solve_from_zero
from .tree import ScenarioTree, TreeCache, build_tree

__all__ = ["ScenarioTree", "build_tree", "TreeCache", "build_tree_program", "TreeProgram", "TreeProgramTemplate",
           "TemplateCache", "solve_from_zero", "SMPCController",
           "StepRecord", "TreeControllerLoop", "LaneChangeSMPC", "HybridLaneSMPC"]
