"""LQ control with a previewed disturbance (Chapter 6): problem (6.1)-(6.2), the closed-form solution of
Section 6.2, numerical TPBVP references and the error bound of Theorem 6.1."""

from .error_bound import average_error, error_bound, error_bound_log10, max_second_derivative
from .preview import LQPreviewResult, PreviewMatrices, initial_costate, preview_matrices, solve_lq_preview
from .problem import LQProblem, disturbance_samples, time_grid
from .tpbvp import solve_tpbvp_numeric

__all__ = ["LQProblem", "LQPreviewResult", "PreviewMatrices", "preview_matrices", "solve_lq_preview",
           "initial_costate", "solve_tpbvp_numeric", "error_bound", "error_bound_log10", "max_second_derivative",
           "average_error", "disturbance_samples", "time_grid"]
