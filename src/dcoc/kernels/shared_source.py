"""Source of the per-level pass over shared successors (:func:`dcoc.kernels.base_trajectory.shared_level`).

Where the dynamics of the axes other than the resource are the same at every resource level (rocket-attitude: the
attitude and the time do not depend on the propellant), the base trajectories and their switching successors are
the same at every level: they are computed once and only the values they read change from level to level. A level
is then best[s] = max(L[s], max over the start's stored successors e of q0[e] + F(W, base[e], frac[e])), with W the
values of the lower levels the successors reach (row r - 1 of W: the level r below; zero where that level does not
exist, i.e. outside G), F the multilinear interpolant over the other axes (unrolled by :func:`_stencil_source` for
their number, specialized through :mod:`dcoc.kernels.codecache`) and L the base exit time.
"""

import numpy as np
from numba import njit, prange

from dcoc.kernels.cpu import _stencil_value

stencil_value = _stencil_value


@njit(parallel=True, cache=True)
def shared_level(W, ptr, base, q0, frac, L, offsets, best):
    """best[s] for every start s (see the module docstring); ``offsets`` the corner offsets of W's cells."""
    S = ptr.shape[0] - 1
    for s in prange(S):
        v = np.float64(L[s])
        for e in range(ptr[s], ptr[s + 1]):
            q = q0[e] + stencil_value(W, base[e], frac[e], offsets)
            if q > v:
                v = q
        best[s] = v
