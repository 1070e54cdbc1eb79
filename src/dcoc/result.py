"""The result contract every solver, controller run and simulation of dcoc returns, after scipy.optimize's
OptimizeResult: ``success``, ``status``, ``message``, ``nit``, ``wall_time`` and ``settings`` (the
``dataclasses.asdict`` of the settings that produced it), with one status vocabulary for all of them."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

__all__ = ["Status", "SolveResult", "SUCCESS"]


class Status(str, Enum):
    """One vocabulary for every result. Compares equal to its value (``Status.CONVERGED == "converged"``)."""

    CONVERGED = "converged"  #: an iteration met its tolerance, or a finite pass (backward induction) completed
    OPTIMAL = "optimal"  #: a mathematical program was solved to optimality
    EXITED = "exited"  #: a closed-loop run left G (its exit time is exact)
    CENSORED = "censored"  #: a closed-loop run was still in G at its step cap (the exit time is a lower bound)
    MAX_ITER = "max_iter"  #: the iteration limit was reached first
    TIME_LIMIT = "time_limit"  #: a solver's time limit was reached first (a program may keep an incumbent)
    ITERATION_LIMIT = "iteration_limit"  #: a program solver's own iteration limit
    DIVERGED = "diverged"  #: non-finite values, or errors beyond what double precision can resolve
    INTERRUPTED = "interrupted"  #: Ctrl-C; the last completed iterate or step is kept
    INFEASIBLE = "infeasible"  #: a program has no feasible point
    UNBOUNDED = "unbounded"  #: a program is unbounded
    ERROR = "error"  #: the solver failed otherwise (the message says how)

    def __str__(self) -> str:
        return self.value


SUCCESS = frozenset({Status.CONVERGED, Status.OPTIMAL, Status.EXITED, Status.CENSORED})


@dataclass(kw_only=True, repr=False)
class SolveResult:
    """The fields every result has. ``success`` holds for converged iterations, optimal programs and completed
    closed-loop runs (whether they exited or were censored at their cap)."""

    status: Status = Status.CONVERGED
    message: str = ""
    nit: int = 0
    wall_time: float = 0.0
    settings: dict = field(default_factory=dict)

    def __post_init__(self):
        self.status = Status(self.status)

    @property
    def success(self) -> bool:
        return self.status in SUCCESS

    def _extra_repr(self) -> str:
        return ""

    def __repr__(self) -> str:
        extra = self._extra_repr()
        return (f"{type(self).__name__}(status={self.status.value!r}, nit={self.nit}"
                f"{', ' + extra if extra else ''}, wall_time={self.wall_time:.3g}s)\n  message: {self.message}")
