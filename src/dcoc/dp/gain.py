"""The gain rule of proportional-feedback value iteration, one object for the deterministic and the stochastic
solvers and for every backend: constant k (2.25) / (4.35), adaptive k_{n+1} = k_n + delta e_n (2.37) / (4.48),
adaptive with damping (4.49)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels.common import GAIN_ADAPTIVE, GAIN_CONSTANT, GAIN_DAMPED, GainState

__all__ = ["GainRule"]


@dataclass(frozen=True)
class GainRule:
    k0: float = 1.0
    """The gain k, or its start k_0."""
    delta: float = 0.0
    """The learning rate of the adaptive rules (0: constant gain)."""
    zeta: float | None = None
    """The damping factor of (4.49) (None: no damping)."""
    bounds: tuple | None = None
    """(k_min, k_max) clipping the adaptive gains."""

    @property
    def mode(self) -> int:
        if self.zeta is not None:
            return GAIN_DAMPED
        return GAIN_ADAPTIVE if self.delta > 0 else GAIN_CONSTANT

    @property
    def adaptive(self) -> bool:
        return self.mode != GAIN_CONSTANT

    def state(self, size: int) -> GainState:
        """Fresh per-state gains for ``size`` states (the kernels update them in place)."""
        kmin, kmax = (-np.inf, np.inf) if self.bounds is None else self.bounds
        # a constant gain is one number for every state; the adaptive rules keep one per state
        return GainState(np.full(size if self.adaptive else 1, float(self.k0)),
                         np.zeros(size if self.mode == GAIN_DAMPED else 1),
                         self.mode, float(self.delta), float(1.0 if self.zeta is None else self.zeta),
                         float(kmin), float(kmax))

    def describe(self) -> str:
        s = f"k={self.k0:g}"
        if self.delta:
            s += f" d={self.delta:g}"
        if self.zeta is not None:
            s += f" z={self.zeta:g}"
        return s
